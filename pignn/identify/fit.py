"""``method=fit``: least squares on the observed frames through the exact engine and its replay.

Parameters θ = [p, v (N, 2) at frame H, log m (N,), e] (``forward.pack``). The frames 0..H are
the exact engine run *backwards* from frame H (velocities negated, restitution 1/e: reversing
time turns u_n' = −e u_n into u_n = −u_n'/e). Why frame H and not frame 0: contacts come early
in most windows, so the state after them is measured on many frames and the state before them on
few; from frame H the latest contact is found whatever the masses, and a wrong mass only moves
the earlier ones. The residual is model minus observed frames (m).

Levenberg–Marquardt (Marquardt's diagonal scaling): each iteration takes the Jacobian through
the differentiable frame solver (``solver_model.window_jacobian``: one batched backward pass),
then tries damped Gauss–Newton steps, each costed by one run of the exact NumPy engine (≈ 1 ms;
the two agree to ~1e-9 m on these windows), until one lowers the cost. The cost
is not convex in the masses and contact times, so several seeded starts are run and the lowest
cost kept (``FitConfig``: screen, starts and iterations are the budget). The starts are the
lowest-cost of (``_starts``) each (log m, e) guess

- the contact-seeded guess (``starts.contact_guess``: mass ratios and e from the velocity changes
  across the contacts seen);
- m ∝ r² and e = E_DEFAULT;
- ``screen`` seeded random draws,

with each of two states at frame H: a line through each disk's last contact-free frames, and a
line through its first ones run forward to frame H with the guess.

A log-mass ratio that no contact constrains has a zero column; the damping keeps its step at 0,
so its value stays where the start put it (the gauge of DESIGN §1).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pignn.physics.exact import EventLimitError

from .config import FitConfig
from .events import Contact, run_logged
from .observation import Observation
from .solver_model import pack, unpack, window_jacobian
from .starts import contact_guess, first_line_state, last_line_state

LOG_MASS_BOUND = 8.0  # |log m| is kept below this: a ratio of e^16 is no longer a disk scene
E_BOUNDS = (0.05, 1.0)  # e; the backward run needs 1/e, and e < 0.05 is a collapse, not a bounce
DAMPING_START, DAMPING_UP, DAMPING_DOWN = 1e-3, 4.0, 3.0
DAMPING_TRIES = 12  # damped steps tried per iteration before the start is declared converged
LOG_MASS_DRAW = (-1.15, 1.15)  # log m of the screen's draws: a factor 10 between the extremes
E_START = (0.3, 1.0)  # e of the screen's draws
E_DEFAULT = 0.75  # e of the m ∝ r² start
COST_FLOOR = 1e-24  # m² per residual: below this the fit has hit round-off


@dataclass
class FitResult:
    """θ (5N+1,), cost Σ r² (m²), the contacts of the backward run at θ, the Jacobian there (M, 5N+1), and the
    cost each start ended at."""

    theta: np.ndarray
    cost: float
    contacts: list[Contact]
    jacobian: np.ndarray
    start_costs: list[float]


class _Problem:
    """The residual and its Jacobian for one observation."""

    def __init__(self, obs: Observation):
        self.obs, self.n = obs, obs.n
        self.target = obs.observed.reshape(-1)

    def residual(self, theta: np.ndarray):
        """(r (M,), contacts), or None where the engine cannot finish the window (collapse)."""
        p, v, log_m, e = unpack(theta, self.n)
        try:
            frames, _, contacts = run_logged(p, -v, np.exp(log_m), self.obs.radii, 1.0 / e, self.obs.box,
                                             self.obs.dt, self.obs.window)
        except EventLimitError:
            return None
        return frames[::-1].reshape(-1) - self.target, contacts

    def cost(self, theta: np.ndarray) -> float:
        out = self.residual(theta)
        return np.inf if out is None else float(out[0] @ out[0])

    def jacobian(self, theta: np.ndarray) -> np.ndarray:
        obs = self.obs
        return window_jacobian(theta, obs.radii, obs.box, obs.dt, obs.window)[1]

    def clip(self, theta: np.ndarray) -> np.ndarray:
        out = theta.copy()
        n = self.n
        out[4 * n:5 * n] = np.clip(out[4 * n:5 * n], -LOG_MASS_BOUND, LOG_MASS_BOUND)
        out[5 * n] = np.clip(out[5 * n], *E_BOUNDS)
        return out


def fit(obs: Observation, cfg: FitConfig) -> FitResult:
    """The lowest-cost Levenberg–Marquardt fit over the seeded starts."""
    problem = _Problem(obs)
    results = [_levenberg_marquardt(problem, theta, cfg) for theta in _starts(problem, cfg)]
    results = [r for r in results if r is not None]
    if not results:
        raise ValueError(f"{obs.source}: the fit found no start the engine could run")
    best = min(results, key=lambda r: r.cost)
    best.jacobian = problem.jacobian(best.theta)
    best.start_costs = [r.cost for r in results]
    return best


def _starts(problem: "_Problem", cfg: FitConfig) -> list[np.ndarray]:
    """θ of each start, the lowest-cost of: each (log m, e) guess (the contact-seeded one, m ∝ r²,
    ``cfg.screen`` random draws: log m ~ U(LOG_MASS_DRAW), e ~ U(E_START)) with two states at frame
    H: the line-fit one (right when the contacts come early), and the line-fit state at frame 0 run
    forward with the guess (right when they come late). One engine run each: cheap next to LM."""
    obs = problem.obs
    pos_h, vel_h = last_line_state(obs)
    pos_0, vel_0 = first_line_state(obs)
    _, _, log_m, e = contact_guess(obs)
    rng = np.random.default_rng(cfg.seed)
    guesses = [(log_m, e), (np.log(obs.radii**2), E_DEFAULT)]
    guesses += [(rng.uniform(*LOG_MASS_DRAW, obs.n), rng.uniform(*E_START)) for _ in range(cfg.screen)]
    thetas = []
    for lm, ee in guesses:
        thetas.append(problem.clip(pack(pos_h, vel_h, lm, ee)))
        try:
            p, v, _ = run_logged(pos_0, vel_0, np.exp(lm), obs.radii, ee, obs.box, obs.dt, obs.window)
            thetas.append(problem.clip(pack(p[-1], v[-1], lm, ee)))
        except EventLimitError:
            pass
    costs = [problem.cost(theta) for theta in thetas]
    order = np.argsort(costs, kind="stable")
    return [thetas[k] for k in order[:cfg.starts] if np.isfinite(costs[k])]


def _levenberg_marquardt(problem: _Problem, theta: np.ndarray, cfg: FitConfig) -> FitResult | None:
    theta = problem.clip(theta)
    out = problem.residual(theta)
    if out is None:
        return None
    r, contacts = out
    cost, lam = float(r @ r), DAMPING_START
    for _ in range(cfg.iterations):
        if cost <= COST_FLOOR * len(r):
            break
        jac = problem.jacobian(theta)
        a, g = jac.T @ jac, jac.T @ r
        scale = np.maximum(np.diag(a), 1e-12 * max(np.diag(a).max(), 1e-300))
        step = _damped_step(problem, theta, a, g, scale, lam, cost)
        if step is None:
            break
        theta, r, contacts, new_cost, lam = step
        done = cost - new_cost < cfg.tol * cost
        cost = new_cost
        if done:
            break
    return FitResult(theta, cost, contacts, np.empty(0), [])


def _damped_step(problem, theta, a, g, scale, lam, cost):
    """The first damped Gauss–Newton step that lowers the cost, or None (a local minimum)."""
    for _ in range(DAMPING_TRIES):
        try:
            delta = -np.linalg.solve(a + lam * np.diag(scale), g)
        except np.linalg.LinAlgError:
            lam *= DAMPING_UP
            continue
        trial = problem.clip(theta + delta)
        out = problem.residual(trial)
        if out is not None and float(out[0] @ out[0]) < cost:
            return trial, out[0], out[1], float(out[0] @ out[0]), max(lam / DAMPING_DOWN, 1e-12)
        lam *= DAMPING_UP
    return None

"""``method=fit``: least squares on the observed frames, with the gradient through the frame solver.

Parameters θ = [p, v (N, 2) at frame H, log m (N,), e] (``solver_model.pack``). The frames 0..H are
the exact engine run *backwards* from frame H (velocities negated, restitution 1/e: reversing
time turns u_n' = −e u_n into u_n = −u_n'/e). Why frame H and not frame 0: the forecast starts
there, and run backwards from it the latest contact is found whatever the masses, so a wrong mass
only moves the earlier ones (σ = 0, 9 scenes of an earlier, tighter draw of the suite, seed 7:
forecast accuracy 0.70 with θ at frame 0, 0.85 at frame H, from the same guesses). The residual
is model minus observed frames (m).

Levenberg–Marquardt (Marquardt's diagonal scaling): each iteration takes the Jacobian through
the differentiable frame solver (``solver_model.window_jacobian``: one batched backward pass),
then tries damped Gauss–Newton steps, each costed by one run of the exact NumPy engine (≈ 1 ms;
the two agree to ~1e-9 m on these windows), until one lowers the cost. The cost
is not convex in the masses and contact times, so several seeded starts are run and the lowest
cost kept (``FitConfig``: screen, starts and iterations are the budget). The starts are the
lowest-cost of (``_starts``) each (log m, e) guess

- the contact-seeded guess (``starts.contact_guess``: mass ratios and e from the velocity changes
  across the contacts seen);
- m ∝ r² and e = ``starts.E_GUESS``;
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
from .events import Contact, backward_frames, run_logged
from .observation import Observation
from .solver_model import pack, unpack, window_jacobian
from .starts import E_GUESS, contact_guess, first_line_state, last_line_state

LOG_MASS_BOUND = 8.0  # |log m| is kept below this: a ratio of e^16 is no longer a disk scene
E_BOUNDS = (0.05, 1.0)  # e; the backward run needs 1/e, and e < 0.05 is a collapse, not a bounce
DAMPING_START, DAMPING_UP, DAMPING_DOWN = 1e-3, 4.0, 3.0
DAMPING_TRIES = 12  # damped steps tried per iteration before the start is declared converged
LOG_MASS_DRAW = (-1.15, 1.15)  # log m of the screen's draws: a factor 10 between the extremes
E_START = (0.3, 1.0)  # e of the screen's draws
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
        """(r (M,), contacts), or None where the engine cannot finish the window (collapse, overflow)."""
        p, v, log_m, e = unpack(theta, self.n)
        run = backward_frames(self.obs, p, v, np.exp(log_m), e)
        return None if run is None else (run[0].reshape(-1) - self.target, run[1])

    def cost(self, theta: np.ndarray) -> float:
        out = self.residual(theta)
        return np.inf if out is None else float(out[0] @ out[0])

    def jacobians(self, thetas: np.ndarray) -> np.ndarray:
        """(S, M, P) for a stack of θ (S, P), through the frame solver in one backward pass."""
        obs = self.obs
        return window_jacobian(thetas, obs.radii, obs.box, obs.dt, obs.window)[1]

    def clip(self, theta: np.ndarray) -> np.ndarray:
        out = theta.copy()
        n = self.n
        out[4 * n:5 * n] = np.clip(out[4 * n:5 * n], -LOG_MASS_BOUND, LOG_MASS_BOUND)
        out[5 * n] = np.clip(out[5 * n], *E_BOUNDS)
        return out


def fit(obs: Observation, cfg: FitConfig) -> FitResult:
    """The lowest-cost Levenberg–Marquardt fit over the seeded starts, run in lockstep."""
    problem = _Problem(obs)
    runs = [run for run in (_Run.start(problem, theta) for theta in _starts(problem, cfg)) if run is not None]
    if not runs:
        raise ValueError(f"{obs.source}: the fit found no start the engine could run")
    for _ in range(cfg.iterations):
        active = [run for run in runs if not run.done]
        if not active:
            break
        jacobians = problem.jacobians(np.stack([run.theta for run in active]))
        for run, jac in zip(active, jacobians):
            run.step(problem, jac, cfg.tol)
    best = min(runs, key=lambda run: run.cost)
    return FitResult(best.theta, best.cost, best.contacts, problem.jacobians(best.theta[None])[0],
                     [run.cost for run in runs])


def refine(obs: Observation, theta: np.ndarray, iterations: int, tol: float = 0.0) -> FitResult:
    """At most ``iterations`` Levenberg–Marquardt iterations from one θ (``refine=K`` of the learned
    guess); no screen, no other start."""
    problem = _Problem(obs)
    run = _Run.start(problem, theta)
    if run is None:
        raise ValueError(f"{obs.source}: the engine cannot run the window from this guess")
    for _ in range(iterations):
        if run.done:
            break
        run.step(problem, problem.jacobians(run.theta[None])[0], tol)
    return FitResult(run.theta, run.cost, run.contacts, problem.jacobians(run.theta[None])[0], [run.cost])


def backward_contacts(obs: Observation, theta: np.ndarray) -> tuple[np.ndarray, float, list[Contact]] | None:
    """(θ clipped to the fit's bounds, its cost, the contacts its backward run fires), or None where
    the engine cannot run the window from θ."""
    problem = _Problem(obs)
    theta = problem.clip(theta)
    out = problem.residual(theta)
    return None if out is None else (theta, float(out[0] @ out[0]), out[1])


def _starts(problem: "_Problem", cfg: FitConfig) -> list[np.ndarray]:
    """θ of each start, the lowest-cost of: each (log m, e) guess (the contact-seeded one, m ∝ r²,
    ``cfg.screen`` random draws: log m ~ U(LOG_MASS_DRAW), e ~ U(E_START)) with two states at frame
    H: the line-fit one (right when the contacts come early), and the line-fit state at frame 0 run
    forward with the guess (right when they come late). One engine run each: cheap next to LM."""
    obs = problem.obs
    pos_h, vel_h = last_line_state(obs)
    pos_0, vel_0 = first_line_state(obs)
    log_m, e = contact_guess(obs)
    rng = np.random.default_rng(cfg.seed)
    guesses = [(log_m, e), (np.log(obs.radii**2), E_GUESS)]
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


class _Run:
    """One start's Levenberg–Marquardt state: θ, residual, contacts, cost, damping λ, done."""

    def __init__(self, theta, r, contacts):
        self.theta, self.r, self.contacts = theta, r, contacts
        self.cost, self.lam, self.done = float(r @ r), DAMPING_START, False

    @classmethod
    def start(cls, problem: _Problem, theta: np.ndarray) -> "_Run | None":
        out = problem.residual(problem.clip(theta))
        return None if out is None else cls(problem.clip(theta), *out)

    def step(self, problem: _Problem, jac: np.ndarray, tol: float) -> None:
        """One iteration: the first damped Gauss–Newton step that lowers the cost, else done."""
        if self.cost <= COST_FLOOR * len(self.r):
            self.done = True
            return
        a, g = jac.T @ jac, jac.T @ self.r
        scale = np.maximum(np.diag(a), 1e-12 * max(np.diag(a).max(), 1e-300))
        for _ in range(DAMPING_TRIES):
            try:
                delta = -np.linalg.solve(a + self.lam * np.diag(scale), g)
            except np.linalg.LinAlgError:
                self.lam *= DAMPING_UP
                continue
            trial = problem.clip(self.theta + delta)
            out = problem.residual(trial)
            if out is not None and float(out[0] @ out[0]) < self.cost:
                new_cost = float(out[0] @ out[0])
                self.done = self.cost - new_cost < tol * self.cost
                self.theta, self.r, self.contacts, self.cost = trial, out[0], out[1], new_cost
                self.lam = max(self.lam / DAMPING_DOWN, 1e-12)
                return
            self.lam *= DAMPING_UP
        self.done = True  # no damping lowers the cost: a local minimum

"""``method=fit``: least squares on the observed frames, with the gradient through the frame solver.

Parameters θ = [p, v (N, 2) at frame H, log m (N,), e] (``solver_model.pack``). The frames 0..H are
the exact engine run *backwards* from frame H (velocities negated, restitution 1/e: reversing
time turns u_n' = −e u_n into u_n = −u_n'/e). Why frame H and not frame 0: the forecast starts
there, and run backwards from it the latest contact is found whatever the masses, so a wrong mass
only moves the earlier ones (σ = 0, 9 scenes of an earlier, tighter draw of the suite, seed 7:
forecast accuracy 0.70 with θ at frame 0, 0.85 at frame H, from the same guesses). The residual
is model minus observed frames (m).

Levenberg–Marquardt (Marquardt's diagonal scaling): each iteration takes the Jacobian through
the differentiable frame solver (``solver_model.stacked_jacobians``: one batched run, forward or
reverse mode), then tries damped Gauss–Newton steps, each costed by one run of the exact NumPy engine (≈ 1 ms;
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
import torch

from pignn.physics.exact import EventLimitError

from .config import FitConfig
from .events import Contact, backward_frames, run_logged
from .observation import Observation
from .solver_model import forward_states, pack, stacked_frames, stacked_jacobians, unpack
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
    _lockstep(runs, cfg.iterations, cfg.tol, _exact_residuals)
    best = min(runs, key=lambda run: run.cost)
    return FitResult(best.theta, best.cost, best.contacts, _jacobians([best])[0], [run.cost for run in runs])


def refine(obs: Observation, theta: np.ndarray, iterations: int, tol: float = 0.0) -> FitResult:
    """At most ``iterations`` Levenberg–Marquardt iterations from one θ (``refine=K`` of the learned
    guess); no screen, no other start."""
    return refine_many([obs], [theta], iterations, tol)[0]


def refine_many(observations: list[Observation], thetas: list[np.ndarray], iterations: int, tol: float = 0.0
                ) -> list[FitResult]:
    """:func:`refine` of many windows side by side: per iteration, one batched run of the frame
    solver gives every window's Jacobian, and each round of damped trial steps is costed by one
    batched run of the solver (the per-operation cost of a run is paid once for the whole batch, not
    once a window). The end point of each is costed and its contacts read by the exact engine; its
    ``jacobian`` is the last iteration's, taken at θ before that iteration's step (the
    uncertainties need no pass of their own: near a minimum the step is small)."""
    problems = [_Problem(obs) for obs in observations]
    runs = [_Run.start(problem, theta) for problem, theta in zip(problems, thetas)]
    for obs, run in zip(observations, runs):
        if run is None:
            raise ValueError(f"{obs.source}: the engine cannot run the window from this guess")
    groups = _by_window(observations)  # one lockstep per window length: the solver runs them frame by frame together
    for group in groups.values():
        _lockstep([runs[k] for k in group], iterations, tol, _solver_residuals, per_round=DAMPING_TRIES)
    for run in runs:
        if run.contacts is None:  # ended on a step costed by the solver: the exact engine's word on it
            out = run.problem.residual(run.theta)
            if out is None:  # the solver finished a window the exact engine cannot (a collapse): the start stands
                run.theta, *out = run.first
            run.r, run.contacts, run.cost = out[0], out[1], float(out[0] @ out[0])
    for group in groups.values():  # a run that never iterated (its cost at round-off) has no Jacobian yet
        fresh = [runs[k] for k in group if runs[k].jac is None]
        for run, jac in zip(fresh, _jacobians(fresh) if fresh else []):
            run.jac = jac
    return [FitResult(run.theta, run.cost, run.contacts, run.jac, [run.cost]) for run in runs]


def screened_restarts(observations: list[Observation], thetas: list[np.ndarray], screen: int, starts: int,
                      seed: int) -> list[list[np.ndarray]]:
    """Other starts for :func:`refine_many` around each θ (a refined guess that did not reach the noise),
    as :func:`fit` screens its own: each (log m, e) guess (θ's, the contact-seeded one, m ∝ r², and
    ``screen`` seeded draws) with three states at frame H: θ's, the line-fit one
    (``starts.last_line_state``), and a line through the first frames run forward with the guess.
    θ itself is left out. The forward runs, then the costs of every candidate of every window, are
    each ONE batched run of the frame solver; the lowest ``starts`` of each window come back."""
    rng = np.random.default_rng(seed)
    problems, guesses = [_Problem(obs) for obs in observations], []
    for problem, theta in zip(problems, thetas):
        obs = problem.obs
        _, _, log_m, e = unpack(theta, obs.n)
        guesses.append([(log_m, e)] + _guesses(obs, screen, rng))
    forward = [None] * len(observations)
    for (frames, dt), group in _by_window(observations).items():
        firsts = [first_line_state(observations[k]) for k in group]
        stacks = [torch.tensor(np.stack([pack(p0, v0, lm, ee) for lm, ee in guesses[k]])) for k, (p0, v0) in zip(group, firsts)]
        with torch.inference_mode():  # numbers only: no autograd bookkeeping, the kernel's unguarded paths
            states = forward_states(stacks, [observations[k].radii for k in group],
                                    [observations[k].box for k in group], dt, frames)
        for k, state in zip(group, states):
            forward[k] = state
    candidates = []
    for problem, theta, g, (pos_f, vel_f) in zip(problems, thetas, guesses, forward):
        obs = problem.obs
        pos, vel, _, _ = unpack(theta, obs.n)
        cands = [pack(p, v, lm, ee) for p, v in ((pos, vel), last_line_state(obs)) for lm, ee in g][1:]  # [0]: θ
        cands += [pack(p, v, lm, ee) for p, v, (lm, ee) in zip(pos_f.numpy(), vel_f.numpy(), g)]
        candidates.append([problem.clip(c) for c in cands if np.isfinite(c).all()])
    trials = [(problem, c) for problem, cands in zip(problems, candidates) for c in cands]
    costs = iter([np.inf if out is None else float(out[0] @ out[0]) for out in _solver_residuals(trials)])
    out = []
    for cands in candidates:
        cost = np.array([next(costs) for _ in cands])
        out.append([cands[k] for k in np.argsort(cost, kind="stable")[:starts] if np.isfinite(cost[k])])
    return out


def _guesses(obs: Observation, screen: int, rng: np.random.Generator) -> list[tuple[np.ndarray, float]]:
    """The (log m, e) guesses a screen tries: the contact-seeded one, m ∝ r² with e = E_GUESS, and
    ``screen`` draws (log m ~ U(LOG_MASS_DRAW), e ~ U(E_START)) from ``rng``."""
    guesses = [contact_guess(obs), (np.log(obs.radii**2), E_GUESS)]
    return guesses + [(rng.uniform(*LOG_MASS_DRAW, obs.n), rng.uniform(*E_START)) for _ in range(screen)]


def _by_window(observations: list[Observation]) -> dict[tuple[int, float], list[int]]:
    """The indices of the windows of each length (frames H, dt): what one batched run of the solver can share."""
    groups: dict[tuple[int, float], list[int]] = {}
    for k, obs in enumerate(observations):
        groups.setdefault((obs.window, obs.dt), []).append(k)
    return groups


def _jacobians(runs: list["_Run"]) -> list[np.ndarray]:
    """The Jacobian (M, P) at each run's θ, all runs (one window length) in one batched run."""
    obs = [run.problem.obs for run in runs]
    out = stacked_jacobians([run.theta[None] for run in runs], [o.radii for o in obs], [o.box for o in obs],
                            obs[0].dt, obs[0].window)
    return [jac[0] for _, jac in out]


def _exact_residuals(trials: list[tuple[_Problem, np.ndarray]]) -> list:
    """(r, contacts) of each trial (problem, θ) from the exact engine, None where it cannot finish the window."""
    return [problem.residual(theta) for problem, theta in trials]


def _solver_residuals(trials: list[tuple[_Problem, np.ndarray]]) -> list:
    """(r, None) of each trial (problem, θ) from batched runs of the frame solver, one a window length (no
    contacts read); None where the run does not stay finite. A problem's trials go in as one stack."""
    stacks: dict[int, tuple] = {}  # id(problem) -> (problem, [trial indices])
    for k, (problem, _) in enumerate(trials):
        stacks.setdefault(id(problem), (problem, []))[1].append(k)
    entries = list(stacks.values())
    out = [None] * len(trials)
    for (frames, dt), group in _by_window([problem.obs for problem, _ in entries]).items():
        members = [entries[g] for g in group]
        with torch.inference_mode():  # numbers only (the Jacobian runs are apart, in forward mode)
            runs = stacked_frames([torch.tensor(np.stack([trials[k][1] for k in ks])) for _, ks in members],
                                  [problem.obs.radii for problem, _ in members],
                                  [problem.obs.box for problem, _ in members], dt, frames)
        for (problem, ks), run in zip(members, runs):
            for k, frame in zip(ks, run.numpy()):
                r = frame.reshape(-1) - problem.target
                out[k] = (r, None) if np.isfinite(r).all() else None
    return out


def _lockstep(runs: list["_Run"], iterations: int, tol: float, residuals, per_round: int = 1) -> None:
    """Levenberg–Marquardt iterations of every run side by side: one Jacobian pass for all, then rounds of
    damped trial steps, ``per_round`` damping levels a run in each round, all costed together by
    ``residuals``. A run takes the least-damped trial that lowers its cost (as one trial after
    another would); after ``DAMPING_TRIES`` levels without one it is done: a local minimum."""
    for _ in range(iterations):
        active = [run for run in runs if not run.done and not run.at_floor()]
        if not active:
            break
        for run, jac in zip(active, _jacobians(active)):
            run.prepare(jac)
        trying, tried = active, 0
        while trying and tried < DAMPING_TRIES:
            levels = min(per_round, DAMPING_TRIES - tried)
            trials = [(run, lam, theta) for run in trying for lam, theta in run.proposals(levels)]
            outs = residuals([(run.problem, theta) for run, _, theta in trials])
            lowered = {}
            for (run, lam, theta), out in zip(trials, outs):
                if id(run) not in lowered and out is not None and float(out[0] @ out[0]) < run.cost:
                    lowered[id(run)] = (run, lam, theta, out)
            for run, lam, theta, out in lowered.values():
                run.accept(theta, out, tol, lam)
            trying = [run for run in trying if id(run) not in lowered]
            for run in trying:
                run.lam *= DAMPING_UP**levels
            tried += levels
        for run in trying:
            run.done = True  # no damping lowers the cost: a local minimum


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
    guesses = _guesses(obs, cfg.screen, np.random.default_rng(cfg.seed))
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
    """One start's Levenberg–Marquardt state: its problem, θ, residual, contacts (None while costed by the
    solver alone), cost, damping λ, done."""

    def __init__(self, problem: _Problem, theta, r, contacts):
        self.problem, self.theta, self.r, self.contacts = problem, theta, r, contacts
        self.cost, self.lam, self.done = float(r @ r), DAMPING_START, False
        self.jac = None  # the Jacobian of the last iteration (at θ before its step)
        self.first = (theta, r, contacts)  # where it started

    @classmethod
    def start(cls, problem: _Problem, theta: np.ndarray) -> "_Run | None":
        out = problem.residual(problem.clip(theta))
        return None if out is None else cls(problem, problem.clip(theta), *out)

    def at_floor(self) -> bool:
        """Whether the cost has hit round-off (then the run is done)."""
        self.done = self.done or self.cost <= COST_FLOOR * len(self.r)
        return self.done

    def prepare(self, jac: np.ndarray) -> None:
        """The normal equations at θ, for this iteration's damped steps."""
        self.jac, self._a, self._g = jac, jac.T @ jac, jac.T @ self.r
        diag = np.diag(self._a)
        self._scale = np.maximum(diag, 1e-12 * max(diag.max(), 1e-300))

    def proposals(self, levels: int) -> list[tuple[float, np.ndarray]]:
        """(λ, trial θ) of the damped Gauss–Newton step at λ, λ·up, ... (``levels`` of them), least damped
        first; a singular level is left out."""
        lams = [self.lam * DAMPING_UP**k for k in range(levels)]
        systems = self._a + np.multiply.outer(lams, np.diag(self._scale))
        try:  # every level in one batched solve
            deltas = -np.linalg.solve(systems, np.broadcast_to(self._g[:, None], (levels, len(self._g), 1)))[..., 0]
        except np.linalg.LinAlgError:  # some level is singular: level by level, leaving it out
            deltas = [_solved(a, self._g) for a in systems]
        return [(lam, self.problem.clip(self.theta + d)) for lam, d in zip(lams, deltas) if d is not None]

    def accept(self, theta: np.ndarray, out: tuple, tol: float, lam: float) -> None:
        """Take the trial θ (residual and contacts ``out``) found at damping ``lam``."""
        new_cost = float(out[0] @ out[0])
        self.done = self.cost - new_cost < tol * self.cost
        self.theta, self.r, self.contacts, self.cost = theta, out[0], out[1], new_cost
        self.lam = max(lam / DAMPING_DOWN, 1e-12)


def _solved(a: np.ndarray, g: np.ndarray) -> np.ndarray | None:
    """−a⁻¹ g, the damped step, or None where a is singular."""
    try:
        return -np.linalg.solve(a, g)
    except np.linalg.LinAlgError:
        return None

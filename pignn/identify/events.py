"""Which contacts happen in a window, and in what order, from the exact engine.

The fit costs each guess with the exact engine (``physics/exact.py``) and reads the groups of
DESIGN §1 (bodies linked by contacts) off the contacts it fired; the observed suite keeps the
truth's contacts to score the mass ratios of the pairs that collided. :class:`_LoggingSolver`
only writes each contact down as the engine fires it.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pignn.physics.exact import EventLimitError, ExactSolver


@dataclass(frozen=True)
class Contact:
    """One contact: ``frame`` k means it fired in (t_{k-1}, t_k]; ``partner`` >= 0 is a body, −1..−4 the
    walls xmin, ymin, xmax, ymax (the exact engine's codes); ``time`` in s from frame 0."""

    frame: int
    time: float
    body: int
    partner: int


class _LoggingSolver(ExactSolver):
    """The exact engine, recording each contact it resolves (``log``) and nothing else changed."""

    def __init__(self, *args, **kwargs):
        self.log: list[tuple[float, int, int]] = []
        super().__init__(*args, **kwargs)

    def _collide(self, i: int, j: int) -> None:
        super()._collide(i, j)
        self.log.append((self.t, i, j))

    def _reflect(self, i: int, code: int) -> None:
        super()._reflect(i, code)
        self.log.append((self.t, i, code))


def run_logged(pos, vel, mass, radii, restitution, box, dt: float, frames: int,
               max_events: int = 10_000) -> tuple[np.ndarray, np.ndarray, list[Contact]]:
    """Exact frames 0..frames from (pos, vel) (N, 2), and every contact in time order.

    Returns positions, velocities (frames+1, N, 2) and the contacts. ``max_events`` per frame is low
    on purpose: a guess with e near 0 can start an inelastic collapse, which the fit rejects
    (``EventLimitError``) rather than waits for.
    """
    solver = _LoggingSolver(pos, vel, mass, radii, restitution, box)
    p = np.empty((frames + 1, len(radii), 2))
    v = np.empty_like(p)
    p[0], v[0] = solver.state()
    contacts: list[Contact] = []
    for k in range(1, frames + 1):
        start = len(solver.log)
        solver.advance_to(k * dt, max_events)
        contacts += [Contact(k, t, i, j) for t, i, j in solver.log[start:]]
        p[k], v[k] = solver.state()
    return p, v, contacts


def contact_groups(n: int, contacts: list[Contact]) -> tuple[np.ndarray, np.ndarray]:
    """Bodies linked by pair contacts, (N,) group ids numbered by their lowest body, and (N,) whether
    each body touched another (only those have an identified mass; a wall shows e, not m)."""
    parent = list(range(n))

    def root(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    touched = np.zeros(n, dtype=bool)
    for c in contacts:
        if c.partner >= 0:
            a, b = root(c.body), root(c.partner)
            parent[max(a, b)] = min(a, b)
            touched[[c.body, c.partner]] = True
    roots = [root(i) for i in range(n)]
    ids = {r: g for g, r in enumerate(dict.fromkeys(roots))}
    return np.array([ids[r] for r in roots]), touched


def colliding_pairs(contacts: list[Contact]) -> list[tuple[int, int]]:
    """The distinct body pairs (i < j) that touched, in order of first contact."""
    pairs = [(min(c.body, c.partner), max(c.body, c.partner)) for c in contacts if c.partner >= 0]
    return list(dict.fromkeys(pairs))


def backward_frames(obs, pos, vel, masses, restitution: float) -> tuple[np.ndarray, list[Contact]] | None:
    """Frames 0..H (H+1, N, 2) of the window ``obs`` and the contacts fired, from the exact engine run
    backwards from the state (pos, vel) at frame H (velocities negated, restitution 1/e); None where
    it cannot finish the window (a collapse, an overflow): what the fit and the learned identifier
    compare with the observed frames."""
    try:  # a wild guess (a mass near its bound, a huge speed) may overflow: refused, not raised
        with np.errstate(over="ignore", invalid="ignore"):
            frames, _, contacts = run_logged(pos, -np.asarray(vel), masses, obs.radii, 1.0 / restitution, obs.box,
                                             obs.dt, obs.window)
    except EventLimitError:
        return None
    if not np.isfinite(frames).all():
        return None
    return frames[::-1], contacts

"""Kinematics read off the observed window: contacts seen, contact-free segments, line fits.

Between contacts a disk moves on a straight line, so a least-squares line through a run of
contact-free frames averages the noise away (a two-frame difference does not: at σ = 0.01 m it
leaves ≈ 0.14 m/s of velocity error). Contacts are read from the positions alone: a pair whose
gap came within reach of a frame's travel, or a visible kink in one disk's path. These give the
fit its starts (``first_line_state``, ``last_line_state``, ``contact_guess``) and the line-fit
baseline its state.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .observation import Observation

REACH_FRAMES = 0.6  # a pair "touched" if its smallest gap ≤ this × (|v_i| + |v_j|) dt + NOISE_GATE σ
NOISE_GATE = 4.0  # σ's of gap noise allowed on top
MAD_TO_SIGMA = 1.4826  # median absolute deviation → σ of a Gaussian
E_RANGE = (0.05, 1.0)  # a read-off e is clipped into this range
E_GUESS = 0.75  # e when no contact shows it: the middle of the e the issue asks for, [0.5, 1]
KINK_GATE = 4.0  # a second difference above this many of its noise σ's is a velocity change
KINK_FLOOR = 1e-9  # m: ... and above this one when there is no noise (round-off of exact frames)


@dataclass(frozen=True)
class SeenContact:
    """A contact read from the window: ``partner`` >= 0 a body, −1 a wall (walls are not told apart
    here); ``frame``: the observed frame nearest to it."""

    body: int
    partner: int
    frame: int


def noise_level(obs: Observation) -> float:
    """σ (m): the given one, else estimated from second differences (6σ² each on straight motion;
    the median ignores the few frames with a contact)."""
    if obs.noise is not None:
        return obs.noise
    d2 = np.diff(obs.observed, n=2, axis=0)
    return float(MAD_TO_SIGMA * np.median(np.abs(d2)) / np.sqrt(6.0))


def seen_contacts(obs: Observation) -> list[SeenContact]:
    """Pairs (and walls) whose gap came within reach, at the frame of their smallest gap."""
    x, r, sigma = obs.observed, obs.radii, noise_level(obs)
    speed = np.median(np.linalg.norm(np.diff(x, axis=0), axis=-1), axis=0) / obs.dt  # (N,)
    out = []
    for i in range(obs.n):
        for j in range(i + 1, obs.n):
            gap = np.linalg.norm(x[:, j] - x[:, i], axis=-1) - r[i] - r[j]
            if gap.min() <= REACH_FRAMES * (speed[i] + speed[j]) * obs.dt + NOISE_GATE * sigma:
                out.append(SeenContact(i, j, int(np.argmin(gap))))
        if obs.box is not None:
            lo, hi = np.array(obs.box[:2]) + r[i], np.array(obs.box[2:]) - r[i]
            gap = np.minimum(x[:, i] - lo, hi - x[:, i]).min(axis=1)
            if gap.min() <= REACH_FRAMES * speed[i] * obs.dt + NOISE_GATE * sigma:
                out.append(SeenContact(i, -1, int(np.argmin(gap))))
    return sorted(out, key=lambda c: c.frame)


def kinks(obs: Observation) -> np.ndarray:
    """(H+1, N) bools: frame k where body i's velocity visibly changes, |p(k+1) − 2p(k) + p(k−1)| above
    KINK_GATE times its noise (√6 σ) or above KINK_FLOOR; a contact in (k−1, k+1) makes one. It catches
    the contacts the gap test misses (a pair that touches twice, a gap test fooled by a fast neighbour)."""
    d2 = np.linalg.norm(np.diff(obs.observed, n=2, axis=0), axis=-1)  # (H−1, N), frames 1..H−1
    out = np.zeros((obs.window + 1, obs.n), dtype=bool)
    out[1:-1] = d2 > max(KINK_GATE * np.sqrt(6.0) * noise_level(obs), KINK_FLOOR)
    return out


def segments(obs: Observation, contacts: list[SeenContact]) -> list[list[np.ndarray]]:
    """Per body, its runs of contact-free frames (each an index array, at least 2 frames): a contact
    nearest frame k may lie anywhere in (k−1, k+1), so frames k−1..k+1 belong to no run, nor does a
    frame with a kink (:func:`kinks`)."""
    frames = obs.window + 1
    bent = kinks(obs)
    out = []
    for i in range(obs.n):
        free = ~bent[:, i]
        for c in contacts:
            if i in (c.body, c.partner):
                free[max(c.frame - 1, 0):c.frame + 2] = False
        runs = np.split(np.arange(frames), np.flatnonzero(np.diff(free.astype(int))) + 1)
        out.append([run for run in runs if free[run[0]] and len(run) >= 2])
    return out


def line_fit(obs: Observation, body: int, frames: np.ndarray, at: int) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares line through ``body``'s positions at ``frames``: position at frame ``at``, velocity."""
    t = frames * obs.dt
    design = np.stack([np.ones_like(t), t - at * obs.dt], axis=1)
    coef, *_ = np.linalg.lstsq(design, obs.observed[frames, body], rcond=None)
    return coef[0], coef[1]


def finite_difference(obs: Observation) -> tuple[np.ndarray, np.ndarray]:
    """The naive state at frame H: the last observed positions and a two-frame velocity."""
    x = obs.observed
    return x[-1].copy(), (x[-1] - x[-2]) / obs.dt


def read_window(obs: Observation) -> tuple[list[SeenContact], list[list[np.ndarray]]]:
    """The contacts seen and each body's contact-free runs: what the readings below share (pass it
    to them to read a window once)."""
    contacts = seen_contacts(obs)
    return contacts, segments(obs, contacts)


def last_line_state(obs: Observation, seen: tuple | None = None) -> tuple[np.ndarray, np.ndarray]:
    """State at frame H from a line through each disk's last contact-free run (the baseline of issue
    18); a disk whose last run ends before H−1, or that has none, falls back to the finite difference."""
    pos, vel = finite_difference(obs)
    runs = (seen or read_window(obs))[1]
    for i, body_runs in enumerate(runs):
        if body_runs and body_runs[-1][-1] >= obs.window - 1:
            pos[i], vel[i] = line_fit(obs, i, body_runs[-1], obs.window)
    return pos, vel


def first_line_state(obs: Observation, seen: tuple | None = None) -> tuple[np.ndarray, np.ndarray]:
    """State at frame 0 from a line through each disk's first contact-free run (the mirror of
    :func:`last_line_state`, for windows whose contacts come late); a disk whose first run starts
    after frame 1, or that has none, gets the two-frame difference at frame 0."""
    x = obs.observed
    pos, vel = x[0].copy(), (x[1] - x[0]) / obs.dt
    for i, body_runs in enumerate((seen or read_window(obs))[1]):
        if body_runs and body_runs[0][0] <= 1:
            pos[i], vel[i] = line_fit(obs, i, body_runs[0], 0)
    return pos, vel


@dataclass(frozen=True)
class PairReading:
    """What one seen pair contact shows: ``log_ratio`` = log(m_body / m_partner) from momentum along the
    normal (None when the changes do not point apart), ``e`` from the normal speeds (None when the
    pair was not approaching)."""

    body: int
    partner: int
    frame: int
    log_ratio: float | None
    e: float | None


def pair_readings(obs: Observation, seen: tuple | None = None) -> list[PairReading]:
    """Each seen pair contact with a contact-free run on both sides, read with momentum
    (m_i Δv_i·n = −m_j Δv_j·n) and Newton's law of restitution (u_n' = −e u_n)."""
    contacts, runs = seen or read_window(obs)
    out = []
    for c in contacts:
        if c.partner < 0:
            continue
        change = [_velocity_change(obs, runs[b], b, c.frame) for b in (c.body, c.partner)]
        if any(ch is None for ch in change):
            continue
        (bi, ai), (bj, aj) = change
        n = obs.observed[c.frame, c.partner] - obs.observed[c.frame, c.body]
        n /= np.linalg.norm(n)
        di, dj = (ai - bi) @ n, (aj - bj) @ n
        approach = (bj - bi) @ n
        out.append(PairReading(c.body, c.partner, c.frame,
                               float(np.log(dj / -di)) if di < 0 < dj else None,  # pushed apart along n
                               float(-((aj - ai) @ n) / approach) if approach < 0 else None))
    return out


def contact_guess(obs: Observation, readings: list[PairReading] | None = None) -> tuple[np.ndarray, float]:
    """(log m (N,), e) read off the seen pair contacts (:func:`pair_readings`); E_GUESS where no
    contact has a run on both sides."""
    readings = pair_readings(obs) if readings is None else readings
    ratios = [(c.body, c.partner, c.log_ratio) for c in readings if c.log_ratio is not None]
    es = [c.e for c in readings if c.e is not None]
    log_m = _log_masses(obs.radii, ratios)
    e = float(np.clip(np.median(es), *E_RANGE)) if es else E_GUESS
    return log_m, e


def _velocity_change(obs, body_runs, body, frame):
    """The body's velocity on its runs just before and just after ``frame``, or None."""
    before = [run for run in body_runs if run[-1] < frame]
    after = [run for run in body_runs if run[0] > frame]
    if not before or not after:
        return None
    return line_fit(obs, body, before[-1], 0)[1], line_fit(obs, body, after[0], 0)[1]


PRIOR_WEIGHT = 1e-3  # pull of log m towards log r² (density 1), weak: it only fixes each group's scale


def _log_masses(radii: np.ndarray, ratios: list) -> np.ndarray:
    """log m minimising Σ (log m_i − log m_j − l_ij)² + PRIOR_WEIGHT Σ (log m − log r²)²."""
    n = len(radii)
    rows, rhs = [], []
    for i, j, l_ij in ratios:
        row = np.zeros(n)
        row[i], row[j] = 1.0, -1.0
        rows.append(row)
        rhs.append(l_ij)
    w = np.sqrt(PRIOR_WEIGHT)
    a = np.vstack(rows + [w * np.eye(n)])
    b = np.concatenate([rhs, w * np.log(radii**2)])
    return np.linalg.lstsq(a, b, rcond=None)[0]

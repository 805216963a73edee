"""What the learned identifier reads off an observed window: NumPy arrays, no torch, no learning.

The network corrects a base: the kinematic reading of the window (``starts``) for the first pass,
the estimate of the pass before for each later one (``learned.py``). The features hold that base
as well as the raw tracks:

- the base state at frame H (``starts.last_state``: a line through each disk's last run, or its
  last contact's outgoing line) and the base (log m, e) read off the pair contacts seen
  (``starts.pair_readings``: contact time, normal, kicks; momentum and restitution);
- per body: its track relative to its own position at frame H over the last ``SLOTS`` frames, by how
  much the base misses each of those frames (the exact engine run back from it), its velocity
  lines before and after its contacts, the finite difference at H, r, σ, H, where its base state
  comes from (line, contact line or finite difference, and on how many frames), and the state the
  base m and e give through its last contact from both incoming lines (``starts.law_state``);
- per pair that came within ``CLOSE_GAP`` of touching (both directions): their relative track,
  the gap per frame, the pair's own mass-ratio and e readings, whether they were read with a
  contact time, and how much of each kick the noise could be.

Vectors are kept apart from scalars (``*_vec`` (…, C, 2)) so that training can rotate a scene
(the physics has no preferred direction) without recomputing anything. Everything is relative
(to frame H, to a body, to a pair), so a translated window gives the same features.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .events import backward_frames
from .observation import Observation
from .starts import (CONTACT_LINE, LINE, PairReading, StateReading, contact_guess, finite_difference,
                     first_line_state, kinks, last_state, law_state, noise_level, pair_readings, read_window)

SLOTS = 16  # frames of track the network sees: the last SLOTS of the window (H ≤ 15 fits whole)
CLOSE_GAP = 0.5  # m: a pair whose smallest gap in the window (less 4 σ) falls below this gets an edge
NOISE_GATE = 4.0  # σ's of gap noise allowed on top of CLOSE_GAP
NOISE_SCALE = 0.01  # m: σ as the network sees it, σ / NOISE_SCALE
VEL_UNIT = 0.05  # m/s: the law state's velocity step from the base, as the network sees it
MISS_CLIP = 20.0  # the base's misses (in NOISE_SCALE) and law steps are cut to this length (a wild base misses by metres)
NODE_VEC, NODE_SCALAR = 2 * SLOTS + 6, SLOTS + 11
EDGE_VEC, EDGE_SCALAR = SLOTS + 1, SLOTS + 11


@dataclass(frozen=True)
class WindowReading:
    """The kinematic reading of a window (``starts.py``), made once: the features around any guess
    reuse it. ``seen``: the contacts seen and each body's runs; ``readings``: the pair contacts read;
    ``state``: the state at frame H; ``log_m``, ``e``: the (log m, e) the contacts give."""

    seen: tuple
    readings: list[PairReading]
    state: StateReading
    log_m: np.ndarray
    e: float


def read(obs: Observation) -> WindowReading:
    """The kinematic reading of one window (a few ms: line fits and the contacts seen)."""
    seen = read_window(obs)
    readings = pair_readings(obs, seen)
    log_m, e = contact_guess(obs, readings)
    return WindowReading(seen, readings, last_state(obs, seen, readings), log_m, e)


@dataclass(frozen=True)
class WindowFeatures:
    """node_vec (N, NODE_VEC, 2), node_scalar (N, NODE_SCALAR), edge_index (2, E), edge_vec (E, EDGE_VEC, 2),
    edge_scalar (E, EDGE_SCALAR); the base the network corrects: base_pos, base_vel (N, 2) at frame H,
    base_log_m (N,), base_e; and the window's kinematic ``reading``."""

    node_vec: np.ndarray
    node_scalar: np.ndarray
    edge_index: np.ndarray
    edge_vec: np.ndarray
    edge_scalar: np.ndarray
    base_pos: np.ndarray
    base_vel: np.ndarray
    base_log_m: np.ndarray
    base_e: float
    reading: WindowReading


def window_features(obs: Observation, guess: tuple | None = None,
                    reading: WindowReading | None = None) -> WindowFeatures:
    """The features of one observed window around a base: ``guess`` (pos, vel (N, 2) at frame H, log m
    (N,), e: an earlier pass's estimate) when given, else the window's kinematic reading. ``reading``:
    that reading, when already made (a second pass reuses the first's)."""
    reading = reading if reading is not None else read(obs)
    if guess is None:
        guess = reading.state.pos, reading.state.vel, reading.log_m, reading.e
    pos, vel, log_m, e = (np.asarray(guess[0], float), np.asarray(guess[1], float), np.asarray(guess[2], float),
                          float(guess[3]))
    misses = _misses(obs, pos, vel, log_m, e)
    law = law_state(obs, reading.seen, reading.readings, log_m, e)
    node_vec, node_scalar = _node_features(obs, reading.seen, reading.state, pos, vel, log_m, e, misses, law)
    edge_index, edge_vec, edge_scalar = _edge_features(obs, reading.readings, vel)
    return WindowFeatures(node_vec, node_scalar, edge_index, edge_vec, edge_scalar, pos, vel, log_m, e, reading)


def _slots(obs: Observation) -> tuple[np.ndarray, np.ndarray]:
    """The last SLOTS frames, (SLOTS, N, 2), the latest last; zeros and mask 0 where the window is shorter."""
    x = obs.observed[-SLOTS:]
    out = np.zeros((SLOTS, obs.n, 2))
    out[SLOTS - len(x):] = x
    mask = np.zeros(SLOTS)
    mask[SLOTS - len(x):] = 1.0
    return out, mask


def _misses(obs: Observation, pos, vel, log_m, e) -> np.ndarray:
    """(SLOTS, N, 2) by how much the base misses each observed frame: the observed positions
    less the exact engine's run back from the base state at H with the base m and e, in NOISE_SCALE,
    each cut to MISS_CLIP; zeros where the engine cannot run it. What a fit would look at first: where
    the reading is wrong, and how."""
    run = backward_frames(obs, pos, vel, np.exp(log_m), e)
    out = np.zeros((SLOTS, obs.n, 2))
    if run is None:
        return out
    miss = (obs.observed - run[0])[-SLOTS:] / NOISE_SCALE
    out[SLOTS - len(miss):] = _cut(miss)
    return out


def _cut(vectors: np.ndarray) -> np.ndarray:
    """(…, 2) vectors cut to length MISS_CLIP."""
    length = np.linalg.norm(vectors, axis=-1, keepdims=True)
    return vectors * np.minimum(1.0, MISS_CLIP / np.maximum(length, 1e-300))


def _node_features(obs: Observation, seen, state, pos, vel, log_m, e, misses, law) -> tuple[np.ndarray, np.ndarray]:
    """``state``: the kinematic reading (where it came from, and on how many frames); pos, vel, log m, e:
    the base the network corrects; ``law``: the state the base m and e give through each body's last
    contact (``starts.law_state``), zeros where there is none."""
    x, mask = _slots(obs)
    x_h = obs.observed[-1]
    track = (x - x_h) * mask[:, None, None]  # (SLOTS, N, 2) relative to frame H
    _, vel_first = first_line_state(obs, seen)
    _, vel_fd = finite_difference(obs)
    # the law state as a step from the base, each cut like the misses (a wrong m or e may send it metres off)
    law_vel = np.where(law.known[:, None], _cut((law.vel - vel) / VEL_UNIT), 0.0)
    law_pos = np.where(law.known[:, None], _cut((law.pos - pos) / NOISE_SCALE), 0.0)
    vec = np.concatenate([track.transpose(1, 0, 2), misses.transpose(1, 0, 2),
                          np.stack([vel, vel_first, vel_fd, (pos - x_h) / NOISE_SCALE, law_vel, law_pos], axis=1)],
                         axis=1)
    sigma = noise_level(obs)
    bent = kinks(obs).sum(axis=0)
    scalar = np.column_stack([np.broadcast_to(mask, (obs.n, SLOTS)), obs.radii, np.full(obs.n, sigma / NOISE_SCALE),
                              np.full(obs.n, obs.window / SLOTS), log_m - np.log(obs.radii**2),
                              np.full(obs.n, e), bent / obs.window,
                              state.source == LINE, state.source == CONTACT_LINE, state.frames / SLOTS,
                              law.known, law.since / (SLOTS * obs.dt)])
    return vec, scalar


def close_pairs(obs: Observation) -> np.ndarray:
    """(2, E) ordered pairs (both directions) whose smallest gap in the window came below CLOSE_GAP."""
    i, j = np.triu_indices(obs.n, k=1)
    x, r = obs.observed, obs.radii
    gap = np.linalg.norm(x[:, j] - x[:, i], axis=-1).min(axis=0) - r[i] - r[j]
    near = gap <= CLOSE_GAP + NOISE_GATE * noise_level(obs)
    i, j = i[near], j[near]
    return np.stack([np.concatenate([i, j]), np.concatenate([j, i])]).astype(np.int64)


def _edge_features(obs: Observation, readings, vel) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    edge_index = close_pairs(obs)
    src, dst = edge_index
    x, mask = _slots(obs)
    r = obs.radii
    rel = (x[:, dst] - x[:, src]) * mask[:, None, None]  # (SLOTS, E, 2)
    gap = (np.linalg.norm(rel, axis=-1) - r[src] - r[dst]) / (r[src] + r[dst]) * mask[:, None]
    full_gap = np.linalg.norm(obs.observed[:, dst] - obs.observed[:, src], axis=-1) - r[src] - r[dst]
    reading = _pair_table(readings, edge_index)
    vec = np.concatenate([rel.transpose(1, 0, 2), (vel[dst] - vel[src])[:, None]], axis=1)
    scalar = np.column_stack([gap.T, full_gap.min(axis=0, initial=np.inf) / (r[src] + r[dst]),
                              full_gap.argmin(axis=0) / obs.window,
                              np.log(r[dst] / r[src]), reading])
    return edge_index, vec.reshape(len(src), EDGE_VEC, 2), scalar.reshape(len(src), EDGE_SCALAR)


def _pair_table(readings: list, edge_index: np.ndarray) -> np.ndarray:
    """(E, 8) per ordered pair (i → j): log(m_j / m_i) read off their contact and a flag, its e and a flag,
    the number of times the pair was seen touching, a flag for a reading made with its contact time,
    and the noise share of i's and j's kicks (1 where unknown); zeros where there is no reading."""
    table = {}
    for c in readings:
        for a, b, sign, errors in ((c.body, c.partner, -1.0, c.kick_error),
                                   (c.partner, c.body, 1.0, c.kick_error[::-1])):
            row = table.setdefault((a, b), np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 1.0]))
            if c.log_ratio is not None:
                row[0], row[1] = sign * c.log_ratio, 1.0  # log_ratio is log(m_body / m_partner)
            if c.e is not None:
                row[2], row[3] = c.e, 1.0
            row[4] += 1.0
            if c.time is not None:
                row[5], row[6], row[7] = 1.0, errors[0], errors[1]
    return np.array([table.get((int(a), int(b)), np.zeros(8)) for a, b in edge_index.T]).reshape(-1, 8)

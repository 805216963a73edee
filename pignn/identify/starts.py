"""Kinematics read off the observed window: contacts seen, runs on one line, line fits, and what
each pair contact shows.

Between contacts a disk moves on a straight line, so a least-squares line through a run of
contact-free frames averages the noise away (a two-frame difference does not: at σ = 0.01 m it
leaves ≈ 0.14 m/s of velocity error). Contacts are read from the positions alone: a pair whose
gap came within reach of a frame's travel, or a visible kink in one disk's path; two adjacent
kinks pin a contact between two frames. Where both incoming lines of a pair are known, they give
the contact's time and normal, and each body's frames after it (one is enough) its kick along the
normal: momentum gives the mass ratio, Newton's law of restitution e, both exact on noise-free
frames. These give the fit its starts (``first_line_state``, ``last_line_state``,
``contact_guess``), the learned identifier its base reading, and the line-fit baseline its state.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pignn.physics.exact import contact_times

from .observation import Observation

REACH_FRAMES = 0.6  # a pair "touched" if its smallest gap ≤ this × (|v_i| + |v_j|) dt + NOISE_GATE σ
NOISE_GATE = 4.0  # σ's of gap noise allowed on top
RAYLEIGH_MEDIAN = float(np.sqrt(2.0 * np.log(2.0)))  # median length of a 2D unit-variance Gaussian
E_RANGE = (0.05, 1.0)  # a read-off e is clipped into this range
E_GUESS = 0.75  # e when no contact shows it: the middle of the observed suite's e range, [0.5, 1]
KINK_GATE = 4.0  # a second difference above this many of its noise σ's is a velocity change
KINK_FLOOR = 1e-9  # m: ... and above this one when there is no noise (round-off of exact frames)
TIME_SLACK = 0.25  # frames: a contact time read off noisy incoming lines may fall this far outside its runs
KICK_GATE = 0.3  # a kick whose noise standard error passes this share of it is not read
RESIDUAL_GATE = 4.0  # σ's: a frame farther than this from a body's outgoing line is not on it
RESIDUAL_FLOOR = 1e-7  # m: ... and farther than this where there is no noise
ANCHOR_FRAMES = 3  # a last run shorter than this gives way to its contact's outgoing line (last_state)


@dataclass(frozen=True)
class SeenContact:
    """A contact read from the window: ``partner`` >= 0 a body, −1 a wall (walls are not told apart
    here); ``frame``: the observed frame nearest to it."""

    body: int
    partner: int
    frame: int


def noise_level(obs: Observation) -> float:
    """σ (m): the given one, else estimated from the lengths of second differences: on straight motion
    each is 2D Gaussian with 6σ² per axis, so its length has the Rayleigh median √6 σ √(2 ln 2). The
    median ignores the few frames with a contact, and lengths (not components) keep the estimate, and
    every threshold on it, the same for the window turned."""
    if obs.noise is not None:
        return obs.noise
    return float(np.median(_bends(obs)) / (np.sqrt(6.0) * RAYLEIGH_MEDIAN))


def _bends(obs: Observation) -> np.ndarray:
    """(H−1, N): |p(k+1) − 2p(k) + p(k−1)| at frames 1..H−1 (never empty: an observation has H ≥ 3)."""
    return np.linalg.norm(np.diff(obs.observed, n=2, axis=0), axis=-1)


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
    out = np.zeros((obs.window + 1, obs.n), dtype=bool)
    out[1:-1] = _bends(obs) > max(KINK_GATE * np.sqrt(6.0) * noise_level(obs), KINK_FLOOR)
    return out


def segments(obs: Observation, contacts: list[SeenContact]) -> list[list[np.ndarray]]:
    """Per body, its runs of frames on one line (index arrays, one frame or more, in order). A
    velocity change shows as kinks (:func:`kinks`); two adjacent kinks at s, s+1 pin it to
    (t_s, t_s+1), so frames ≤ s and ≥ s+1 keep their lines, and a group of 2k adjacent kinks is read
    as k such changes; a group of odd length cuts every interval it may lie in. A contact seen
    nearest frame k with no kinks near it may lie anywhere in (k−1, k+1): frames k−1..k+1 then
    stand alone. A one-frame run fits no line (``_lines``) but can
    anchor a velocity after a contact (:func:`pair_readings`)."""
    frames = obs.window + 1
    bent = kinks(obs)
    out = []
    for i in range(obs.n):
        cut = np.zeros(frames - 1, dtype=bool)  # cut[f]: a velocity change may lie in (t_f, t_f+1)
        groups = _groups(bent[:, i])
        for start, end in groups:
            if (end - start) % 2:  # an even count: contacts in (s, s+1), (s+2, s+3), ...
                cut[start:end:2] = True
            else:
                cut[max(start - 1, 0):end + 1] = True
        for c in contacts:
            if i in (c.body, c.partner) and not any(s - 2 <= c.frame <= e + 2 for s, e in groups):
                cut[max(c.frame - 2, 0):c.frame + 2] = True
        out.append(np.split(np.arange(frames), np.flatnonzero(cut) + 1))
    return out


def _groups(flags: np.ndarray) -> list[tuple[int, int]]:
    """(first, last) frame of each run of consecutive True flags."""
    edges = np.flatnonzero(np.diff(np.concatenate([[0], flags.astype(int), [0]])))
    return [(int(a), int(b) - 1) for a, b in zip(edges[::2], edges[1::2])]


def _lines(body_runs: list[np.ndarray]) -> list[np.ndarray]:
    """The runs a line can be fitted through (two frames or more)."""
    return [run for run in body_runs if len(run) >= 2]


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


@dataclass(frozen=True)
class StateReading:
    """The state at frame H read off the window: pos, vel (N, 2); per body ``source`` (N,) 0 the
    finite difference, 1 a line through its last run, 2 the outgoing line of its last contact; and
    ``frames`` (N,) the frames that reading rests on."""

    pos: np.ndarray
    vel: np.ndarray
    source: np.ndarray
    frames: np.ndarray


FINITE_DIFFERENCE, LINE, CONTACT_LINE = 0, 1, 2  # StateReading.source


def last_state(obs: Observation, seen: tuple | None = None,
               readings: list["PairReading"] | None = None) -> StateReading:
    """State at frame H: a line through each disk's last run when that run holds ``ANCHOR_FRAMES``
    frames or more; a shorter last run that follows a pair contact read with its contact time
    (:func:`pair_readings`) is that contact's outgoing line; else a line through a last run ending
    at H−1 or H; else the finite difference."""
    pos, vel = finite_difference(obs)
    source, frames = np.full(obs.n, FINITE_DIFFERENCE), np.full(obs.n, 2)
    seen = seen or read_window(obs)
    readings = pair_readings(obs, seen) if readings is None else readings
    after = {}  # body → (first frame, position at frame H, velocity): a read contact's outgoing line that holds to H
    for c in readings:
        if c.time is None:
            continue
        for side, body in enumerate((c.body, c.partner)):
            first, last = c.on_line[side]
            if last == obs.window and first > after.get(body, (-1,))[0]:
                p_h = c.contact_pos[side] + c.vel_after[side] * (obs.window * obs.dt - c.time)
                after[body] = (first, p_h, c.vel_after[side])
    for i, body_runs in enumerate(seen[1]):
        last = body_runs[-1]
        if len(last) < ANCHOR_FRAMES and i in after and after[i][0] == last[0]:
            pos[i], vel[i], source[i], frames[i] = after[i][1], after[i][2], CONTACT_LINE, obs.window + 1 - last[0]
            continue
        lines = _lines(body_runs)
        if lines and lines[-1][-1] >= obs.window - 1:
            pos[i], vel[i] = line_fit(obs, i, lines[-1], obs.window)
            source[i], frames[i] = LINE, len(lines[-1])
    return StateReading(pos, vel, source, frames)


def last_line_state(obs: Observation, seen: tuple | None = None,
                    readings: list["PairReading"] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """pos, vel (N, 2) at frame H as :func:`last_state` reads them (the line-fit baseline of ``identify.baselines``)."""
    state = last_state(obs, seen, readings)
    return state.pos, state.vel


def first_line_state(obs: Observation, seen: tuple | None = None) -> tuple[np.ndarray, np.ndarray]:
    """State at frame 0 from a line through each disk's first contact-free run (the mirror of
    :func:`last_line_state`, for windows whose contacts come late); a disk whose first run starts
    after frame 1, or that has none, gets the two-frame difference at frame 0."""
    x = obs.observed
    pos, vel = x[0].copy(), (x[1] - x[0]) / obs.dt
    for i, body_runs in enumerate((seen or read_window(obs))[1]):
        lines = _lines(body_runs)
        if lines and lines[0][0] <= 1:
            pos[i], vel[i] = line_fit(obs, i, lines[0], 0)
    return pos, vel


@dataclass(frozen=True)
class PairReading:
    """What one seen pair contact shows: ``log_ratio`` = log(m_body / m_partner) (None when the
    kicks do not push the pair apart, or noise hides them), ``e`` from the normal speeds (None when
    the pair was not approaching, or noise hides it). Read with its contact time (``time`` not None):
    ``contact_pos`` (2, 2) where body and partner were then, ``vel_after`` (2, 2) their outgoing
    velocities, ``on_line`` (2,) the first and last frame each one's outgoing line holds,
    ``kick_error`` (2,) each kick's standard error from the noise as a share of the kick (0 on
    noise-free frames)."""

    body: int
    partner: int
    frame: int
    log_ratio: float | None
    e: float | None
    time: float | None = None
    contact_pos: np.ndarray | None = None
    vel_after: np.ndarray | None = None
    on_line: tuple = (None, None)
    kick_error: tuple = (None, None)


def pair_readings(obs: Observation, seen: tuple | None = None) -> list[PairReading]:
    """Each seen pair contact with a line before it for both bodies. Where their incoming lines
    reach r_i + r_j between those lines and the frames after, the contact time t_c, the normal n
    and where each body was then are known; each body's kick along n (Δv_i = −a_i n, Δv_j = a_j n)
    is then a least-squares fit to its frames after t_c, one frame enough, and momentum
    (m_i a_i = m_j a_j) and restitution (u_n' = −e u_n) give the reading. Otherwise a line after
    the contact is needed for both, and the reading is made from the velocity changes."""
    contacts, runs = seen or read_window(obs)
    sigma = noise_level(obs)
    out = []
    for c in contacts:
        if c.partner < 0:
            continue
        around = [_around(runs[b], c.frame) for b in (c.body, c.partner)]
        if any(a is None for a in around):
            continue
        reading = _anchored(obs, c, around, sigma) or _from_lines(obs, c, around, runs)
        if reading is not None:
            out.append(reading)
    return out


def _around(body_runs: list[np.ndarray], frame: int) -> tuple[np.ndarray, np.ndarray] | None:
    """(incoming line's run, frames that may follow the contact) of a body around a contact seen at
    ``frame``: the last run of two frames or more ending by ``frame``, and every frame after it up
    to the end of the run that holds frame ``frame`` + 2 (or H), the first certainly past the
    contact. None without an incoming line."""
    before = [k for k, run in enumerate(body_runs) if len(run) >= 2 and run[-1] <= frame]
    if not before:
        return None
    pre = body_runs[before[-1]]
    last = body_runs[-1][-1]
    past = min(frame + 2, last)
    end = next(run[-1] for run in body_runs if run[0] <= past <= run[-1])
    return pre, np.arange(pre[-1] + 1, end + 1)


def _anchored(obs: Observation, c: SeenContact, around, sigma: float) -> PairReading | None:
    """The reading with its contact time (see :func:`pair_readings`), or None where the incoming
    lines do not touch by then, or a body has no frame on its outgoing line."""
    (pre_i, after_i), (pre_j, after_j) = around
    touch = _incoming_touch(obs, c, pre_i, pre_j, (c.frame + 1 + TIME_SLACK) * obs.dt)
    if touch is None:
        return None
    (v_i, v_j), t_c, at, n = touch
    kicks, spread, on_line = [], [], []
    for side, (body, v, after) in enumerate(((c.body, v_i, after_i), (c.partner, v_j, after_j))):
        kick = _kick(obs, body, at[side], v, n, t_c, after, sigma)
        if kick is None:
            return None
        kicks.append((-1.0 if side == 0 else 1.0) * kick[0])
        spread.append(kick[1])
        on_line.append(kick[2])
    a_i, a_j = kicks
    u_n = float((v_j - v_i) @ n)
    visible = all(s <= KICK_GATE * a for s, a in zip(spread, kicks))
    log_ratio = float(np.log(a_j / a_i)) if a_i > 0 and a_j > 0 and visible else None
    e_ok = u_n < 0 and np.hypot(*spread) <= KICK_GATE * -u_n
    e = float(-(u_n + a_i + a_j) / u_n) if e_ok else None
    vel_after = np.stack([v_i - a_i * n, v_j + a_j * n])
    share = tuple(float(min(s / max(abs(a), 1e-12), 1.0)) for s, a in zip(spread, kicks))
    return PairReading(c.body, c.partner, c.frame, log_ratio, e, t_c, at, vel_after, tuple(on_line), share)


@dataclass(frozen=True)
class LawState:
    """The state at frame H that Newton's law of restitution gives each body from its last contact:
    pos, vel (N, 2) (NaN where there is none), ``known`` (N,) bools, ``since`` (N,) s from that
    contact to frame H."""

    pos: np.ndarray
    vel: np.ndarray
    known: np.ndarray
    since: np.ndarray


def law_state(obs: Observation, seen: tuple, readings: list[PairReading], log_m: np.ndarray, e: float) -> LawState:
    """Per body whose last seen contact is with another body, where both have an incoming line that
    follows every other contact they were seen in: the contact time and normal where those lines
    touch (as :func:`pair_readings`), the outgoing velocity that paper eq. 4 gives with the masses
    exp(``log_m``) and ``e``, and that outgoing line carried to frame H. Exact when m and e are, and
    nothing touched the body since (where the contact was read, :func:`pair_readings`, its outgoing
    line must hold to H); unlike the outgoing line it needs no frame after the contact, and its
    precision is the incoming lines' (a later pass reads it around an estimate of m, e)."""
    contacts, runs = seen
    holds = {(c.body, c.partner, c.frame): c.on_line for c in readings if c.time is not None}
    n_bodies, t_h = obs.n, obs.window * obs.dt
    pos, vel = np.full((n_bodies, 2), np.nan), np.full((n_bodies, 2), np.nan)
    known, since = np.zeros(n_bodies, dtype=bool), np.zeros(n_bodies)
    m = np.exp(log_m)
    for body in range(n_bodies):
        mine = [c for c in contacts if body in (c.body, c.partner)]
        if not mine or mine[-1].partner < 0:
            continue
        c = mine[-1]
        pair = (c.body, c.partner)
        around = [_around(runs[b], c.frame) for b in pair]
        if (any(a is None for a in around) or runs[body][-1][0] > c.frame + 2
                or not all(_follows_every_contact(contacts, c, b, a[0]) for b, a in zip(pair, around))):
            continue  # a chain, or a velocity change after the contact (a kink no seen contact explains)
        side = pair.index(body)
        on_line = holds.get((c.body, c.partner, c.frame), (None, None))[side]
        if on_line is not None and on_line[1] != obs.window:
            continue  # the frames after the contact leave its outgoing line: something else touched it
        touch = _incoming_touch(obs, c, around[0][0], around[1][0], t_h)
        if touch is None:
            continue
        (v_i, v_j), t_c, at, normal = touch
        u_n = float((v_j - v_i) @ normal)
        if u_n >= 0:
            continue
        m_i, m_j = m[pair[0]], m[pair[1]]
        impulse = -(1.0 + e) * m_i * m_j / (m_i + m_j) * u_n * normal  # on j, −it on i (paper eq. 4)
        v_out = (v_i, v_j)[side] + (impulse if side else -impulse) / m[body]
        pos[body] = at[side] + v_out * (t_h - t_c)
        vel[body], known[body], since[body] = v_out, True, t_h - t_c
    return LawState(pos, vel, known, since)


def _follows_every_contact(contacts: list[SeenContact], c: SeenContact, body: int, incoming: np.ndarray) -> bool:
    """Whether ``body``'s incoming line to contact ``c`` ends within two frames of it and after every
    other contact it was seen in by then (else something between them changed its velocity)."""
    return incoming[-1] >= c.frame - 2 and all(
        incoming[-1] > other.frame for other in contacts
        if other is not c and body in (other.body, other.partner) and other.frame <= c.frame)


def _incoming_touch(obs: Observation, c: SeenContact, pre_i: np.ndarray, pre_j: np.ndarray, latest: float):
    """Where the lines through the incoming runs ``pre_i``, ``pre_j`` of ``c``'s pair reach r_i + r_j:
    ((v_i, v_j), t_c, the two positions then (2, 2), the normal n from body to partner); None where
    they do not touch between their last frames (less TIME_SLACK) and ``latest`` (s)."""
    (p_i, v_i), (p_j, v_j) = (line_fit(obs, b, run, 0) for b, run in ((c.body, pre_i), (c.partner, pre_j)))
    reach = np.array([obs.radii[c.body] + obs.radii[c.partner]])
    t_c = float(contact_times((p_j - p_i)[None], (v_j - v_i)[None], reach)[0])
    earliest = (max(pre_i[-1], pre_j[-1]) - TIME_SLACK) * obs.dt
    if not np.isfinite(t_c) or not earliest <= t_c <= latest:
        return None
    at = np.stack([p_i + v_i * t_c, p_j + v_j * t_c])
    return (v_i, v_j), t_c, at, (at[1] - at[0]) / np.linalg.norm(at[1] - at[0])


def _kick(obs: Observation, body: int, at: np.ndarray, v: np.ndarray, n: np.ndarray, t_c: float,
          after: np.ndarray, sigma: float) -> tuple[float, float, tuple[int, int]] | None:
    """(Δv·n, its standard error from the noise, (first, last) frame used) of a body that left a
    contact at t_c from ``at`` with incoming velocity v: least squares over the frames after t_c, as
    many as stay on one line (each frame's miss within RESIDUAL_GATE σ of it); None if not one does."""
    frames = after[after * obs.dt > t_c + 1e-12]
    drift = obs.observed[frames, body] - at - v * (frames * obs.dt - t_c)[:, None]  # what the kick moved it
    tau = frames * obs.dt - t_c
    tol = RESIDUAL_GATE * sigma + RESIDUAL_FLOOR
    best = None
    for k in range(1, len(frames) + 1):
        kick = float(np.sum(tau[:k] * (drift[:k] @ n)) / np.sum(tau[:k] ** 2))
        if np.linalg.norm(drift[:k] - kick * tau[:k, None] * n, axis=1).max() > tol:
            break
        best = kick, sigma / float(np.sqrt(np.sum(tau[:k] ** 2))), (int(frames[0]), int(frames[k - 1]))
    return best


def _from_lines(obs: Observation, c: SeenContact, around, runs) -> PairReading | None:
    """The reading from the line velocities before and after (momentum along the normal at the frame
    nearest the contact), where the contact time cannot be had; None without a line after for both."""
    velocities = []
    for body, (pre, after) in zip((c.body, c.partner), around):
        post = next((run for run in _lines(runs[body]) if run[0] > pre[-1] and run[0] <= c.frame + 2), None)
        if post is None:
            return None
        velocities.append((line_fit(obs, body, pre, 0)[1], line_fit(obs, body, post, 0)[1]))
    (bi, ai), (bj, aj) = velocities
    n = obs.observed[c.frame, c.partner] - obs.observed[c.frame, c.body]
    n /= np.linalg.norm(n)
    di, dj = (ai - bi) @ n, (aj - bj) @ n
    approach = (bj - bi) @ n
    return PairReading(c.body, c.partner, c.frame,
                       float(np.log(dj / -di)) if di < 0 < dj else None,  # pushed apart along n
                       float(-((aj - ai) @ n) / approach) if approach < 0 else None)


def contact_guess(obs: Observation, readings: list[PairReading] | None = None) -> tuple[np.ndarray, float]:
    """(log m (N,), e) read off the seen pair contacts (:func:`pair_readings`); E_GUESS where no
    contact has a run on both sides."""
    readings = pair_readings(obs) if readings is None else readings
    ratios = [(c.body, c.partner, c.log_ratio) for c in readings if c.log_ratio is not None]
    es = [c.e for c in readings if c.e is not None]
    log_m = _log_masses(obs.radii, ratios)
    e = float(np.clip(np.median(es), *E_RANGE)) if es else E_GUESS
    return log_m, e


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

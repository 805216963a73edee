"""The frame solver's rounds compiled (numba), for a response that stays in torch: the learned model's
kinematics under inference.

A learned response (``model/response.py``) is a network, so it cannot run inside a compiled loop. It
is called once per *round*: one contact of every scene that still has one, batched. Everything
between two of its calls is one compiled call (:func:`_round`) for a batch of small scenes
(≤ ``SPLIT_MIN_BODIES`` bodies each)::

    loop:  _round:   apply the last round's impulses J (±J/m; rough: ω −= r J·t / I, I = ½ m r²)
                     every running scene to its next contact (or, with none left, to the frame's end)
                     that round's contacts, one per scene that stopped: pairs, then walls, by scene
           response: J = response(Contacts) for all of them in one torch call
    until no scene has a contact left before the frame ends

The rounds are the torch loop's (``event_loop.EventLoop`` over a batch of small scenes): the same
contacts in the same response calls, in the same order, and the same arithmetic in the same order (but
for the last bit of a square root: torch's vectorised root of a float64 is not correctly rounded in
about 1 % of cases, measured here, so a normal or a speed may differ by an ulp).
That is what keeps the frames equal to round-off: a float32 network's answer for one contact
depends in the last bit on which other contacts share its call (at 1–3 rows, measured here).
So the compiled rounds also keep the torch frame solver's bookkeeping that decides the calls: each
scene scans only the candidate pairs of its speed bounds (``frame_solver._Frame``), and a scene
whose body outran its bound is solved again, alone with the others that did, from the frame's start
(``frame_solver._Frame._window``). Without a learned response (eq. 4) the engine's own compiled
path (``compiled_loop.py``) is faster: it needs no rounds.

Contact times, wall times and the flight are ``compiled_loop``'s functions. numba's on-disk cache
does not see an edit of a module whose functions a kernel calls, so each kernel's cache stamp
covers ``compiled_loop.py`` too (:func:`_stamped`). Big scenes (windows and clusters) are not
compiled here: :func:`handles` says no, and the caller runs ``frame_solver.resolve_frame``.
"""
from __future__ import annotations

import hashlib
import inspect
import math
import warnings
from typing import Callable

import numpy as np
import torch
import torch.autograd.forward_ad as fwAD
from numba import njit
from torch import Tensor

from . import compiled_loop, frame_solver
from .compiled_loop import WALL_NORMALS, _fly, _pair_time, _wall_time
from .contact_kernel import Contacts, eq4_response, rough_response
from .event_loop import TANGENT_ROUND_OFF
from .exact import APPROACH_TOL
from .frame_solver import (ON_CAP, RAISE_SPEEDS, SKIN_SPEEDS, SPEED_TOL, SPLIT_MIN_BODIES, FrameCapError,
                           FrameEvents)

# the rows of a round's float table (K,) each: the Contacts fields of that name, and each contact's time
SCALARS = ("m_first", "m_second", "restitution", "friction", "spin_first", "spin_second", "r_first", "r_second",
           "time")


def handles(pos: Tensor, batch: Tensor) -> bool:
    """Can a frame of this batch run here? Every scene ≤ SPLIT_MIN_BODIES bodies, stacked scene by scene,
    on the CPU, and no forward-mode tangent to carry (pos (N, 2), batch (N,) long)."""
    if not len(batch) or pos.device.type != "cpu" or fwAD.unpack_dual(pos).tangent is not None:
        return False
    b = batch.numpy()
    if len(b) > 1 and not bool((b[1:] >= b[:-1]).all()):
        return False
    return int(np.bincount(b).max()) <= SPLIT_MIN_BODIES


def resolve_frame(pos: Tensor, vel: Tensor, mass: Tensor, radius: Tensor, restitution: Tensor, batch: Tensor,
                  box: Tensor | None, dt: float, num_scenes: int | None = None,
                  response: Callable[[Contacts], Tensor] | None = None, on_cap: str = "warn", neighbours=None,
                  spin: Tensor | None = None, friction: Tensor | None = None) -> FrameEvents:
    """:func:`frame_solver.resolve_frame` for a batch that :func:`handles` accepts, with no gradient: the
    same arguments (``neighbours`` is for big scenes: not read) and the same :class:`FrameEvents`."""
    if on_cap not in ON_CAP:
        raise ValueError(f"on_cap must be one of {', '.join(ON_CAP)}, got {on_cap!r}")
    if (spin is None) != (friction is None):
        raise ValueError("resolve_frame: a rough batch needs both spin and friction (or neither)")
    b = int(num_scenes if num_scenes is not None else len(box) if box is not None else int(batch.max()) + 1)
    if response is None:
        response = eq4_response if spin is None else rough_response
    rounds = _Rounds(pos, vel, mass, radius, restitution, batch, box, dt, b, response, spin, friction)
    out = rounds.solve()
    capped = out.capped.nonzero().flatten().tolist()
    cap = frame_solver.MAX_EVENTS_PER_FRAME
    if capped and on_cap == "raise":
        raise FrameCapError(capped, cap)
    if capped and on_cap == "warn":
        warnings.warn(f"frame solver: {len(capped)} of {b} scenes hit MAX_EVENTS_PER_FRAME = {cap} in this frame; "
                      "the rest of their window was ballistic", RuntimeWarning, stacklevel=2)
    return out


class _Rounds:
    """One frame [0, dt] of a batch of small scenes, round by round (see the module docstring).

    State (written by the kernels): p, v (N, 2), ω, the angle turned and the peak speed (N,), a clock per
    scene (B,). Fixed for the frame: m, r, e, μ (N,), where each centre meets its walls lo, hi (N, 2), the
    scene's pairs (i < j, scene by scene) and which are candidates (P,). Records: one per contact, in
    event order, of the rounds since the frame (or a scene's re-solve) started."""

    def __init__(self, pos, vel, mass, radius, restitution, batch, box, dt, b, response, spin, friction):
        self.dt, self.b, self.response, self.rough = float(dt), b, response, spin is not None
        self.p0, self.v0 = _copy(pos), _copy(vel)
        n = len(self.p0)
        self.w0 = _copy(spin) if self.rough else np.zeros(n)
        self.m, self.r, self.e = _view(mass), _view(radius), _view(restitution)
        self.mu = _view(friction) if self.rough else np.zeros(n)
        self.body_scene = batch.numpy()
        rows = np.full((b, 4), np.nan) if box is None else _view(box)
        (self.starts, self.boxed, self.lo, self.hi, self.pi, self.pj, self.pair_start, self.bound, self.limit,
         self.candidate, self.links) = _setup(self.p0, self.v0, self.w0, self.m, self.r, rows, self.body_scene, b,
                                              self.rough, SKIN_SPEEDS, self.dt)
        self.p, self.v, self.w = self.p0.copy(), self.v0.copy(), self.w0.copy()
        self.turn, self.peak = np.zeros(n), _speed(self.v0)
        self.clock = np.zeros(b)
        self.capped, self.re_solved = np.zeros(b, np.bool_), np.zeros(b, np.bool_)
        self.records: list[tuple] = []  # per round: its contacts' ints (4, K), impulses (K, 2), times (K,)

    def solve(self) -> FrameEvents:
        self._run(np.arange(self.b, dtype=np.int64))
        while True:  # frame_solver._Frame._window: a scene whose body outran its bound is solved again
            over = self.peak > self.bound * (1.0 + SPEED_TOL)
            if not over.any():
                return self._events()
            peak = self.peak
            raised = np.where(peak < self.limit, np.minimum(RAISE_SPEEDS * peak, self.limit), RAISE_SPEEDS * peak)
            self.bound = np.where(over, raised, self.bound)
            links = _candidates(self.p0, self.r, self.pi, self.pj, self.bound * self.dt, self.candidate)
            if links == self.links:
                continue  # no new candidate pair: the rounds already saw every contact the raised bounds allow
            self.links = links
            redo = np.unique(self.body_scene[over])
            self.re_solved[redo] = True
            self._restart(redo)
            self._run(redo)

    def _restart(self, scenes: np.ndarray) -> None:
        """The frame's start again for ``scenes``: their state, clocks and records."""
        bodies = np.isin(self.body_scene, scenes)
        for now, start in ((self.p, self.p0), (self.v, self.v0), (self.w, self.w0)):
            now[bodies] = start[bodies]
        self.turn[bodies] = 0.0
        self.peak[bodies] = _speed(self.v0)[bodies]
        self.clock[scenes], self.capped[scenes] = 0.0, False
        kept = []
        for ints, jv, time in self.records:
            keep = ~np.isin(ints[2], scenes)
            if keep.all():
                kept.append((ints, jv, time))
            elif keep.any():
                kept.append((ints[:, keep], jv[keep], time[keep]))
        self.records = kept

    def _run(self, units: np.ndarray) -> None:
        """The rounds of the scenes ``units`` (ascending) from their clocks to the frame's end, or to the cap."""
        ints, normal, impulse = np.zeros((4, 0), np.int64), np.zeros((0, 2)), np.zeros((0, 2))
        for _ in range(frame_solver.MAX_EVENTS_PER_FRAME):
            ints, normal, rel_vel, scalars, units = self._round(units, ints, normal, impulse, True)
            if not ints.shape[1]:
                return
            impulse = self._respond(ints, normal, rel_vel, scalars)
            self.records.append((ints, impulse, scalars[-1]))
        self._round(units, ints, normal, impulse, False)  # the cap: the last impulses, the rest of the frame flown
        self.capped[units] = True

    def _round(self, units, ints, normal, impulse, advance: bool):
        return _round(self.p, self.v, self.w, self.turn, self.peak, self.clock, self.m, self.r, self.e, self.mu,
                      self.lo, self.hi, self.boxed, self.starts, self.pi, self.pj, self.pair_start, self.candidate,
                      units, ints, normal, impulse, self.dt, advance, self.rough, APPROACH_TOL, TANGENT_ROUND_OFF)

    def _respond(self, ints, normal, rel_vel, scalars) -> np.ndarray:
        """The response's impulse on each contact's second body (K, 2), float64, from a round's arrays."""
        rows = dict(zip(SCALARS, torch.from_numpy(scalars)))
        rows.pop("time")
        if not self.rough:
            rows = {k: rows[k] for k in ("m_first", "m_second", "restitution")}
        first, second, scene = torch.from_numpy(ints[:3])
        c = Contacts(torch.from_numpy(normal), torch.from_numpy(rel_vel), first=first, second=second, scene=scene,
                     **rows)
        return np.ascontiguousarray(self.response(c).detach().numpy(), dtype=np.float64)

    def _events(self) -> FrameEvents:
        """The frame's contacts summed per pair and per wall (keys ascending), as the torch solver gives them."""
        ints, jv, time = np.zeros((4, 0), np.int64), np.zeros((0, 2)), np.zeros(0)
        if self.records:
            rounds, impulses, times = zip(*self.records)
            ints, jv, time = np.concatenate(rounds, axis=1), np.concatenate(impulses), np.concatenate(times)
        pairs, walls, count = _summed(ints, jv, time, len(self.p), self.b)
        t = torch.from_numpy
        rough = (t(self.w), t(self.turn)) if self.rough else (None, None)
        return FrameEvents(t(self.p), t(self.v), *map(t, pairs), *map(t, walls), t(count), t(self.capped),
                           t(self.re_solved), *rough)


def _copy(x: Tensor) -> np.ndarray:
    """A float64 copy the kernels may write to."""
    return np.array(x.detach().double().numpy(), dtype=np.float64)


def _view(x: Tensor) -> np.ndarray:
    """Float64 values the kernels only read (no copy where they are float64 already)."""
    return np.ascontiguousarray(x.detach().double().numpy())


def _speed(v: np.ndarray) -> np.ndarray:
    """|v| (N,) of (N, 2), as ``neighbours.safe_norm`` computes it."""
    return np.sqrt(v[:, 0] * v[:, 0] + v[:, 1] * v[:, 1])


def _stamped(*kernels) -> None:
    """Make each kernel's on-disk cache stale when ``compiled_loop.py`` changes, not only when this file does
    (numba stamps a cache with the source of the kernel's own file: an edit of a function it calls from
    another module would otherwise leave the old machine code in use)."""
    with open(inspect.getfile(compiled_loop), "rb") as f:
        theirs = hashlib.sha256(f.read()).digest()
    for kernel in kernels:
        cache = getattr(getattr(kernel, "_cache", None), "_cache_file", None)
        if cache is not None and hasattr(cache, "_source_stamp"):
            cache._source_stamp = (cache._source_stamp, theirs)


# --- kernels --------------------------------------------------------------------------------------
@njit(cache=True)
def _setup(p, v, w, m, r, rows, body_scene, b, rough, skin, dt):
    """What a frame keeps fixed: each scene's first body (B + 1,), which scenes are boxed (B,), where each
    centre meets its walls lo, hi (N, 2), the pairs pi, pj (P,) and where each scene's start (B + 1,), the
    speed bounds and limits (N,), which pairs are candidates (P,) and how many."""
    starts = np.searchsorted(body_scene, np.arange(b + 1))
    boxed = np.isfinite(rows[:, 0])
    lo, hi = _wall_limits(rows, r, starts)
    pi, pj, pair_start = _pairs_of(starts)
    bound, limit = _bounds(v, w, m, r, starts, rough, skin)
    candidate = np.empty(len(pi), np.bool_)
    links = _candidates(p, r, pi, pj, bound * dt, candidate)
    return starts, boxed, lo, hi, pi, pj, pair_start, bound, limit, candidate, links


@njit(cache=True)
def _summed(ints, jv, time, n, b):
    """A frame's records (ints (4, R) as :func:`_round` gives them, impulses (R, 2), times (R,), in event
    order) summed per pair and per wall in event order (``frame_windows.merged``): for each, (i, j) (2, P) or
    body, side (W,), then impulse and shift −Σ t J (·, 2) and first time, keys ascending; and contacts
    per scene (B,)."""
    wall = ints[0] < 0
    sort_key = np.where(wall, ints[3], ints[3] + 4 * n)  # walls (body·4 + side < 4N) before pairs
    order = np.argsort(sort_key, kind="mergesort")  # stable: each key's contacts stay in event order
    keys, width = np.empty(len(order), np.int64), 4
    impulse, shift, first = np.zeros((len(order), 2)), np.zeros((len(order), 2)), np.full(len(order), np.inf)
    count, walls, k, last = np.zeros(b, np.int64), 0, -1, -1
    for q in range(len(order)):
        at = order[q]
        count[ints[2, at]] += 1
        if sort_key[at] != last:
            k, last = k + 1, sort_key[at]
            keys[k] = ints[3, at]
            walls += wall[at]
        impulse[k, 0] += jv[at, 0]
        impulse[k, 1] += jv[at, 1]
        shift[k, 0] += -(time[at] * jv[at, 0])
        shift[k, 1] += -(time[at] * jv[at, 1])
        first[k] = min(first[k], time[at])
    k += 1
    pair_keys, wall_keys = keys[walls:k], keys[:walls]
    pairs = (np.stack((pair_keys // n, pair_keys % n)), impulse[walls:k].copy(), shift[walls:k].copy(),
             first[walls:k].copy())
    return pairs, (wall_keys // width, wall_keys % width, impulse[:walls].copy(), shift[:walls].copy(),
                   first[:walls].copy()), count


@njit(cache=True)
def _pairs_of(starts):
    """Every pair i < j of each scene, scene by scene in (i, j) order (the torch solver's candidate order):
    pi, pj (P,) and where each scene's pairs start (B + 1,)."""
    b, total = len(starts) - 1, 0
    for s in range(b):
        k = starts[s + 1] - starts[s]
        total += k * (k - 1) // 2
    pi, pj, first = np.empty(total, np.int64), np.empty(total, np.int64), np.empty(b + 1, np.int64)
    at = 0
    for s in range(b):
        first[s] = at
        for i in range(starts[s], starts[s + 1]):
            for j in range(i + 1, starts[s + 1]):
                pi[at], pj[at] = i, j
                at += 1
    first[b] = at
    return pi, pj, first


@njit(cache=True)
def _wall_limits(rows, r, starts):
    """Where each centre meets the walls of its scene's box row (B, 4): lo, hi (N, 2) (NaN: free space)."""
    n = len(r)
    lo, hi = np.empty((n, 2)), np.empty((n, 2))
    for s in range(len(starts) - 1):
        for i in range(starts[s], starts[s + 1]):
            lo[i, 0], lo[i, 1] = rows[s, 0] + r[i], rows[s, 1] + r[i]
            hi[i, 0], hi[i, 1] = rows[s, 2] - r[i], rows[s, 3] - r[i]
    return lo, hi


@njit(cache=True)
def _bounds(v, w, m, r, starts, rough, skin):
    """The torch solver's speed bounds of a small scene's bodies (``frame_solver._Frame``), in its
    arithmetic: s_i = min(|v_i| (+ |ω_i| r_i) + skin × the scene's top, √(2E/m_i)). Returns the bounds
    and the limits √(2E/m_i) (N,) each."""
    n = len(m)
    speed, bound, limit = np.empty(n), np.empty(n), np.empty(n)
    for s in range(len(starts) - 1):
        a, b = starts[s], starts[s + 1]
        energy, spun, top = 0.0, 0.0, 0.0
        for i in range(a, b):
            sq = v[i, 0] * v[i, 0] + v[i, 1] * v[i, 1]
            energy += 0.5 * m[i] * sq
            speed[i] = math.sqrt(sq)
            if rough:
                spun += 0.25 * m[i] * (r[i] * r[i]) * (w[i] * w[i])
                speed[i] = speed[i] + abs(w[i]) * r[i]
            top = max(top, speed[i])
        if rough:
            energy = energy + spun
        for i in range(a, b):
            limit[i] = math.sqrt(2.0 * energy / m[i])
            bound[i] = min(speed[i] + top * skin, limit[i])
    return bound, limit


@njit(cache=True)
def _candidates(p, r, pi, pj, budget, out):
    """Which pairs may touch while each body keeps within its budget (bound × dt): gap ≤ b_i + b_j, into
    ``out`` (P,) bool; returns how many."""
    count = 0
    for k in range(len(pi)):
        i, j = pi[k], pj[k]
        dx, dy = p[j, 0] - p[i, 0], p[j, 1] - p[i, 1]
        out[k] = math.sqrt(dx * dx + dy * dy) - r[i] - r[j] <= budget[i] + budget[j]
        count += out[k]
    return count


@njit(cache=True)
def _round(p, v, w, turn, peak, clock, m, r, e, mu, lo, hi, boxed, starts, pi, pj, pair_start, candidate, units,
           done, normal_done, impulse, span, advance, rough, tol, round_off):
    """One round: the impulses (K', 2) of the last round's contacts ``done`` (4, K') and their normals
    (K', 2) applied, then every scene of ``units`` to its next contact (``advance``; else the rest of the
    frame flown: the cap). Returns this round's contacts, pairs then walls, each in the order of ``units``:
    ints (4, K) first (−1: a wall), second, scene, key (i·N + j or body·4 + side); normal, rel_vel (K, 2);
    the SCALARS rows (9, K); the scenes that stopped at a contact (still running)."""
    for k in range(done.shape[1]):
        _apply(v, w, peak, m, r, done[0, k], done[1, k], normal_done[k, 0], normal_done[k, 1], impulse[k, 0],
               impulse[k, 1], rough, round_off)
    u, n = len(units), len(m)
    ints, normal, rel_vel, scalars = np.empty((4, u), np.int64), np.empty((u, 2)), np.empty((u, 2)), np.empty((9, u))
    running, walls, stopped, n_pairs, n_walls = np.empty(u, np.int64), np.empty((3, u), np.int64), 0, 0, 0
    for q in range(u):
        s = units[q]
        a, b, left = starts[s], starts[s + 1], span - clock[s]
        if not advance:
            _fly(p, v, w, turn, left, rough, a, b)
            continue
        t_pair, kp, t_wall, wb, ws = _next_contact(p, v, r, lo, hi, boxed[s], a, b, pi, pj, pair_start[s],
                                                   pair_start[s + 1], candidate, tol)
        t_next = min(t_pair, t_wall)
        if not t_next <= left:  # none before the frame ends: the scene is done
            _fly(p, v, w, turn, left, rough, a, b)
            clock[s] = span
            continue
        _fly(p, v, w, turn, t_next, rough, a, b)
        clock[s] = clock[s] + t_next
        running[stopped] = s
        stopped += 1
        if t_pair <= t_wall:  # a pair wins a tie with a wall
            i, j = pi[kp], pj[kp]
            dx, dy = p[j, 0] - p[i, 0], p[j, 1] - p[i, 1]
            d = max(math.sqrt(dx * dx + dy * dy), 1e-300)
            _contact(ints, normal, rel_vel, scalars, n_pairs, i, j, s, i * n + j, dx / d, dy / d, v[j, 0] - v[i, 0],
                     v[j, 1] - v[i, 1], m[i], m[j], e[i], mu[i], w[i], w[j], r[i], r[j], clock[s])
            n_pairs += 1
        else:
            walls[0, n_walls], walls[1, n_walls], walls[2, n_walls] = wb, ws, s
            n_walls += 1
    for q in range(n_walls):  # walls after every pair, as the torch loop concatenates them
        i, side, s = walls[0, q], walls[1, q], walls[2, q]
        _contact(ints, normal, rel_vel, scalars, n_pairs + q, -1, i, s, i * 4 + side, WALL_NORMALS[side, 0],
                 WALL_NORMALS[side, 1], v[i, 0], v[i, 1], math.inf, m[i], e[i], mu[i], 0.0, w[i], 0.0, r[i], clock[s])
    k = n_pairs + n_walls
    return ints[:, :k].copy(), normal[:k].copy(), rel_vel[:k].copy(), scalars[:, :k].copy(), running[:stopped].copy()


@njit(cache=True)
def _next_contact(p, v, r, lo, hi, boxed, a, b, pi, pj, k0, k1, candidate, tol):
    """A scene's (bodies a..b−1, pairs k0..k1−1) next contact from now: the earliest candidate pair
    (time, pair index) and the earliest wall (time, body, side); the lowest index wins a tie, as the
    torch loop's argmin does. inf and −1 where there is none."""
    t_pair, kp = math.inf, -1
    for k in range(k0, k1):
        if candidate[k]:
            i, j = pi[k], pj[k]
            t = _pair_time(p[j, 0] - p[i, 0], p[j, 1] - p[i, 1], v[j, 0] - v[i, 0], v[j, 1] - v[i, 1], r[i] + r[j],
                           tol)
            if t < t_pair:
                t_pair, kp = t, k
    t_wall, wb, ws = math.inf, -1, -1
    if boxed:
        for i in range(a, b):
            t, side = _wall_time(p[i, 0], p[i, 1], v[i, 0], v[i, 1], lo[i, 0], lo[i, 1], hi[i, 0], hi[i, 1], tol)
            if t < t_wall:
                t_wall, wb, ws = t, i, side
    return t_pair, kp, t_wall, wb, ws


@njit(cache=True)
def _contact(ints, normal, rel_vel, scalars, k, first, second, s, key, nx, ny, ux, uy, m1, m2, e, mu, w1, w2, r1, r2,
             t):
    """Contact k of a round's tables (see :func:`_round`)."""
    ints[0, k], ints[1, k], ints[2, k], ints[3, k] = first, second, s, key
    normal[k, 0], normal[k, 1], rel_vel[k, 0], rel_vel[k, 1] = nx, ny, ux, uy
    scalars[0, k], scalars[1, k], scalars[2, k], scalars[3, k], scalars[4, k] = m1, m2, e, mu, w1
    scalars[5, k], scalars[6, k], scalars[7, k], scalars[8, k] = w2, r1, r2, t


@njit(cache=True)
def _apply(v, w, peak, m, r, first, second, nx, ny, jx, jy, rough, round_off):
    """J on ``second`` and −J on ``first`` (−1: a wall), in the torch loop's arithmetic: v ± J/m; rough,
    ω −= (2 / (m r)) J·t on both, J·t below round_off |J| taken as 0; each one's peak speed kept."""
    if first >= 0:
        v[first, 0] = v[first, 0] - jx / m[first]
        v[first, 1] = v[first, 1] - jy / m[first]
    v[second, 0] = v[second, 0] + jx / m[second]
    v[second, 1] = v[second, 1] + jy / m[second]
    if rough:
        along = jx * -ny + jy * nx
        if abs(along) <= round_off * math.sqrt(jx * jx + jy * jy):
            along = 0.0
        if first >= 0:
            w[first] = w[first] - 2.0 / (m[first] * r[first]) * along
        w[second] = w[second] - 2.0 / (m[second] * r[second]) * along
    if first >= 0:
        peak[first] = max(peak[first], math.sqrt(v[first, 0] * v[first, 0] + v[first, 1] * v[first, 1]))
    peak[second] = max(peak[second], math.sqrt(v[second, 0] * v[second, 0] + v[second, 1] * v[second, 1]))


_stamped(_setup, _summed, _pairs_of, _wall_limits, _bounds, _candidates, _round, _next_contact, _contact, _apply)

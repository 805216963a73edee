"""The frame solver's compiled path (numba): every contact of a frame in time order, one call per batch.

``engine="solver"`` runs here under inference; the torch frame solver (``frame_solver.py``) stays the
path for gradients (training, ``identify``). The physics is DESIGN §1's, rough disks included: closed
contact times, eq. 4 along the normal, Coulomb friction along t = (−n_y, n_x) with m_t = m_r / 3,
ω_k −= r_k J_t / I_k. It shares no code with the exact engine (``exact.py``, the independent
reference); tolerances come in as arguments, so a cached compilation never holds a stale one.
``docs/compiled.md`` says why numba, with the measurements.

Small scenes (``small_rollout``, ≤ ``SPLIT_MIN_BODIES`` bodies each): one call rolls a whole batch out
for all its frames. Each scene has its own clock and takes its contacts one at a time, exactly as
the torch loop takes a unit's (``event_loop.py``)::

    each iteration:  t_next = earliest contact time over every pair and wall of the scene, from now
                     every body of the scene flies min(t_next, dt − clock)
                     the earliest contact fires (a pair before a wall, then the lowest index)

with the torch loop's arithmetic in the torch loop's order, so its frames agree to round-off of
round-off (tested to 1e-12 m).

Big scenes (:class:`BigState`, one scene a call per frame): event-driven with local clocks. Each body
keeps its position at the time its velocity last changed and its next event (a partner body, a wall,
or its exit from its neighbour circle); a tournament tree over the bodies gives the earliest one in
O(log N). After a contact only the two bodies, and the listed neighbours whose next event named one
of them, are looked at again. Candidates come from a neighbour list with a skin: each body has an
anchor (where it was when its row was made) and stays within h of it; two bodies whose anchors lie
r_i + r_j + 2h apart or more cannot touch, so each row lists the others within that. A body reaching
its circle is anchored again where it is, alone: its row is made anew from a cell grid of the
anchors (cells of side ≥ 2 r_max + 2h, so nine cells hold every partner), and it leaves or joins
the rows of the bodies around it. No event rebuilds the whole list (only a row past its capacity,
or an anchor past the grid, which is then laid again), so a frame costs O(events + N), whatever
the fastest body does. The whole state is kept from frame to frame.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

NONE = -6  # a body's next-event partner codes: >= 0 a body, -1..-4 the walls xmin, ymin, xmax, ymax
REBUILD = -5  # the body reaches the edge of its neighbour circle: it is anchored again
SKIN_RADII = 4.0  # the list's skin 2h, at least, in mean radii (crowded boxes: 2 and 8 cost more)
ROW_TARGET = 8.0  # a sparse scene's skin grows until a row holds about this many (fewer bodies anchored again:
# 1,000 / 10,000 disks at packing 0.05, 10 frames, 2.2 / 28 ms at 4 mean radii, 1.5 / 17 at 12)
LIST_SLACK = 1e-9  # m; a pair within r_i + r_j + 2h + this is listed, so round-off drops none
GRID_MARGIN = 0.25  # the anchor grid reaches this share of the scene's extent past it (free space spreads)
ROW_ROOM = 1.5  # a row holds this × the longest row at the last full build (+ ROW_SPARE); past it, a rebuild
ROW_SPARE = 8
# A small scene that nothing of comes within GUARD_GAP of touching before the frame ends just flies: in
# free flight a receding pair never approaches, and round-off moves a body by ~1e-15 m a frame, so the
# frames it skips are those whose scan would find nothing (bit for bit the same frames, tested)
GUARD_GAP = 1e-7  # m
WALL_NORMALS = np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0]])  # into the box, sides 0..3


@njit(cache=True)
def _pair_time(dx, dy, ux, uy, sigma, tol):
    """Time until |d + u t| = sigma, inf if the normal approach is slower than ``tol``; 0 if touching
    or overlapping and approaching (the discriminant |u|² σ² − (d × u)², free of cancellation)."""
    return _pair_times(dx, dy, ux, uy, sigma, 0.0, tol)[0]


@njit(cache=True)
def _pair_times(dx, dy, ux, uy, sigma, gap, tol):
    """:func:`_pair_time`, and the time until the two come within ``gap`` of touching (the same
    approach test: a pair it calls receding never approaches in free flight, see GUARD_GAP)."""
    b = dx * ux + dy * uy
    if not b < 0.0:  # not approaching at all: no root to take (the same answer as the test below)
        return math.inf, math.inf
    dist = math.hypot(dx, dy)  # as torch.hypot (a root of the sum of squares differs in the last bit)
    if not b < -tol * dist:
        return math.inf, math.inf
    cross, speed2 = dx * uy - dy * ux, ux * ux + uy * uy
    return _root(dist, b, cross, speed2, sigma), _root(dist, b, cross, speed2, sigma + gap)


@njit(cache=True)
def _root(dist, b, cross, speed2, sigma):
    """The smaller root of |d + u t| = sigma for an approaching pair, in its stable form."""
    disc = speed2 * (sigma * sigma) - cross * cross
    c = (dist - sigma) * (dist + sigma)
    if c <= 0.0:
        return 0.0
    if disc < 0.0:
        return math.inf
    return c / (math.sqrt(disc) - b)


@njit(cache=True)
def _wall_time(x, y, ux, uy, lo_x, lo_y, hi_x, hi_y, tol):
    """Time and side (0..3 = xmin, ymin, xmax, ymax) of the first wall a centre at (x, y) moving at
    (ux, uy) reaches, its box shrunk by the radius to [lo, hi]; (inf, −1) if it moves at none. On a
    tie the lower side wins (the torch loop's argmin over the four)."""
    t, side = math.inf, -1
    if ux < -tol:
        t, side = max((lo_x - x) / ux, 0.0), 0
    elif ux > tol:
        t, side = max((hi_x - x) / ux, 0.0), 2
    if uy < -tol:
        ty, sy = max((lo_y - y) / uy, 0.0), 1
    elif uy > tol:
        ty, sy = max((hi_y - y) / uy, 0.0), 3
    else:
        return t, side
    if ty < t or (ty == t and sy < side):
        return ty, sy
    return t, side


@njit(cache=True)
def _wall_guard(x, y, ux, uy, lo_x, lo_y, hi_x, hi_y, gap, tol):
    """Time until a centre comes within ``gap`` of its walls (those :func:`_wall_time` watches)."""
    return _wall_time(x, y, ux, uy, lo_x + gap, lo_y + gap, hi_x - gap, hi_y - gap, tol)[0]


@njit(cache=True)
def _kick(vel, spin, mass, radius, e, mu, rough, round_off, first, second, nx, ny, ux, uy):
    """The impulse J = J_n n + J_t t on ``second`` (−J on ``first``; first = −1: a wall, infinite mass,
    no spin) for normal n and u = v_second − v_first; velocities and, rough, spins updated in place."""
    m2 = mass[second]
    m_r = m2 if first < 0 else m2 / (1.0 - m2 / -mass[first])  # m₁m₂/(m₁+m₂), as the torch kernel writes it
    j_n = ((-1.0 - e) * m_r) * (ux * nx + uy * ny)
    jx, jy = j_n * nx, j_n * ny
    tx, ty = -ny, nx
    if rough:
        slip = ux * tx + uy * ty
        if first >= 0:
            slip = slip - spin[first] * radius[first]
        slip = slip - spin[second] * radius[second]
        bound = mu * j_n
        j_t = max(min(-(m_r / 3.0) * slip, bound), -bound)
        jx, jy = jx + j_t * tx, jy + j_t * ty
    if first >= 0:
        vel[first, 0] -= jx / mass[first]
        vel[first, 1] -= jy / mass[first]
    vel[second, 0] += jx / m2
    vel[second, 1] += jy / m2
    if rough:  # the torque of J·t at each rim; J along n alone gives round-off, not a torque
        along = jx * tx + jy * ty
        if abs(along) <= round_off * math.sqrt(jx * jx + jy * jy):
            along = 0.0
        if first >= 0:
            spin[first] -= 2.0 / (mass[first] * radius[first]) * along
        spin[second] -= 2.0 / (m2 * radius[second]) * along


# --- small scenes: a batch, every frame, one call -------------------------------------------------
@njit(cache=True)
def small_rollout(pos, vel, spin, mass, radius, e, mu, box, starts, steps, rows, dt, rough, cap, tol, round_off):
    """Roll every scene of a batch out for its own ``steps[s]`` frames of ``dt``.

    pos, vel (N, 2), spin (N,) at frame 0; mass, radius, e, mu (N,) (e, μ the scene's, per body);
    box (B, 4) rows (NaN: free space); starts (B + 1,) each scene's first body; steps (B,); rows (B + 1,)
    where each scene's frames start in the outputs (Σ (steps + 1) × bodies before it); rough: track
    spins (a smooth batch never touches them); cap: contacts a scene may take in one frame.
    Returns positions, velocities (R, 2) and spins, angles (R,) (rough only: (0,) for a smooth batch),
    scene by scene, each scene's block its frames (steps + 1, n) in order (a reshape gives its trajectory,
    no copy), contacts per scene (B,), and per scene the first frame past the cap (−1: none; the frames
    after it are left 0)."""
    n_rows, spun = rows[-1], rows[-1] if rough else 0
    out_p, out_v, out_w, out_a = np.zeros((n_rows, 2)), np.zeros((n_rows, 2)), np.zeros(spun), np.zeros(spun)
    count, capped = np.zeros(len(steps), np.int64), np.full(len(steps), -1, np.int64)
    p, v, w, turn = pos.copy(), vel.copy(), spin.copy(), np.zeros(len(mass))
    lo, hi = np.empty((len(mass), 2)), np.empty((len(mass), 2))
    for s in range(len(steps)):
        a, b = starts[s], starts[s + 1]
        for i in range(a, b):
            lo[i, 0], lo[i, 1] = box[s, 0] + radius[i], box[s, 1] + radius[i]
            hi[i, 0], hi[i, 1] = box[s, 2] - radius[i], box[s, 3] - radius[i]
        _keep(out_p, out_v, out_w, out_a, rows[s], p, v, w, turn, a, b, rough)
        safe = 0.0  # nothing known yet: the first frame looks
        for f in range(1, steps[s] + 1):
            for i in range(a, b):
                turn[i] = 0.0
            if safe > dt:  # nothing can touch in this frame: its scan would find nothing
                _fly(p, v, w, turn, dt, rough, a, b)
                k, safe = 0, safe - dt
            else:
                k, safe = _small_frame(p, v, w, turn, mass, radius, e, mu, lo, hi, a, b, box[s, 0] == box[s, 0],
                                       dt, rough, cap, tol, round_off)
            count[s] += k
            if k >= cap:
                capped[s] = f
                break
            at = rows[s] + f * (b - a)
            for i in range(a, b if rough else a):  # the angle so far: the last frame's plus this one's turn
                turn[i] = turn[i] + out_a[at - (b - a) + i - a]
            _keep(out_p, out_v, out_w, out_a, at, p, v, w, turn, a, b, rough)
    return out_p, out_v, out_w, out_a, count, capped


@njit(cache=True)
def _keep(out_p, out_v, out_w, out_a, at, p, v, w, angle, a, b, rough):
    """Bodies a..b−1 of (p, v, and rough, ω and angle) into the outputs' rows from ``at``."""
    for i in range(a, b):
        row = at + i - a
        out_p[row, 0], out_p[row, 1], out_v[row, 0], out_v[row, 1] = p[i, 0], p[i, 1], v[i, 0], v[i, 1]
        if rough:
            out_w[row], out_a[row] = w[i], angle[i]


@njit(cache=True)
def _small_frame(p, v, w, turn, m, r, e, mu, lo, hi, a, b, boxed, span, rough, cap, tol, round_off):
    """Bodies a..b−1 (one scene) through the frame [0, span] in place (p, v, ω, and the angle turned in
    it). Returns the frame's contacts (``cap``: it stopped there) and a time from the frame's end before
    which nothing of the scene comes within GUARD_GAP of touching. The torch loop's steps, in its order."""
    clock, fired = 0.0, 0
    while True:
        t_pair, pi, pj, guard = math.inf, -1, -1, math.inf
        for i in range(a, b):
            for j in range(i + 1, b):
                t, g = _pair_times(p[j, 0] - p[i, 0], p[j, 1] - p[i, 1], v[j, 0] - v[i, 0], v[j, 1] - v[i, 1],
                                   r[i] + r[j], GUARD_GAP, tol)
                guard = min(guard, g)
                if t < t_pair:
                    t_pair, pi, pj = t, i, j
        t_wall, wb, ws = math.inf, -1, -1
        if boxed:
            for i in range(a, b):
                t, side = _wall_time(p[i, 0], p[i, 1], v[i, 0], v[i, 1], lo[i, 0], lo[i, 1], hi[i, 0], hi[i, 1], tol)
                if t < t_wall:
                    t_wall, wb, ws = t, i, side
                guard = min(guard, _wall_guard(p[i, 0], p[i, 1], v[i, 0], v[i, 1], lo[i, 0], lo[i, 1], hi[i, 0],
                                               hi[i, 1], GUARD_GAP, tol))
        t_next = min(t_pair, t_wall)
        left = span - clock
        if fired == cap or not t_next <= left:
            _fly(p, v, w, turn, left, rough, a, b)
            return fired, guard - left
        _fly(p, v, w, turn, t_next, rough, a, b)
        clock = clock + t_next  # 0 + t is t: the torch loop's first step, bit for bit
        if t_pair <= t_wall:
            dx, dy = p[pj, 0] - p[pi, 0], p[pj, 1] - p[pi, 1]
            d = max(math.sqrt(dx * dx + dy * dy), 1e-300)
            _kick(v, w, m, r, e[pi], mu[pi], rough, round_off, pi, pj, dx / d, dy / d, v[pj, 0] - v[pi, 0],
                  v[pj, 1] - v[pi, 1])
        else:
            _kick(v, w, m, r, e[wb], mu[wb], rough, round_off, -1, wb, WALL_NORMALS[ws, 0], WALL_NORMALS[ws, 1],
                  v[wb, 0], v[wb, 1])
        fired += 1


@njit(cache=True)
def _fly(p, v, w, turn, step, rough, a, b):
    """Bodies a..b−1 fly for ``step`` (and turn, rough)."""
    for i in range(a, b):
        p[i, 0] = p[i, 0] + v[i, 0] * step
        p[i, 1] = p[i, 1] + v[i, 1] * step
        if rough:
            turn[i] = turn[i] + w[i] * step


# --- big scenes: one scene, one frame, one call ---------------------------------------------------
class BigState:
    """A big scene between frames: each body's state at its own clock t_loc (≤ 0: times count from the
    frame's start), its next event, the tournament tree over them, the anchors and rows of the
    neighbour list (rows (N, room), counts (N,)) and the anchor grid (cells as linked lists).

    pos, vel (N, 2), spin (N,) the scene at frame 0; mass, radius (N,); the scene's e and μ; box (4,)
    (NaN: free space). :meth:`frame` advances it by ``dt`` (one compiled call)."""

    def __init__(self, pos, vel, spin, mass, radius, e, mu, box, rough: bool):
        n = len(mass)
        self.p, self.v, self.w = np.array(pos, np.float64), np.array(vel, np.float64), np.array(spin, np.float64)
        self.angle, self.t_loc = np.zeros(n), np.zeros(n)
        self.m, self.r, self.e, self.mu, self.box, self.rough = mass, radius, float(e), float(mu), box, rough
        self.next_t, self.partner = np.full(n, math.inf), np.full(n, NONE, np.int64)
        size = 1 << max(n - 1, 0).bit_length()  # leaves of the tournament tree
        self.tree_t, self.tree_i = np.full(2 * size, math.inf), np.full(2 * size, -1, np.int64)
        self.h = _half_skin(self.p, radius, box)
        self.anchor, self.rows, self.count = np.zeros((n, 2)), np.zeros((n, 1), np.int32), np.zeros(n, np.int64)
        self.grid = np.zeros(5)  # x0, y0, cell side, nx, ny
        self.head, self.after, self.before, self.cell = (np.zeros(1, np.int64), np.zeros(n, np.int64),
                                                        np.zeros(n, np.int64), np.zeros(n, np.int64))
        self.started, self.rebuilds, self.anchored = False, 0, 0

    def frame(self, dt: float, cap: int, tol: float, round_off: float, pos, vel, spin, angle) -> int:
        """Advance by ``dt``; the state at the frame's end into pos, vel (N, 2), spin, angle (N,). Returns
        the frame's contacts (``cap``: it stopped there, and the state is left as it was then)."""
        fired, self.rows, self.head, rebuilds, anchored = _big_frame(
            self.p, self.v, self.w, self.angle, self.t_loc, self.next_t, self.partner, self.tree_t, self.tree_i,
            self.m, self.r, self.e, self.mu, self.box, dt, self.rough, cap, tol, round_off, self.anchor, self.h,
            self.rows, self.count, self.grid, self.head, self.after, self.before, self.cell, self.started,
            pos, vel, spin, angle)
        self.started, self.rebuilds, self.anchored = True, self.rebuilds + rebuilds, self.anchored + anchored
        return fired


def _half_skin(pos: np.ndarray, radius: np.ndarray, box: np.ndarray) -> float:
    """h: SKIN_RADII mean radii of skin, or in a sparse scene as much as lets a row hold ~ROW_TARGET
    bodies (from the mean density: the box's area, or the bounding box of the bodies in free space)."""
    if not len(radius):
        return 0.0
    r = float(radius.mean())
    lo, hi = (box[:2], box[2:]) if box[0] == box[0] else (pos.min(0), pos.max(0))
    density = len(radius) / max(float(np.prod(hi - lo)), len(radius) * math.pi * r * r)
    return 0.5 * max(SKIN_RADII * r, math.sqrt(ROW_TARGET / (math.pi * density)) - 2.0 * r)


@njit(cache=True)
def _big_frame(p, v, w, th, t_loc, next_t, partner, tree_t, tree_i, m, r, e, mu, box, span, rough, cap, tol,
               round_off, anchor, h, rows, count, grid, head, after, before, cell, started, out_p, out_v, out_w,
               out_a):
    """The event loop of :meth:`BigState.frame`, from its fields; returns (contacts, rows, head, full
    rebuilds, bodies anchored again)."""
    n = len(m)
    boxed, rebuilds, anchored, fired = box[0] == box[0], 0, 0, 0
    stale = np.empty(n, np.int64)  # bodies whose next event named one that changed
    if n and (not started or _off_grid(anchor, grid)):
        rows, head = _rebuild(0.0, p, v, w, th, t_loc, next_t, partner, tree_t, tree_i, r, box, boxed, rough,
                              anchor, h, count, grid, after, before, cell, tol)
        rebuilds += 1
    while n:
        t, k = tree_t[1], tree_i[1]
        if not t <= span:
            break
        code = partner[k]
        if code == REBUILD:
            anchored += 1
            if not _reanchor(k, t, p, v, w, th, t_loc, next_t, partner, tree_t, tree_i, r, box, boxed, rough,
                             anchor, h, rows, count, grid, head, after, before, cell, stale, tol):
                rows, head = _rebuild(t, p, v, w, th, t_loc, next_t, partner, tree_t, tree_i, r, box, boxed,
                                      rough, anchor, h, count, grid, after, before, cell, tol)
                rebuilds += 1
            continue
        if fired == cap:
            return fired, rows, head, rebuilds, anchored
        i, j = (min(k, code), max(k, code)) if code >= 0 else (k, k)
        _sync(i, t, p, v, w, th, t_loc, rough)
        _sync(j, t, p, v, w, th, t_loc, rough)
        if code >= 0:
            dx, dy = p[j, 0] - p[i, 0], p[j, 1] - p[i, 1]
            d = max(math.sqrt(dx * dx + dy * dy), 1e-300)
            _kick(v, w, m, r, e, mu, rough, round_off, i, j, dx / d, dy / d, v[j, 0] - v[i, 0], v[j, 1] - v[i, 1])
        else:
            side = -code - 1
            _kick(v, w, m, r, e, mu, rough, round_off, -1, k, WALL_NORMALS[side, 0], WALL_NORMALS[side, 1],
                  v[k, 0], v[k, 1])
        fired += 1
        waiting = 0
        for a in range(i, j + 1, max(j - i, 1)):  # i, then j (once for a wall): whoever waited for them
            for q in range(count[a]):
                b = rows[a, q]
                if (partner[b] == i or partner[b] == j) and b != i and b != j:
                    partner[b], stale[waiting] = NONE, b  # NONE: each is found once
                    waiting += 1
        for a in range(i, j + 1, max(j - i, 1)):
            _refresh(a, t, p, v, r, t_loc, next_t, partner, box, boxed, rows, count, anchor, h, tol)
            _climb(tree_t, tree_i, next_t, a)
        for q in range(waiting):
            _refresh(stale[q], t, p, v, r, t_loc, next_t, partner, box, boxed, rows, count, anchor, h, tol)
            _climb(tree_t, tree_i, next_t, stale[q])
    for i in range(n):  # the frame's end, and the clocks shifted so that the next frame starts at 0
        dt = span - t_loc[i]
        out_p[i, 0], out_p[i, 1] = p[i, 0] + v[i, 0] * dt, p[i, 1] + v[i, 1] * dt
        out_v[i, 0], out_v[i, 1], out_w[i], out_a[i] = v[i, 0], v[i, 1], w[i], th[i] + w[i] * dt if rough else 0.0
        t_loc[i] -= span
        next_t[i] -= span
    for node in range(len(tree_t)):
        tree_t[node] -= span
    return fired, rows, head, rebuilds, anchored


@njit(cache=True)
def _sync(i, t, p, v, w, th, t_loc, rough):
    """Fly body i to time t (its velocity is about to change, or it is anchored again)."""
    step = t - t_loc[i]
    p[i, 0] = p[i, 0] + v[i, 0] * step
    p[i, 1] = p[i, 1] + v[i, 1] * step
    if rough:
        th[i] = th[i] + w[i] * step
    t_loc[i] = t


@njit(cache=True)
def _refresh(i, t, p, v, r, t_loc, next_t, partner, box, boxed, rows, count, anchor, h, tol):
    """Body i's next event from time t: its earliest listed pair (the lowest partner on a tie), then a
    wall, then its exit from its circle; stored as a time and a partner code."""
    xi, yi = p[i, 0] + v[i, 0] * (t - t_loc[i]), p[i, 1] + v[i, 1] * (t - t_loc[i])
    best, who = math.inf, NONE
    for q in range(count[i]):
        j = rows[i, q]
        dt = t - t_loc[j]
        tt = _pair_time(p[j, 0] + v[j, 0] * dt - xi, p[j, 1] + v[j, 1] * dt - yi, v[j, 0] - v[i, 0],
                        v[j, 1] - v[i, 1], r[i] + r[j], tol)
        if tt < best or (tt == best and tt < math.inf and j < who):
            best, who = tt, j
    if boxed:
        tw, side = _wall_time(xi, yi, v[i, 0], v[i, 1], box[0] + r[i], box[1] + r[i], box[2] - r[i], box[3] - r[i],
                              tol)
        if tw < best:
            best, who = tw, -side - 1
    te = _exit_time(xi - anchor[i, 0], yi - anchor[i, 1], v[i, 0], v[i, 1], h)
    if te < best:
        best, who = te, REBUILD
    next_t[i], partner[i] = t + best, who


@njit(cache=True)
def _exit_time(ox, oy, ux, uy, radius):
    """Time until a point at offset o from a circle's centre, moving at u, reaches the circle of
    ``radius`` (inf if it does not move; 0 if it is out already)."""
    a = ux * ux + uy * uy
    if a == 0.0:
        return math.inf
    b = ox * ux + oy * uy
    c = ox * ox + oy * oy - radius * radius
    root = math.sqrt(max(b * b - a * c, 0.0))
    t = -c / (b + root) if b > 0.0 else (root - b) / a  # the positive root, each in its stable form
    return max(t, 0.0)


@njit(cache=True)
def _pick(tree_t, tree_i, node):
    """A node of the tournament tree takes the earlier of its children (the left, lower bodies, on a tie)."""
    a, b = 2 * node, 2 * node + 1
    at = a if tree_t[a] <= tree_t[b] else b
    tree_t[node], tree_i[node] = tree_t[at], tree_i[at]


@njit(cache=True)
def _climb(tree_t, tree_i, next_t, i):
    """Body i's event changed: mend the tree on its way to the root (times kept in the nodes), up to the
    first node whose winner stays as it was (every node above it then does too)."""
    node = len(tree_t) // 2 + i
    tree_t[node] = next_t[i]
    node //= 2
    while node >= 1:
        t, k = tree_t[node], tree_i[node]
        _pick(tree_t, tree_i, node)
        if tree_t[node] == t and tree_i[node] == k:
            return
        node //= 2


# --- the neighbour list: anchors, their grid, the rows ---------------------------------------------
@njit(cache=True)
def _rebuild(t, p, v, w, th, t_loc, next_t, partner, tree_t, tree_i, r, box, boxed, rough, anchor, h, count,
             grid, after, before, cell, tol):
    """Every body flown to t and anchored there; the grid laid over the anchors, the rows made, every
    next event found and the tree built. Returns the rows and the grid's cell heads."""
    n = len(r)
    for i in range(n):
        _sync(i, t, p, v, w, th, t_loc, rough)
        anchor[i, 0], anchor[i, 1] = p[i, 0], p[i, 1]
    head = _lay_grid(anchor, r, h, grid, after, before, cell)
    longest, rows = 0, np.empty((1, 1), np.int32)
    for i in range(n):  # how long the rows are, to size them
        longest = max(longest, _row(i, anchor, r, h, grid, head, after, cell, rows, count, 0))
    rows = np.empty((n, int(ROW_ROOM * longest) + ROW_SPARE), np.int32)
    for i in range(n):
        count[i] = _row(i, anchor, r, h, grid, head, after, cell, rows, count, 1)
    size = len(tree_t) // 2
    for i in range(n):
        _refresh(i, t, p, v, r, t_loc, next_t, partner, box, boxed, rows, count, anchor, h, tol)
    for i in range(size):
        tree_t[size + i], tree_i[size + i] = (next_t[i], i) if i < n else (math.inf, -1)
    for node in range(size - 1, 0, -1):
        _pick(tree_t, tree_i, node)
    return rows, head


@njit(cache=True)
def _lay_grid(anchor, r, h, grid, after, before, cell):
    """The grid over the anchors and GRID_MARGIN past them (cells of side ≥ the listing reach, at most
    ~N of them) into grid = (x0, y0, side, nx, ny), every body linked into its cell; returns the heads."""
    n = len(r)
    x0, y0, x1, y1, r_max = math.inf, math.inf, -math.inf, -math.inf, 0.0
    for i in range(n):
        x0, y0 = min(x0, anchor[i, 0]), min(y0, anchor[i, 1])
        x1, y1 = max(x1, anchor[i, 0]), max(y1, anchor[i, 1])
        r_max = max(r_max, r[i])
    reach = 2.0 * r_max + 2.0 * h + LIST_SLACK
    pad = GRID_MARGIN * max(x1 - x0, y1 - y0) + reach
    x0, y0, x1, y1 = x0 - pad, y0 - pad, x1 + pad, y1 + pad
    side = max(reach, math.sqrt((x1 - x0) * (y1 - y0) / n))
    grid[0], grid[1], grid[2] = x0, y0, side
    grid[3], grid[4] = int((x1 - x0) / side) + 1, int((y1 - y0) / side) + 1
    head = np.full(int(grid[3]) * int(grid[4]), -1, np.int64)
    for i in range(n - 1, -1, -1):
        cell[i] = _cell_of(anchor[i, 0], anchor[i, 1], grid)
        _link(i, cell[i], head, after, before)
    return head


@njit(cache=True)
def _off_grid(anchor, grid):
    """Has some anchor left the grid (free space spreads)? Cells would only fill up: it is laid again."""
    x1, y1 = grid[0] + grid[2] * grid[3], grid[1] + grid[2] * grid[4]
    for i in range(len(anchor)):
        if not (grid[0] <= anchor[i, 0] < x1 and grid[1] <= anchor[i, 1] < y1):
            return True
    return False


@njit(cache=True)
def _cell_of(x, y, grid):
    """The cell holding (x, y); a point outside the grid is clamped to its edge (still correct: the
    clamp keeps cells of points closer than a side within one of each other)."""
    nx, ny = int(grid[3]), int(grid[4])
    cx = min(max(int((x - grid[0]) / grid[2]), 0), nx - 1)
    cy = min(max(int((y - grid[1]) / grid[2]), 0), ny - 1)
    return cx * ny + cy


@njit(cache=True)
def _link(i, c, head, after, before):
    after[i], before[i] = head[c], -1
    if head[c] >= 0:
        before[head[c]] = i
    head[c] = i


@njit(cache=True)
def _unlink(i, c, head, after, before):
    if before[i] >= 0:
        after[before[i]] = after[i]
    else:
        head[c] = after[i]
    if after[i] >= 0:
        before[after[i]] = before[i]


@njit(cache=True)
def _row(i, anchor, r, h, grid, head, after, cell, out, count, fill):
    """Body i's partners: the bodies of the nine cells around its anchor whose anchors lie closer than
    r_i + r_j + 2h, into the rows ``out`` (N, room). fill 0: only how many; fill 1: row i written from 0;
    fill 2: appended to row i (from count[i]) and i to each partner's row; −1 if a row is full."""
    ny, at = int(grid[4]), 0 if fill < 2 else count[i]
    cx, cy = cell[i] // ny, cell[i] % ny
    for gx in range(max(cx - 1, 0), min(cx + 2, int(grid[3]))):
        for gy in range(max(cy - 1, 0), min(cy + 2, ny)):
            j = head[gx * ny + gy]
            while j >= 0:
                dx, dy, lim = anchor[j, 0] - anchor[i, 0], anchor[j, 1] - anchor[i, 1], r[i] + r[j] + 2.0 * h + LIST_SLACK
                if j != i and dx * dx + dy * dy < lim * lim:
                    if fill == 1:
                        out[i, at] = j
                    elif fill == 2:
                        room = out.shape[1]
                        if at == room or count[j] == room:
                            return -1
                        out[i, at], out[j, count[j]] = j, i
                        count[j] += 1
                    at += 1
                j = after[j]
    return at


@njit(cache=True)
def _reanchor(i, t, p, v, w, th, t_loc, next_t, partner, tree_t, tree_i, r, box, boxed, rough, anchor, h, rows,
              count, grid, head, after, before, cell, stale, tol):
    """Body i reached its circle at t: anchored where it is, its row made anew (it leaves its old
    partners' rows and joins its new ones'), and its next event and those of the bodies that waited
    for it found again. False if a row ran out of room (the caller rebuilds everything)."""
    _sync(i, t, p, v, w, th, t_loc, rough)
    waiting = 0
    for q in range(count[i]):
        b = rows[i, q]
        for k in range(count[b]):  # i leaves b's row (the last entry takes its place)
            if rows[b, k] == i:
                count[b] -= 1
                rows[b, k] = rows[b, count[b]]
                break
        if partner[b] == i:
            stale[waiting] = b
            waiting += 1
    count[i] = 0
    _unlink(i, cell[i], head, after, before)
    anchor[i, 0], anchor[i, 1] = p[i, 0], p[i, 1]
    cell[i] = _cell_of(p[i, 0], p[i, 1], grid)
    _link(i, cell[i], head, after, before)
    made = _row(i, anchor, r, h, grid, head, after, cell, rows, count, 2)
    if made < 0:
        return False
    count[i] = made
    _refresh(i, t, p, v, r, t_loc, next_t, partner, box, boxed, rows, count, anchor, h, tol)
    _climb(tree_t, tree_i, next_t, i)
    for q in range(waiting):
        _refresh(stale[q], t, p, v, r, t_loc, next_t, partner, box, boxed, rows, count, anchor, h, tol)
        _climb(tree_t, tree_i, next_t, stale[q])
    return True

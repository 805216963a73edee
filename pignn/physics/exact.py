"""Exact event-driven hard-disk solver: the ground truth of DESIGN §2.

It is the independent reference, in NumPy on purpose: the torch contact kernel
(``contact_kernel.py``), which the frame solver, the graphs, the training windows and
the losses share, states the contact and wall times again, and
``tests/physics/test_kernel_vs_exact.py`` holds the kernel against this module.
Only ``APPROACH_TOL`` is shared: a tolerance is a definition, not an implementation.

Disks fly freely between contacts; every contact time is found in closed form
and contacts are resolved one at a time, strictly in time order, with the
impulse of paper eq. 4, ``J = -(1+e) m_r (v_rel . n) n``; walls reflect the
normal velocity component times ``e``.

Rough disks (DESIGN §1, friction μ > 0 or spin ω ≠ 0): uniform disks, I = ½ m r²; ω is constant
between contacts and the angle grows as ω t. At a contact with normal n (first → second body) and
tangent t = (−n_y, n_x), the contact points slip at s = (v₂ − v₁)·t − ω₁ r₁ − ω₂ r₂; the second body
takes the tangential impulse J_t t with J_t = −sign(s) min(μ J_n, m_t |s|),
1/m_t = 1/m₁ + 1/m₂ + r₁²/I₁ + r₂²/I₂ (stick if stopping the slip needs at most μ J_n, else slide; no
tangential restitution), and ω₁ −= r₁ J_t / I₁, ω₂ −= r₂ J_t / I₂. A wall is the first body, with
infinite mass and no spin, n pointing into the box. Spin never changes when disks touch, so the
contact times are the smooth ones; at μ = 0 no friction term is computed and every frame is the
smooth engine's, bit for bit.

Bookkeeping (event-driven MD in the manner of Rapaport): body ``i`` stores its
position at its own local time ``t_loc[i]`` (when its velocity last changed)
and its next event: a time and a partner (a body, a wall, or the edge of its
neighbour-list cell). After an event only the bodies involved, and the bodies
whose next event named one of them, are recomputed; the next event overall is
an ``argmin`` over the N stored times.

Cost, with k neighbours per body:

- N <= ``DENSE_MAX``: every other body is a candidate partner; each event costs
  O(N) (a (R, N) table of contact times for the R ≈ 2–3 rows it touches), memory O(N).
- N > ``DENSE_MAX``: candidates come from a cKDTree neighbour list holding pairs
  within ``r_i + r_j + skin``. A body that drifts ``skin/2`` from where the list
  was built schedules a rebuild event (closed-form, like a wall), so no contact
  is ever missed. Per event: O(k) arithmetic plus two O(N) vector passes
  (argmin and partner check) that numpy runs at ~1 ns per body; per rebuild:
  O(N log N), about once per frame at these speeds. Memory O(N k).

Measured here (2 shared CPU cores, elastic free-space sampler scenes, 50 frames):
~80–150 µs of Python/numpy overhead per event whatever N, so the cost per frame
is about (events per frame) × 100 µs: ~10–30 µs/frame for 5 disks, ~50–150 for
20, ~0.4–1.3 ms for 100, ~6–20 ms for 1,000 (≈ 47 contacts per frame) and
~75 ms for 10,000; at fixed density it grows about linearly in N. Perfectly
inelastic crowded boxes are the expensive case: a light disk pinned between a
wall and a heavy one takes hundreds of ever-smaller impulses to come to rest
(1e4–1e5 events for 40 disks, seconds per scene).

Robustness (tolerances below, all named with units):

- a pair counts as approaching only if its normal approach speed exceeds
  ``APPROACH_TOL``: disks touching at rest never collide, and after a perfectly
  inelastic contact (normal speed ~1e-17 m/s) the pair is not hit again, which
  ends the e = 0 impulse chains (inelastic collapse) after finitely many events;
- a pair already touching (or overlapping by round-off) and approaching fires
  at once (time 0), so drift never grows into overlap;
- the contact discriminant is written as ``|dv|² σ² − (dp × dv)²``, which has no
  cancellation, so grazing hits and near misses are decided to ~1e-12 m;
- simultaneous contacts (Newton's cradle, a light disk squeezed from both
  sides) are taken one at a time, each followed by recomputing the times;
- ``max_events_per_frame`` caps the work of one frame; beyond it
  :class:`EventLimitError` is raised rather than hanging.
"""
from __future__ import annotations

import numpy as np

from .scene import Scene, Trajectory

APPROACH_TOL = 1e-10  # m/s; slower normal approach (pairs or walls) is treated as no approach
DENSE_MAX = 256  # bodies; above this, candidate partners come from a k-d tree neighbour list
# (measured crossover here: ~400 bodies at moderate density, 2 CPU cores)
SKIN_DIAMETERS = 2.0  # neighbour-list skin, in mean disk diameters (m per m); ~1 rebuild per 2–4 frames
DEFAULT_MAX_EVENTS_PER_FRAME = 500_000  # events; a frame needing more raises EventLimitError

NO_EVENT = -6  # partner codes: >= 0 is a body, -1..-4 the walls xmin, ymin, xmax, ymax
REBUILD = -5  # the body reached the edge of its neighbour-list cell


class EventLimitError(RuntimeError):
    """More events in one ``advance_to`` call than allowed (e.g. inelastic collapse)."""


def contact_times(dp: np.ndarray, dv: np.ndarray, sigma: np.ndarray) -> np.ndarray:
    """Time (s) from now until ``|dp + dv t| = sigma``; inf for pairs that are not approaching.

    dp = p_j − p_i (M, 2) m, dv = v_j − v_i (M, 2) m/s, sigma = r_i + r_j (M,) m.
    Returns (M,) ≥ 0; 0 for pairs already touching (or overlapping) and approaching.
    """
    dist = np.hypot(dp[:, 0], dp[:, 1])
    b = dp[:, 0] * dv[:, 0] + dp[:, 1] * dv[:, 1]
    a = dv[:, 0] ** 2 + dv[:, 1] ** 2
    cross = dp[:, 0] * dv[:, 1] - dp[:, 1] * dv[:, 0]
    disc = a * sigma**2 - cross**2  # = b² − a c without cancellation
    c = (dist - sigma) * (dist + sigma)
    approaching = b < -APPROACH_TOL * dist
    hit = approaching & ((disc >= 0) | (c <= 0))
    with np.errstate(divide="ignore", invalid="ignore"):
        t = c / (np.sqrt(np.maximum(disc, 0.0)) - b)  # the smaller root, in its stable form
    t = np.where(c <= 0, 0.0, t)
    return np.where(hit, t, np.inf)


def wall_times(pos: np.ndarray, vel: np.ndarray, radii: np.ndarray, box) -> np.ndarray:
    """Time (s) until each disk touches each wall, (M, 4) for xmin, ymin, xmax, ymax; inf if not moving at it."""
    lo = np.asarray(box[:2]) + radii[:, None]
    hi = np.asarray(box[2:]) - radii[:, None]
    with np.errstate(divide="ignore", invalid="ignore"):
        t_lo = np.where(vel < -APPROACH_TOL, np.maximum((lo - pos) / vel, 0.0), np.inf)
        t_hi = np.where(vel > APPROACH_TOL, np.maximum((hi - pos) / vel, 0.0), np.inf)
    return np.concatenate([t_lo, t_hi], axis=1)


def exit_times(offset: np.ndarray, vel: np.ndarray, half_skin: float) -> np.ndarray:
    """Time (s) until ``|offset + vel t| = half_skin`` for disks inside that circle, (M,)."""
    a = np.einsum("mk,mk->m", vel, vel)
    b = np.einsum("mk,mk->m", offset, vel)
    c = np.einsum("mk,mk->m", offset, offset) - half_skin**2
    root = np.sqrt(np.maximum(b * b - a * c, 0.0))
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(b > 0, -c / (b + root), (root - b) / a)  # the positive root, stable form
    return np.where(a > 0, np.maximum(t, 0.0), np.inf)


class ExactSolver:
    """Event-driven hard disks; advance with :meth:`advance_to`, read :meth:`state`.

    positions (N, 2) m, velocities (N, 2) m/s, masses (N,) kg, radii (N,) m,
    restitution e in [0, 1], box (xmin, ymin, xmax, ymax) m or None; friction μ ≥ 0 and
    angular_velocities (N,) rad/s (default zeros) for rough disks, read with :meth:`spin_state`.
    ``neighbour_list`` forces the k-d tree path on or off (default: N > DENSE_MAX). Counters: ``pair_events``,
    ``wall_events``, ``rebuilds`` (neighbour-list builds, large N only).
    """

    def __init__(self, positions, velocities, masses, radii, restitution: float = 1.0, box=None,
                 neighbour_list: bool | None = None, friction: float = 0.0, angular_velocities=None):
        self.pos = np.array(positions, dtype=np.float64).reshape(-1, 2)
        self.vel = np.array(velocities, dtype=np.float64).reshape(-1, 2)
        self.mass = np.asarray(masses, dtype=np.float64)
        self.radii = np.asarray(radii, dtype=np.float64)
        self.e = float(restitution)
        self.box = None if box is None else tuple(float(b) for b in box)
        n = len(self.pos)
        self.mu = float(friction)
        self.omega = np.zeros(n) if angular_velocities is None else np.array(angular_velocities, np.float64)
        self.theta = np.zeros(n)  # rad, each body's angle at its local time t_loc, like pos
        self.inertia = 0.5 * self.mass * self.radii**2  # kg m², uniform disks
        self.t = 0.0
        self.t_loc = np.zeros(n)
        self.next_t = np.full(n, np.inf)
        self.partner = np.full(n, NO_EVENT, dtype=np.int64)
        self.pair_events = self.wall_events = self.rebuilds = 0
        self.use_tree = n > DENSE_MAX if neighbour_list is None else bool(neighbour_list)
        self.half_skin = SKIN_DIAMETERS * float(self.radii.mean())  # m; skin = SKIN_DIAMETERS mean diameters
        self._build_neighbours()

    @property
    def n(self) -> int:
        return len(self.pos)

    def state(self) -> tuple[np.ndarray, np.ndarray]:
        """Positions and velocities at the current time ``self.t``, (N, 2) each (copies)."""
        return self.pos + self.vel * (self.t - self.t_loc)[:, None], self.vel.copy()

    def spin_state(self) -> tuple[np.ndarray, np.ndarray]:
        """Angular velocities (N,) rad/s and angles (N,) rad (0 at the start) at ``self.t`` (copies)."""
        return self.omega.copy(), self.theta + self.omega * (self.t - self.t_loc)

    def advance_to(self, t_end: float, max_events: int = DEFAULT_MAX_EVENTS_PER_FRAME) -> int:
        """Resolve every event up to ``t_end`` (s) in time order; returns how many were processed."""
        count = 0
        while True:
            k = int(np.argmin(self.next_t))
            if not self.next_t[k] <= t_end:
                break
            if count >= max_events:
                raise EventLimitError(f"exact solver: more than {max_events} events before t = {t_end:g} s "
                                      f"(at t = {self.t:.6g} s, body {k}); inelastic collapse?")
            self._fire(k)
            count += 1
        self.t = max(self.t, float(t_end))
        return count

    # --- events ---------------------------------------------------------------
    def _fire(self, k: int) -> None:
        code = int(self.partner[k])
        self.t = max(self.t, float(self.next_t[k]))
        if code == REBUILD:
            self._build_neighbours()
            return
        if code >= 0:
            involved = [k, code]
            self._collide(k, code)
        else:
            involved = [k]
            self._reflect(k, code)
        hit = self.partner == k
        if code >= 0:
            hit |= self.partner == code
        hit[involved] = True
        self._refresh(np.flatnonzero(hit))

    def _sync(self, idx) -> None:
        """Move (and turn) bodies ``idx`` to the current time (their velocity is about to change)."""
        self.pos[idx] += self.vel[idx] * (self.t - self.t_loc[idx])[..., None]
        self.theta[idx] += self.omega[idx] * (self.t - self.t_loc[idx])
        self.t_loc[idx] = self.t

    def _collide(self, i: int, j: int) -> None:
        """Pair impulse J = -(1+e) m_r (v_rel . n) n along n from i to j (paper eq. 4)."""
        self._sync([i, j])
        dp = self.pos[j] - self.pos[i]
        n = dp / np.hypot(dp[0], dp[1])
        vn = float(np.dot(self.vel[j] - self.vel[i], n))
        mi, mj = self.mass[i], self.mass[j]
        jn = -(1.0 + self.e) * (mi * mj / (mi + mj)) * vn
        self.vel[i] -= (jn / mi) * n
        self.vel[j] += (jn / mj) * n
        if self.mu > 0:  # the normal impulse leaves the slip as it was, so it is read after it
            self._pair_friction(i, j, n, jn)
        self.pair_events += 1

    def _pair_friction(self, i: int, j: int, n: np.ndarray, jn: float) -> None:
        """Coulomb tangential impulse J_t along t = (−n_y, n_x) on j (−J_t on i), and the spins it gives."""
        t = np.array([-n[1], n[0]])
        ri, rj, ii, ij = self.radii[i], self.radii[j], self.inertia[i], self.inertia[j]
        slip = float(np.dot(self.vel[j] - self.vel[i], t)) - self.omega[i] * ri - self.omega[j] * rj
        inv_mt = 1.0 / self.mass[i] + 1.0 / self.mass[j] + ri**2 / ii + rj**2 / ij
        jt = self._tangential_impulse(slip, inv_mt, jn)
        self.vel[i] -= (jt / self.mass[i]) * t
        self.vel[j] += (jt / self.mass[j]) * t
        self.omega[i] -= ri * jt / ii
        self.omega[j] -= rj * jt / ij

    def _tangential_impulse(self, slip: float, inv_mt: float, jn: float) -> float:
        """J_t = −sign(s) min(μ J_n, m_t |s|): stop the slip (stick) if friction allows it, else slide.

        J_n > 0 here: a contact fires only when the normal approach exceeds APPROACH_TOL.
        """
        return -float(np.sign(slip)) * min(self.mu * jn, abs(slip) / inv_mt)

    def _reflect(self, i: int, code: int) -> None:
        self._sync([i])
        axis = (-code - 1) % 2
        if self.mu > 0:  # read before the reflection changes the normal velocity
            self._wall_friction(i, code, axis)
        self.vel[i, axis] *= -self.e
        self.wall_events += 1

    def _wall_friction(self, i: int, code: int, axis: int) -> None:
        """The wall as the first body (infinite mass, no spin), its normal n pointing into the box.

        xmin n = (1, 0), ymin (0, 1), xmax (−1, 0), ymax (0, −1); t = (−n_y, n_x) lies along the
        other axis with the sign ``sign_t``: +1 for xmin and ymax, −1 for ymin and xmax.
        """
        sign_n = 1.0 if code >= -2 else -1.0
        sign_t = sign_n if axis == 0 else -sign_n
        m, r, inertia = self.mass[i], self.radii[i], self.inertia[i]
        jn = -(1.0 + self.e) * m * sign_n * self.vel[i, axis]
        slip = sign_t * self.vel[i, 1 - axis] - self.omega[i] * r
        jt = self._tangential_impulse(slip, 1.0 / m + r**2 / inertia, jn)
        self.vel[i, 1 - axis] += sign_t * jt / m
        self.omega[i] -= r * jt / inertia

    # --- scheduling -------------------------------------------------------------
    def _build_neighbours(self) -> None:
        """Candidate partners as CSR (ptr, idx), both directions; then every body's next event."""
        from scipy.spatial import cKDTree

        n = self.n
        if not self.use_tree:  # small N: every body is a candidate, no list to keep
            self._refresh(np.arange(n))
            return
        self._sync(np.arange(n))
        self.anchor = self.pos.copy()
        skin = 2.0 * self.half_skin
        pairs = cKDTree(self.pos).query_pairs(2.0 * self.radii.max() + skin, output_type="ndarray")
        i, j = pairs.reshape(-1, 2).T
        keep = np.linalg.norm(self.pos[i] - self.pos[j], axis=1) < self.radii[i] + self.radii[j] + skin
        ii, jj = np.concatenate([i[keep], j[keep]]), np.concatenate([j[keep], i[keep]])
        order = np.lexsort((jj, ii))
        ii, jj = ii[order], jj[order]
        self.rebuilds += 1
        self.nbr_idx = jj.astype(np.int64)
        self.nbr_ptr = np.concatenate([[0], np.cumsum(np.bincount(ii, minlength=n))]).astype(np.int64)
        self._refresh(np.arange(n))

    def _refresh(self, rows: np.ndarray) -> None:
        """Recompute the next event (time, partner) of each body in ``rows`` at the current time."""
        rows = np.asarray(rows, dtype=np.int64)
        p_rows = self.pos[rows] + self.vel[rows] * (self.t - self.t_loc[rows])[:, None]
        best_t = np.full(len(rows), np.inf)
        best_p = np.full(len(rows), NO_EVENT, dtype=np.int64)
        self._pair_candidates(rows, p_rows, best_t, best_p)
        if self.box is not None:
            tw = wall_times(p_rows, self.vel[rows], self.radii[rows], self.box)
            col = np.argmin(tw, axis=1)
            tw = tw[np.arange(len(rows)), col]
            better = tw < best_t
            best_t[better], best_p[better] = tw[better], -(col[better] + 1)
        if self.use_tree:
            te = exit_times(p_rows - self.anchor[rows], self.vel[rows], self.half_skin)
            better = te < best_t
            best_t[better], best_p[better] = te[better], REBUILD
        self.next_t[rows] = self.t + best_t
        self.partner[rows] = best_p

    def _pair_candidates(self, rows, p_rows, best_t, best_p) -> None:
        """Earliest pair contact of each row (relative time) into best_t / best_p, in place."""
        if not self.use_tree:
            return self._pair_candidates_dense(rows, p_rows, best_t, best_p)
        starts, stops = self.nbr_ptr[rows], self.nbr_ptr[rows + 1]
        counts = stops - starts
        total = int(counts.sum())
        if total == 0:
            return
        seg = np.repeat(np.arange(len(rows)), counts)
        first = np.cumsum(counts) - counts
        nb = self.nbr_idx[np.repeat(starts - first, counts) + np.arange(total)]
        p_nb = self.pos[nb] + self.vel[nb] * (self.t - self.t_loc[nb])[:, None]
        t = contact_times(p_nb - p_rows[seg], self.vel[nb] - self.vel[rows][seg],
                          self.radii[nb] + self.radii[rows][seg])
        has = counts > 0
        seg_min = np.minimum.reduceat(t, first[has])
        at_min = np.flatnonzero(t == np.repeat(seg_min, counts[has]))
        lead = at_min[np.r_[True, seg[at_min][1:] != seg[at_min][:-1]]]  # first partner at the minimum
        best_t[seg[lead]] = t[lead]
        best_p[seg[lead]] = nb[lead]
        best_p[np.isinf(best_t)] = NO_EVENT

    def _pair_candidates_dense(self, rows, p_rows, best_t, best_p) -> None:
        """Small N: every other body is a candidate; one (R, N) table of contact times."""
        n, r = self.n, len(rows)
        if n < 2:
            return
        p_all = self.pos + self.vel * (self.t - self.t_loc)[:, None]
        dp = (p_all[None, :, :] - p_rows[:, None, :]).reshape(-1, 2)
        dv = (self.vel[None, :, :] - self.vel[rows][:, None, :]).reshape(-1, 2)
        sigma = (self.radii[None, :] + self.radii[rows][:, None]).reshape(-1)
        t = contact_times(dp, dv, sigma).reshape(r, n)
        t[np.arange(r), rows] = np.inf  # no body collides with itself
        col = np.argmin(t, axis=1)
        best_t[:] = t[np.arange(r), col]
        best_p[:] = np.where(np.isinf(best_t), NO_EVENT, col)


def rollout(scene: Scene, steps: int, max_events_per_frame: int = DEFAULT_MAX_EVENTS_PER_FRAME,
            neighbour_list: bool | None = None, **ignored) -> Trajectory:
    """Exact frames at t = k·scene.dt, k = 0..steps: positions, velocities (steps+1, N, 2), float64.

    A rough scene (``scene.is_rough``) also gets angular_velocities and angles (steps+1, N), angles 0
    at frame 0; a smooth one leaves them None. ``collisions`` counts pair contacts,
    ``wall_collisions`` body-wall contacts. Options for other engines (e.g. ``substeps``) are ignored.
    """
    solver = ExactSolver(scene.positions, scene.velocities, scene.masses, scene.radii,
                         scene.restitution, scene.box, neighbour_list=neighbour_list,
                         friction=scene.friction, angular_velocities=scene.angular_velocities)
    pos = np.empty((steps + 1, scene.n, 2))
    vel = np.empty((steps + 1, scene.n, 2))
    omega = np.empty((steps + 1, scene.n))
    theta = np.empty((steps + 1, scene.n))
    pos[0], vel[0] = solver.state()
    omega[0], theta[0] = solver.spin_state()
    for k in range(1, steps + 1):
        solver.advance_to(k * scene.dt, max_events_per_frame)
        pos[k], vel[k] = solver.state()
        omega[k], theta[k] = solver.spin_state()
    rough = scene.is_rough
    return Trajectory(pos, vel, dt=scene.dt, collisions=solver.pair_events, wall_collisions=solver.wall_events,
                      angular_velocities=omega if rough else None, angles=theta if rough else None)

"""Every contact inside one frame, for a batch of scenes at once: the physics kernel of the prior.

The exact engine (``exact.py``) resolves one scene's contacts in time order, one event
at a time, in NumPy. This module does the same for a whole batch of scenes in torch,
so that the learned simulator's prior sees chains (A hits B, B then hits C or a wall,
inside the same 0.1 s) instead of only the contacts predicted from the velocities at
the start of the frame. Each loop iteration takes the next event of *every* scene that
still has one before the end of the frame, so the loop runs as many times as the busiest
scene of the batch has events, not the sum over scenes, and scenes leave the working set
as soon as they are done: a frame where nothing touches costs one pass of contact times.

One frame, for each scene, on its own clock t (0 → dt)::

    candidates = pairs that can reach each other within the frame (``_candidates``)
    loop:  t_next = earliest contact (pairs, walls) from now, per scene
           advance every body of the scene by min(t_next, dt − t)
           apply paper eq. 4 to that one contact   J = −(1+e) m_r (v_rel·n) n
    until no scene has a contact left before dt

Candidates ("model only what a scene needs"): body i gets a reach budget
b_i = (|v_i| + 2 max_scene |v|) dt, and a pair is a candidate when its gap is at most
b_i + b_j. A body that moves further than its budget within the frame (a light disk
kicked by a heavy one) could meet a pair that was not a candidate, so every body's
distance from its start is tracked at each event (the path is piecewise straight, so
the farthest point is an event or the end); a scene where any body overran is solved
again with the rigorous budget b_i = √(2E/m_i) dt, which holds because no contact with
e ≤ 1 adds kinetic energy. No contact is ever missed.

The output keeps the per-contact bookkeeping the decoder needs: per pair (and per wall
contact) the total impulse J and the position shift C = −Σ_k t_k J_k, so that
p(dt) = p + v' dt + Σ ±C/m exactly (the same ±1/m structure as the impulse, so the
centre of mass of a free scene moves exactly ballistically).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import torch
from torch import Tensor

from .neighbours import candidate_pairs, safe_norm

APPROACH_TOL = 1e-10  # m/s, as in the exact engine: slower normal approach is no approach
MAX_EVENTS_PER_FRAME = 20_000  # loop iterations of one frame; past it a scene ends ballistically, flagged
SKIN_SPEEDS = 2.0  # extra reach budget, in the scene's top speed × dt: one hit at most doubles a speed
NO_EVENT = torch.iinfo(torch.long).max  # "no candidate" in the per-scene argmin


def contact_time(dp: Tensor, dv: Tensor, sigma: Tensor) -> Tensor:
    """Time (s) until ``|dp + dv t| = sigma``; inf for pairs not approaching. Torch twin of
    ``exact.contact_times`` (the tests hold the two together): 0 for pairs already touching
    or overlapping and approaching; the discriminant ``|dv|² σ² − (dp × dv)²`` has no cancellation.
    """
    dist = torch.hypot(dp[:, 0], dp[:, 1])
    b = (dp * dv).sum(-1)
    a = (dv * dv).sum(-1)
    cross = dp[:, 0] * dv[:, 1] - dp[:, 1] * dv[:, 0]
    disc = a * sigma**2 - cross**2
    c = (dist - sigma) * (dist + sigma)
    hit = (b < -APPROACH_TOL * dist) & ((disc >= 0) | (c <= 0))
    # every branch torch.where leaves out still gets a finite value, so no NaN reaches a gradient
    root = torch.where(disc > 0, torch.where(disc > 0, disc, torch.ones_like(disc)).sqrt(), torch.zeros_like(disc))
    denom = torch.where(hit, root - b, torch.ones_like(b))
    t = torch.where(c <= 0, torch.zeros_like(c), c / denom)  # the smaller root, in its stable form
    return torch.where(hit, t, torch.full_like(t, torch.inf))


def wall_time(pos: Tensor, vel: Tensor, radius: Tensor, box: Tensor) -> Tensor:
    """Time (s) until each disk touches each wall of its box, (M, 4) for xmin, ymin, xmax, ymax;
    inf where it does not move at that wall or has no box (NaN row). Twin of ``exact.wall_times``."""
    lo, hi = box[:, :2] + radius[:, None], box[:, 2:] - radius[:, None]
    inf = torch.full_like(pos, torch.inf)
    to_lo, to_hi = vel < -APPROACH_TOL, vel > APPROACH_TOL
    moving = torch.where(to_lo | to_hi, vel, torch.ones_like(vel))  # no 1/0 in a branch left out
    t_lo = torch.where(to_lo, ((lo - pos) / moving).clamp_min(0.0), inf)
    t_hi = torch.where(to_hi, ((hi - pos) / moving).clamp_min(0.0), inf)
    t = torch.cat([t_lo, t_hi], dim=1)
    return torch.where(torch.isnan(t), torch.inf, t)  # NaN: a free-space body (no box)


def pair_impulse(dp: Tensor, dv: Tensor, m_r: Tensor, restitution: Tensor) -> Tensor:
    """Paper eq. 4 at contact: the impulse on body j (−it on i), (P, 2); dp = p_j − p_i, dv = v_j − v_i."""
    n = dp / safe_norm(dp).clamp_min(1e-300)[:, None]
    return (-(1.0 + restitution) * m_r * (dv * n).sum(-1))[:, None] * n


# Unit normal from each wall into the box, sides 0..3 = xmin, ymin, xmax, ymax.
WALL_NORMALS = ((1.0, 0.0), (0.0, 1.0), (-1.0, 0.0), (0.0, -1.0))


@dataclass
class Contacts:
    """The contacts a loop iteration resolves, one per scene, (K,) each, handed to a ``response``.

    normal (K, 2) unit, from the first body to the second; rel_vel (K, 2) = v_second − v_first at
    contact (approaching: rel_vel · normal < 0); m_first, m_second, restitution (K,); first,
    second (K,) body indices, first = −1 for a wall (infinite mass: m_first = inf); scene (K,).
    A response returns the impulse on the second body (K, 2) (−it on the first), so the pair's
    momentum is conserved whatever it returns.
    """

    normal: Tensor
    rel_vel: Tensor
    m_first: Tensor
    m_second: Tensor
    restitution: Tensor
    first: Tensor
    second: Tensor
    scene: Tensor

    @property
    def is_wall(self) -> Tensor:
        return self.first < 0

    @property
    def reduced_mass(self) -> Tensor:
        """m_r = m₁m₂/(m₁+m₂), written so that a wall (m₁ = inf) gives m₂."""
        return self.m_second / (1.0 + self.m_second / self.m_first)


def eq4_response(c: Contacts) -> Tensor:
    """Paper eq. 4, J = −(1+e) m_r (u·n) n: the hard-disk answer, and the solver's default."""
    return (-(1.0 + c.restitution) * c.reduced_mass * (c.rel_vel * c.normal).sum(-1))[:, None] * c.normal


@dataclass
class FrameEvents:
    """One resolved frame of a batch. pos, vel (N, 2) at the end of the frame, float64.

    pairs (2, P) the body pairs (i < j) that touched inside the frame, pair_impulse (P, 2) the
    total impulse on pairs[1] (−it on pairs[0]), pair_shift (P, 2) C = −Σ t_k J_k, pair_time (P,)
    the first contact time; wall_body, wall_side (K,) the walls touched (side 0..3 = xmin, ymin,
    xmax, ymax), wall_impulse, wall_shift (K, 2) the same for the impulse each wall gave its body,
    wall_time (K,). events (B,) contacts per scene; capped (B,) scenes that hit MAX_EVENTS_PER_FRAME;
    resolved (B,) scenes re-solved with the rigorous reach budget.
    """

    pos: Tensor
    vel: Tensor
    pairs: Tensor
    pair_impulse: Tensor
    pair_shift: Tensor
    pair_time: Tensor
    wall_body: Tensor
    wall_side: Tensor
    wall_impulse: Tensor
    wall_shift: Tensor
    wall_time: Tensor
    events: Tensor
    capped: Tensor
    resolved: Tensor


def resolve_frame(pos: Tensor, vel: Tensor, mass: Tensor, radius: Tensor, restitution: Tensor,
                  batch: Tensor, box: Tensor | None, dt: float, num_scenes: int | None = None,
                  response: Callable[[Contacts], Tensor] | None = None) -> FrameEvents:
    """Every contact of the frame [0, dt] of each scene, in time order (see the module docstring).

    pos, vel (N, 2); mass, radius, restitution (N,) (restitution: the scene's e per body);
    batch (N,) long; box (B, 4) with NaN rows for free space, or None. ``response`` gives each
    contact's impulse (default :func:`eq4_response`, the exact engine); a learned model passes its
    network here, so the kinematics (which contact, when, along which normal) stay exact.

    Differentiable: out.pos and out.vel carry gradients w.r.t. pos, vel, mass and restitution
    (contact times included) and w.r.t. whatever the response computes; the discrete choices
    (which contact comes next) are constant pieces, as in any event-driven model.
    """
    response = eq4_response if response is None else response
    p, v = pos.double(), vel.double()
    m, r, e = mass.double(), radius.double(), restitution.double()
    b = int(num_scenes if num_scenes is not None else (len(box) if box is not None
                                                      else int(batch.max()) + 1 if len(batch) else 0))
    box_rows = None if box is None else box.double()[batch]
    first = _solve(p, v, m, r, e, batch, box_rows, dt, b, response, rigorous=False)
    overran = first.overran
    if not bool(overran.any()):
        return first.events(overran)
    # re-solve only the scenes where a body outran its budget, with the rigorous one
    bodies = overran[batch].nonzero().flatten()
    scene_ids = overran.nonzero().flatten()
    local_scene = torch.full((b,), -1, dtype=torch.long, device=p.device)
    local_scene[scene_ids] = torch.arange(len(scene_ids), device=p.device)
    second = _solve(p[bodies], v[bodies], m[bodies], r[bodies], e[bodies], local_scene[batch[bodies]],
                    None if box_rows is None else box_rows[bodies], dt, len(scene_ids), response,
                    rigorous=True)
    return _merge(first, second, bodies, scene_ids, overran, batch)


@dataclass
class _Solved:
    pos: Tensor
    vel: Tensor
    pairs: Tensor
    impulse: Tensor  # (P, 2) over candidate pairs
    shift: Tensor
    time: Tensor
    wall_impulse: Tensor  # (N, 4, 2) per body and wall
    wall_shift: Tensor
    wall_time: Tensor
    count: Tensor  # (B,)
    capped: Tensor
    overran: Tensor

    def events(self, resolved: Tensor) -> FrameEvents:
        hit = torch.isfinite(self.time)
        wb, ws = torch.isfinite(self.wall_time).nonzero(as_tuple=True)
        return FrameEvents(self.pos, self.vel, self.pairs[:, hit], self.impulse[hit], self.shift[hit],
                           self.time[hit], wb, ws, self.wall_impulse[wb, ws], self.wall_shift[wb, ws],
                           self.wall_time[wb, ws], self.count, self.capped, resolved)


@torch.no_grad()  # which pairs to watch is a discrete choice: no gradient
def _candidates(p, v, m, r, batch, dt, b, rigorous) -> tuple[Tensor, Tensor]:
    """Candidate pairs (2, P) and each body's reach budget (N,) in m; see the module docstring."""
    speed = safe_norm(v)
    if rigorous:
        energy = torch.zeros(b, dtype=p.dtype, device=p.device).index_add_(0, batch, 0.5 * m * speed**2)
        budget = (2.0 * energy[batch] / m).sqrt() * dt
    else:
        top = torch.zeros(b, dtype=p.dtype, device=p.device).scatter_reduce(0, batch, speed, "amax")
        budget = (speed + SKIN_SPEEDS * top[batch]) * dt
    reach = float(2.0 * r.max() + 2.0 * budget.max()) if len(p) else 0.0
    pairs = candidate_pairs(p, batch, reach)
    i, j = pairs
    gap = safe_norm(p[j] - p[i]) - r[i] - r[j]
    return pairs[:, gap <= budget[i] + budget[j]], budget


def _solve(p, v, m, r, e, batch, box_rows, dt, b, response, rigorous) -> _Solved:
    """The event loop over one set of scenes (module docstring)."""
    loop = _EventLoop(p, v, m, r, e, batch, box_rows, dt, b, response, rigorous)
    loop.run()
    return loop.solved()


class _EventLoop:
    """One frame of a set of scenes: bodies (N,), candidate pairs (P,), one clock per scene (B,).

    Working sets ``ap`` (candidate pairs) and ``ab`` (bodies that have a wall) hold only the
    scenes still running, so a finished scene costs nothing in later iterations. State updates
    are out of place, so autograd can follow them through every event."""

    def __init__(self, p, v, m, r, e, batch, box_rows, dt, b, response, rigorous):
        dev, n, f64 = p.device, len(p), p.dtype
        self.p, self.v, self.start = p.clone(), v.clone(), p.clone()
        self.m, self.r, self.e, self.batch, self.box = m, r, e, batch, box_rows
        self.dt, self.b, self.rigorous, self.response = dt, b, rigorous, response
        self.pairs, self.budget = _candidates(p, v, m, r, batch, dt, b, rigorous)
        i, j = self.i, self.j = self.pairs
        self.sigma, self.e_pair, self.pair_scene = r[i] + r[j], e[i], batch[i]
        self.m_r = m[i] * m[j] / (m[i] + m[j])
        npair = self.pairs.shape[1]
        self.impulse = torch.zeros(npair, 2, dtype=f64, device=dev)  # per candidate pair
        self.shift = torch.zeros_like(self.impulse)
        self.time = torch.full((npair,), torch.inf, dtype=f64, device=dev)
        self.wall_impulse = torch.zeros(n, 4, 2, dtype=f64, device=dev)  # per body and wall
        self.wall_shift = torch.zeros_like(self.wall_impulse)
        self.wall_t = torch.full((n, 4), torch.inf, dtype=f64, device=dev)
        self.normals = torch.tensor(WALL_NORMALS, dtype=f64, device=dev)
        self.clock = torch.zeros(b, dtype=f64, device=dev)
        self.count = torch.zeros(b, dtype=torch.long, device=dev)
        self.excursion = torch.zeros(n, dtype=f64, device=dev)
        self.active = torch.ones(b, dtype=torch.bool, device=dev)
        self.ap = torch.arange(npair, device=dev)
        self.ab = (torch.zeros(0, dtype=torch.long, device=dev) if box_rows is None
                   else torch.isfinite(box_rows[:, 0]).nonzero().flatten())

    def run(self) -> None:
        for _ in range(MAX_EVENTS_PER_FRAME):
            t_next, tp, tw = self._next_times()
            has = self._advance(t_next)
            if not bool(has.any()):
                self.active = has
                return
            by_pair = self._fire_pairs(has, t_next, tp)
            self._fire_walls(has & ~by_pair, t_next, tw)
            self.active = has
            self.ap = self.ap[has[self.pair_scene[self.ap]]]
            self.ab = self.ab[has[self.batch[self.ab]]]
        # the cap: what is left of the frame is ballistic, and the scene is flagged (``capped``)
        self.p = self.p + self.v * ((self.dt - self.clock) * self.active)[self.batch][:, None]

    def _next_times(self) -> tuple[Tensor, Tensor, Tensor]:
        """Per scene the time to its next contact (B,), and the times of every pair (|ap|,) and
        wall (|ab|, 4) in the working sets, all from the scene's current clock."""
        p, v, i, j, ap, ab = self.p, self.v, self.i, self.j, self.ap, self.ab
        tp = contact_time(p[j[ap]] - p[i[ap]], v[j[ap]] - v[i[ap]], self.sigma[ap])
        tw = wall_time(p[ab], v[ab], self.r[ab], self.box[ab]) if len(ab) else p.new_zeros(0, 4)
        t_next = torch.full((self.b,), torch.inf, dtype=p.dtype, device=p.device)
        t_next = t_next.scatter_reduce(0, self.pair_scene[ap], tp, "amin")
        t_next = t_next.scatter_reduce(0, self.batch[ab], tw.min(1).values if len(ab) else tw[:, 0], "amin")
        return t_next, tp, tw

    def _advance(self, t_next: Tensor) -> Tensor:
        """Move every running scene to its next contact, or to the end of the frame if it has none
        before; returns the scenes that stopped at a contact (B,)."""
        left = self.dt - self.clock
        has = self.active & (t_next <= left)
        step = torch.where(has, t_next, left) * self.active  # t_next is inf only where has is False
        self.p = self.p + self.v * step[self.batch][:, None]
        self.clock = torch.where(has, self.clock + t_next, torch.where(self.active, self.dt, self.clock))
        if not self.rigorous:  # the path is piecewise straight: its farthest point is an event or the end
            self.excursion = torch.maximum(self.excursion, safe_norm(self.p.detach() - self.start.detach()))
        return has

    def _fire_pairs(self, has: Tensor, t_next: Tensor, tp: Tensor) -> Tensor:
        """Eq. 4 on each scene's earliest pair contact; returns the scenes that had one (B,). One
        contact per scene, so no body is in two of them and the updates never collide."""
        ap, scene = self.ap, self.pair_scene[self.ap]
        k = ap[_first_per_scene(tp == t_next[scene], scene, has)]
        fired = torch.zeros_like(has)
        if not len(k):
            return fired
        ik, jk, t_k = self.i[k], self.j[k], self.clock[self.pair_scene[k]]
        dp = self.p[jk] - self.p[ik]
        jv = self.response(Contacts(dp / safe_norm(dp).clamp_min(1e-300)[:, None], self.v[jk] - self.v[ik],
                                    self.m[ik], self.m[jk], self.e_pair[k], ik, jk, self.pair_scene[k]))
        self.v = self.v.index_add(0, ik, -jv / self.m[ik, None]).index_add(0, jk, jv / self.m[jk, None])
        self.impulse = self.impulse.index_add(0, k, jv)
        self.shift = self.shift.index_add(0, k, -t_k[:, None] * jv)
        self.time[k] = torch.minimum(self.time[k], t_k.detach())
        self.count.index_add_(0, self.pair_scene[k], torch.ones_like(k))
        fired[self.pair_scene[k]] = True
        return fired

    def _fire_walls(self, scenes: Tensor, t_next: Tensor, tw: Tensor) -> None:
        """Reflect the normal velocity (× e) of each scene's earliest wall contact, for ``scenes``."""
        if not bool(scenes.any()):
            return
        flat_scene = self.batch[self.ab].repeat_interleave(4)
        chosen = _first_per_scene(tw.flatten() == t_next[flat_scene], flat_scene, scenes)
        body, side = self.ab[chosen // 4], chosen % 4
        mass = self.m[body]
        jv = self.response(Contacts(self.normals[side], self.v[body], torch.full_like(mass, torch.inf), mass,
                                    self.e[body], torch.full_like(body, -1), body, self.batch[body]))
        self.v = self.v.index_add(0, body, jv / mass[:, None])
        t_k = self.clock[self.batch[body]]
        self.wall_impulse = self.wall_impulse.index_put((body, side), jv, accumulate=True)
        self.wall_shift = self.wall_shift.index_put((body, side), -t_k[:, None] * jv, accumulate=True)
        self.wall_t[body, side] = torch.minimum(self.wall_t[body, side], t_k.detach())
        self.count.index_add_(0, self.batch[body], torch.ones_like(body))

    def solved(self) -> _Solved:
        overran = torch.zeros(self.b, dtype=torch.bool, device=self.p.device)
        if not self.rigorous:
            outran = self.excursion > self.budget * (1 + 1e-12)  # 1e-12: round-off of the advance
            overran[self.batch[outran]] = True
        return _Solved(self.p, self.v, self.pairs, self.impulse, self.shift, self.time, self.wall_impulse,
                       self.wall_shift, self.wall_t, self.count, self.active.clone(), overran)


def _first_per_scene(is_next: Tensor, scene: Tensor, wanted: Tensor) -> Tensor:
    """Index of the first entry with ``is_next`` in each ``wanted`` scene that has one (its scene's
    earliest contact; the lowest index breaks a tie, as the exact engine's argmin does)."""
    pick = torch.full((len(wanted),), NO_EVENT, dtype=torch.long, device=scene.device)
    keep = is_next & wanted[scene]
    pick.scatter_reduce_(0, scene[keep], torch.arange(len(scene), device=scene.device)[keep], "amin")
    return pick[wanted & (pick != NO_EVENT)]


def _merge(first: _Solved, second: _Solved, bodies: Tensor, scene_ids: Tensor, overran: Tensor,
           batch: Tensor) -> FrameEvents:
    """The first pass's scenes that stayed in budget, and the re-solved ones mapped back."""
    a, s = first.events(overran), second.events(torch.ones_like(second.capped))
    keep = ~overran[batch[a.pairs[0]]] if a.pairs.numel() else torch.zeros(0, dtype=torch.bool)
    keep_w = ~overran[batch[a.wall_body]]
    pos, vel = a.pos.clone(), a.vel.clone()
    pos[bodies], vel[bodies] = s.pos, s.vel
    count, capped = a.events.clone(), a.capped.clone()
    count[scene_ids], capped[scene_ids] = s.events, s.capped
    cat = lambda x, y: torch.cat([x, y])
    pairs = torch.cat([a.pairs[:, keep], bodies[s.pairs]], dim=1)
    order = torch.argsort(pairs[0] * len(pos) + pairs[1])
    wall_body = cat(a.wall_body[keep_w], bodies[s.wall_body])
    wall_side = cat(a.wall_side[keep_w], s.wall_side)
    w_order = torch.argsort(wall_body * 4 + wall_side)
    return FrameEvents(pos, vel, pairs[:, order], cat(a.pair_impulse[keep], s.pair_impulse)[order],
                       cat(a.pair_shift[keep], s.pair_shift)[order], cat(a.pair_time[keep], s.pair_time)[order],
                       wall_body[w_order], wall_side[w_order], cat(a.wall_impulse[keep_w], s.wall_impulse)[w_order],
                       cat(a.wall_shift[keep_w], s.wall_shift)[w_order], cat(a.wall_time[keep_w], s.wall_time)[w_order],
                       count, capped, overran)

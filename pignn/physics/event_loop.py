"""The frame solver's event loop: every contact of a time window, in time order, for a set of units.

A *unit* is a set of bodies that nothing outside it can touch before the window ends (a whole
small scene, or a cluster of a big scene's bodies; ``frame_solver.py`` decides). Each unit has
its own clock; each loop iteration takes the next event of *every* unit that still has one
before the window ends and hands them all to the response in one call, so the loop runs as
many times as the busiest unit has events, and units leave the working set once done::

    loop:  t_next = earliest contact (pairs, walls) from now, per unit
           advance every body of the unit by min(t_next, span − clock)
           one response call for the earliest contact of every unit   J = −(1+e) m_r (v_rel·n) n
    until no unit has a contact left before the window ends

State updates are out of place, so autograd follows them through every event. Rows are gathered
with ``index_select``: on the CPU torch's advanced indexing ``x[idx]`` costs about 3× as much for
the same rows, bit for bit (measured here on the crowded-box bench).

Forward mode (``torch.autograd.forward_ad``: the identify fit's Jacobians) has a slow path in torch
2.13: an arithmetic operation between a dual tensor and one without a tangent, a Python scalar
included (``t0 + clock``, ``1.0 + e``), gives the missing tangent as a ZeroTensor, whose kernels
run through Python meta functions: ~300 µs a call against ~7. Only a scalar written first as a
subtraction (``c - x``: ``rsub``, which takes it as a Scalar) stays in C++. So the kernel writes
``t0 − (−clock)`` and ``−1 − e``, the same numbers bit for bit, and choices (which pair touches)
compare detached values; callers in forward mode give constants (radii, box rows) zero tangents,
and the loop gives its wall normals theirs.

Rough disks (``spin`` given): each body also carries ω and the angle it has turned in the window;
the response sees μ, both spins and radii in its :class:`Contacts`, and the tangential part J·t of
what it returns turns both disks by −r J·t / I (I = ½ m r²). A smooth batch runs none of it.
"""
from __future__ import annotations

import functools
from dataclasses import dataclass

import torch
import torch.autograd.forward_ad as fwAD
from torch import Tensor

from .contact_kernel import (WALL_NORMALS, Contacts, contact_time, eq4_factor, eq4_impulse, eq4_response,
                             reduced_mass, tangent_of, wall_limits, wall_time_within)
from .neighbours import dot
from .neighbours import safe_norm

NO_EVENT = torch.iinfo(torch.long).max  # "no candidate" in the per-unit argmin
# relative; a tangential part J·t this small beside |J| is the round-off of n·t = 0 (J along n alone
# gives J·t ~ 1e-17 |J|), not a torque: μ = 0 leaves ω exactly as it was
TANGENT_ROUND_OFF = 8.0 * torch.finfo(torch.float64).eps


@dataclass
class LoopResult:
    """A window solved for n bodies: pos, vel (n, 2) at its end; its contacts one record each, in event
    order: ``pairs`` (candidate index (K,), impulse on the second body (K, 2), time from the frame's
    start (K,)) and ``walls`` (body · 4 + side (W,), impulse (W, 2), time (W,)); per unit (U,) events and
    capped; per body its peak speed (n,) over the window (the frame solver checks it against its bound)."""

    pos: Tensor
    vel: Tensor
    pairs: tuple
    walls: tuple
    count: Tensor
    capped: Tensor
    peak: Tensor
    spin: Tensor | None = None  # rough disks: ω (n,) at the window's end
    turn: Tensor | None = None  # rough disks: angle turned in the window (n,)


class EventLoop:
    """One window [t0, t0 + span] of a set of units: bodies (n,), candidate pairs (P,) inside
    units, one clock per unit (U,).

    p, v (n, 2) at t0; m, r, e (n,); unit (n,) long; unit_scene (U,) the scene of each unit (what
    ``Contacts.scene`` reports); box_rows (n, 4) or None; pairs (2, P) local body indices;
    walls (W,) the bodies that may reach a wall in the window. Working sets ``w`` (pairs) and
    ``ab`` (wall bodies) hold only the units still running, so a finished unit costs nothing.
    What an iteration needs that does not change in the window is made once: σ per pair, where each
    wall body's centre meets its walls, and for eq. 4 (an engine) each contact's −(1+e) m_r."""

    def __init__(self, p, v, m, r, e, unit, unit_scene, box_rows, pairs, walls, t0, span, response,
                 max_iterations, spin=None, friction=None):
        dev, n, f64 = p.device, len(p), p.dtype
        self.p, self.v, self.v0 = p, v, v
        self.m, self.e, self.unit, self.unit_scene = m, e, unit, unit_scene
        self.t0, self.span, self.response, self.max_iterations = t0, span, response, max_iterations
        u = self.u = len(unit_scene)
        i, j = pairs
        self.e_pair, self.pair_unit = e.index_select(0, i), unit.index_select(0, i)
        npair = pairs.shape[1]
        self.fired: list[tuple] = []  # per iteration (pair index, impulse, time): the contacts' records
        self.walls_fired: list[tuple] = []  # the same for walls, keyed body · 4 + side
        self.moved: list[tuple] = []  # per iteration the bodies kicked and their new velocities (peak speeds)
        self.normals = _wall_normals(f64, dev, torch.is_inference_mode_enabled())
        if fwAD.unpack_dual(p).tangent is not None:  # forward mode: constants get zero tangents (module docstring)
            self.normals = fwAD.make_dual(self.normals, torch.zeros_like(self.normals))
        self.clock, self.first_step = torch.zeros(u, dtype=f64, device=dev), True
        self.active = torch.ones(u, dtype=torch.bool, device=dev)
        # rough disks: ω, the angle turned, μ, r and the turn an impulse gives, r / I = 2 / (m r)
        self.spin, self.turn = spin, None if spin is None else torch.zeros_like(spin)
        if spin is not None:
            self.friction, self.r, self.turn_per_impulse = friction, r, 2.0 / (m * r)
        # eq. 4 needs no Contacts: its per-contact factor is made once (pairs by index, walls by body)
        self.pair_factor = self.wall_factor = None
        if response is eq4_response and spin is None:
            self.pair_factor = eq4_factor(self.e_pair, reduced_mass(m.index_select(0, i), m.index_select(0, j)))
            self.wall_factor = eq4_factor(e, m)  # a wall's m_r is the body's m (reduced_mass(inf, m) = m, bit for bit)
        # the working sets: per pair its index, ends and unit (one (4, P) table, so that one gather
        # serves all four) and σ; per wall body its index and unit, and where its centre meets each
        # wall (lo, hi); all filtered as units finish
        self.w = torch.stack([torch.arange(npair, device=dev), i, j, self.pair_unit])
        _, self.wi, self.wj, self.w_unit = self.w.unbind(0)
        self.w_sigma = r.index_select(0, i) + r.index_select(0, j)
        self.no_time = torch.full((u,), torch.inf, dtype=f64, device=dev)
        self.wb = torch.stack([walls, unit.index_select(0, walls)])  # (2, W): one gather serves both
        self.ab, self.ab_unit = self.wb.unbind(0)
        if len(walls):
            self.ab_lo, self.ab_hi = wall_limits(r.index_select(0, walls), box_rows.index_select(0, walls))
        self.running = u

    def run(self) -> LoopResult:
        for _ in range(self.max_iterations):
            t_next, times = self._next_times()
            has = self._advance(t_next)
            stopped = int(has.count_nonzero())  # units that stopped at a contact: they go on running
            if not stopped:
                self.active = has
                return self._result()
            self._fire(has, stopped, t_next, times)
            self.active = has
            self._shrink(has, stopped)
        # the cap: what is left of the window is ballistic, and the unit is flagged (``capped``)
        rest = ((self.span - self.clock) * self.active)[self.unit]
        self.p = self.p + self.v * rest[:, None]
        if self.spin is not None:
            self.turn = self.turn + self.spin * rest
        return self._result()

    def _shrink(self, has: Tensor, stopped: int) -> None:
        """Drop the pairs and wall bodies of the units that finished from the working sets."""
        if stopped == self.running:
            return
        self.running = stopped
        keep = has.index_select(0, self.w_unit).nonzero().squeeze(1)
        self.w, self.w_sigma = self.w.index_select(1, keep), self.w_sigma.index_select(0, keep)
        _, self.wi, self.wj, self.w_unit = self.w.unbind(0)
        if len(self.ab):
            keep = has.index_select(0, self.ab_unit).nonzero().squeeze(1)
            self.wb = self.wb.index_select(1, keep)
            self.ab_lo, self.ab_hi = self.ab_lo.index_select(0, keep), self.ab_hi.index_select(0, keep)
            self.ab, self.ab_unit = self.wb.unbind(0)

    def _next_times(self) -> tuple[Tensor, tuple]:
        """Per unit the time to its next contact (U,), and the iteration's times from the units'
        clocks: per working pair its time (|w|,) and v_j − v_i (|w|, 2); per wall body (|ab|,) its
        earliest wall's time and side (None without wall bodies)."""
        p, v, wi, wj, ab = self.p, self.v, self.wi, self.wj, self.ab
        dp = p.index_select(0, wj) - p.index_select(0, wi)
        dv = v.index_select(0, wj) - v.index_select(0, wi)
        tp = contact_time(dp, dv, self.w_sigma)
        t_next = self.no_time.scatter_reduce(0, self.w_unit, tp, "amin")  # out of place: no_time stays inf
        if not len(ab):
            return t_next, (tp, dv, None, None)
        wall, side = wall_time_within(p.index_select(0, ab), v.index_select(0, ab), self.ab_lo, self.ab_hi).min(1)
        return t_next.scatter_reduce(0, self.ab_unit, wall, "amin"), (tp, dv, wall, side)

    def _advance(self, t_next: Tensor) -> Tensor:
        """Move every running unit to its next contact, or to the end of the window if it has none
        before; returns the units that stopped at a contact (U,)."""
        left = self.span - self.clock
        has = self.active & (t_next <= left)
        step = torch.where(has, t_next, torch.where(self.active, left, 0.0))  # t_next is inf only where has is False
        step = step.index_select(0, self.unit)
        self.p = self.p + self.v * step[:, None]
        if self.spin is not None:
            self.turn = self.turn + self.spin * step
        # the clocks start at 0, so the first step sets them: no plain zeros in a sum (forward mode, above)
        moved = t_next if self.first_step else self.clock + t_next
        self.clock, self.first_step = torch.where(has, moved, torch.where(self.active, self.span, self.clock)), False
        return has

    def _fire(self, has: Tensor, stopped: int, t_next: Tensor, times: tuple) -> None:
        """Each stopped unit's earliest contact (a pair wins a tie with a wall, as in the exact
        engine), all handed to the response in one call; one contact per unit, so no body is in
        two of them and the updates never collide."""
        tp, dv, wall_time, wall_side = times
        w_unit = self.w_unit
        at = _first_per_unit(tp == t_next.index_select(0, w_unit), w_unit, has)  # in the working set
        k, ik, jk, uk = self.w.index_select(1, at).unbind(0)
        body, side, unit_body = self._walls_to_fire(has, stopped, uk, t_next, wall_time, wall_side)
        t_abs = self.t0 - self.clock.neg()  # t0 + clock, bit for bit, off forward mode's slow path (module docstring)
        p, v, m = self.p, self.v, self.m
        dp = p.index_select(0, jk) - p.index_select(0, ik)
        normal = dp / safe_norm(dp).clamp_min(1e-300)[:, None]
        rel_vel, m_i, m_j = dv.index_select(0, at), m.index_select(0, ik), m.index_select(0, jk)
        if len(body):
            m_body, wall_vel, wall_normal = m.index_select(0, body), v.index_select(0, body), self.normals.index_select(0, side)
        if self.pair_factor is not None:  # eq. 4 (an engine): pairs and walls apart, no Contacts to build
            jp = eq4_impulse(self.pair_factor.index_select(0, k), rel_vel, normal)
            if len(body):
                jw = eq4_impulse(self.wall_factor.index_select(0, body), wall_vel, wall_normal)
        elif not len(body):
            jp = self.response(Contacts(normal, rel_vel, m_i, m_j, self.e_pair.index_select(0, k), ik, jk,
                                        self.unit_scene.index_select(0, uk), *self._rough_pairs(ik, jk)))
        else:  # walls are rare: the concatenation only when a unit has one
            rough = self._rough_pairs(ik, jk)
            if rough:
                rough = tuple(torch.cat([a, b]) for a, b in zip(rough, self._rough_walls(body)))
            jv = self.response(Contacts(torch.cat([normal, wall_normal]), torch.cat([rel_vel, wall_vel]),
                                        torch.cat([m_i, torch.full_like(m_body, torch.inf)]), torch.cat([m_j, m_body]),
                                        torch.cat([self.e_pair.index_select(0, k), self.e.index_select(0, body)]),
                                        torch.cat([ik, torch.full_like(body, -1)]), torch.cat([jk, body]),
                                        self.unit_scene.index_select(0, torch.cat([uk, unit_body])), *rough))
            jp, jw = jv[: len(k)], jv[len(k):]
        self.v = v.index_add(0, ik, jp / m_i[:, None], alpha=-1).index_add(0, jk, jp / m_j[:, None])
        if self.spin is not None:  # both disks turn by −r J·t / I (the torque of J at each rim)
            turn = _tangential(jp, normal)
            self.spin = (self.spin.index_add(0, ik, self.turn_per_impulse.index_select(0, ik) * turn, alpha=-1)
                         .index_add(0, jk, self.turn_per_impulse.index_select(0, jk) * turn, alpha=-1))
            if len(body):
                turn = _tangential(jw, wall_normal)
                self.spin = self.spin.index_add(0, body, self.turn_per_impulse.index_select(0, body) * turn, alpha=-1)
        self.fired.append((k, jp, t_abs.index_select(0, uk)))
        moved = (ik, jk)
        if len(body):
            self.v = self.v.index_add(0, body, jw / m_body[:, None])
            self.walls_fired.append((body * 4 + side, jw, t_abs.index_select(0, unit_body)))
            moved = moved + (body,)
        moved = torch.cat(moved)
        self.moved.append((moved, self.v.index_select(0, moved)))

    def _rough_pairs(self, ik: Tensor, jk: Tensor) -> tuple:
        """The rough fields of :class:`Contacts` for pairs (μ, ω₁, ω₂, r₁, r₂), () for a smooth batch."""
        if self.spin is None:
            return ()
        pick = lambda x, idx: x.index_select(0, idx)
        return (pick(self.friction, ik), pick(self.spin, ik), pick(self.spin, jk), pick(self.r, ik), pick(self.r, jk))

    def _rough_walls(self, body: Tensor) -> tuple:
        """The same for walls: the wall is the first body, with no spin and no radius."""
        zero = torch.zeros_like(self.r.index_select(0, body))
        return (self.friction.index_select(0, body), zero, self.spin.index_select(0, body), zero,
                self.r.index_select(0, body))

    def _walls_to_fire(self, has: Tensor, stopped: int, pair_units: Tensor, t_next: Tensor, wall_time: Tensor,
                       wall_side: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """Body, side and unit (W,) of the earliest wall contact of each stopped unit that has no pair
        at t_next (``pair_units``: the units that fire a pair); the lowest body then the lowest side
        breaks a tie, as the exact engine's argmin over (body, side) does."""
        ab = self.ab
        if not len(ab) or len(pair_units) == stopped:
            return ab[:0], ab[:0], ab[:0]
        wall_units = has.index_fill(0, pair_units, False)
        chosen = _first_per_unit(wall_time == t_next.index_select(0, self.ab_unit), self.ab_unit, wall_units)
        return ab.index_select(0, chosen), wall_side.index_select(0, chosen), self.ab_unit.index_select(0, chosen)

    def _result(self) -> LoopResult:
        """The window's end; each unit's events and each body's peak speed from the iterations' records."""
        pairs, walls = _stacked(self.fired, self.p), _stacked(self.walls_fired, self.p)
        units = torch.cat([self.pair_unit.index_select(0, pairs[0]), self.unit.index_select(0, walls[0] // 4)])
        count = torch.zeros(self.u, dtype=torch.long, device=units.device).index_add(0, units, torch.ones_like(units))
        peak = safe_norm(self.v0.detach())
        if self.moved:
            bodies, vel = (torch.cat(x) for x in zip(*self.moved))
            peak = peak.scatter_reduce(0, bodies, safe_norm(vel.detach()), "amax")
        return LoopResult(self.p, self.v, pairs, walls, count, self.active.clone(), peak, self.spin, self.turn)


def _stacked(records: list[tuple], like: Tensor) -> tuple[Tensor, Tensor, Tensor]:
    """The loop's per-iteration records (keys, J, t) as three tensors, in event order (the frame solver
    sums them per key once a frame: ``frame_windows.merged``)."""
    if records:
        return tuple(torch.cat(x) for x in zip(*records))
    return (torch.zeros(0, dtype=torch.long, device=like.device), like.new_zeros(0, 2), like.new_zeros(0))


def _tangential(impulse: Tensor, normal: Tensor) -> Tensor:
    """J·t (K,), with the round-off of an impulse along n alone taken as 0 (``TANGENT_ROUND_OFF``)."""
    along = dot(impulse, tangent_of(normal))
    return torch.where(along.abs() <= TANGENT_ROUND_OFF * safe_norm(impulse), 0.0, along)


@functools.cache
def _wall_normals(dtype: torch.dtype, device: torch.device, inference: bool) -> Tensor:
    """WALL_NORMALS as a (4, 2) tensor, made once per dtype, device and mode (never written to; an
    inference-mode tensor is kept apart from the one autograd may see)."""
    return torch.tensor(WALL_NORMALS, dtype=dtype, device=device)


def _first_per_unit(is_next: Tensor, unit: Tensor, wanted: Tensor) -> Tensor:
    """Index of the first entry with ``is_next`` in each ``wanted`` unit that has one (its unit's
    earliest contact; the lowest index breaks a tie, as the exact engine's argmin does)."""
    pick = torch.full((len(wanted),), NO_EVENT, dtype=torch.long, device=unit.device)
    at = (is_next & wanted.index_select(0, unit)).nonzero().squeeze(1)
    pick.scatter_reduce_(0, unit.index_select(0, at), at, "amin")
    return pick[wanted & (pick != NO_EVENT)]

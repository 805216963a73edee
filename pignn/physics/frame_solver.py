"""Every contact inside one frame, for a batch of scenes at once: the physics kernel of the prior.

The exact engine (``exact.py``) resolves one scene's contacts in time order, one event at a
time, in NumPy. This module does the same for a whole batch of scenes in torch, so that the
learned simulator's prior sees chains (A hits B, B then hits C or a wall, inside the same
0.1 s), and so that one big scene is as cheap as a batch of small ones.

Speed bounds. Body i gets a speed bound s_i = min(|v_i| + 2 v_ref, √(2E/m_i)), v_ref the scene's
top speed (small scenes) or its rms speed times 2m̄/(m_i + m̄) (big ones, whose top grows with N;
m̄ their mean mass: a hit changes v_i by (1 + e) m_k/(m_i + m_k) u_n, so a light body is kicked
harder and a heavy one less; on the scale bench's crowded boxes this cut the overruns of 10 frames
from 20 to 8 at 1,000 disks and from 37 to 7 at 3,000): no contact with e ≤ 1 adds kinetic energy,
so the second term always holds, and the first is a guess that every event checks. While every
body keeps within its bound, two bodies at gap g cannot touch for g / (s_i + s_j) seconds: that is
what makes contacts independent.

Units and windows. A small scene (≤ ``SPLIT_MIN_BODIES``) is one unit for the whole frame. A big
scene's frame is cut into windows, each as long as keeps every cluster to ``CLUSTER_BODIES``
(halved from the rest of the frame down to dt / ``WINDOWS_PER_FRAME``): in a window the pairs with
gap ≤ (s_i + s_j) × window are linked, and each connected cluster of linked bodies is a unit:
nothing outside a cluster can touch it before the window ends. ``event_loop.EventLoop`` then runs
every unit of the batch side by side, one event per unit per iteration, every unit's contact in
one response call; a body linked to nothing and far from every wall just flies. A sparse scene
takes its frame in one window, a crowded one in ~10::

    candidates = pairs with gap ≤ (s_i + s_j) × frame        (k-d tree for big scenes, kept)
                 (a rollout keeps the tree's pairs within a longer reach from frame to frame:
                  a Verlet list, queried again once bodies drift past its skin)
    for each window: link, cluster, EventLoop over the clusters (small scenes: over scenes)
                     a body faster than its bound at any event → raise its bound, re-solve its cluster

The re-solve is local: an overrun body's bound becomes min(2 × its peak speed, √(2E/m)), its
partners are added from the k-d tree, the window's links and clusters are joined along the
raised bodies' own pairs alone (bounds only grow: every other link stands, so this is the
partition of linking every pair again, tested), and only the clusters that now hold an overrun
body are solved again (the others cannot have been touched by it: their bodies stayed in bound).
If the raised bounds link no new pair and bring no new body within reach of a wall, nothing is
solved again: the loop already saw every contact those bounds allow. A window is accepted only
when every body kept within its bound, so no contact is ever missed; time order per body is exact
because a unit's events are taken one at a time.

The output keeps the per-contact bookkeeping the decoder needs: per pair (and per wall contact)
the total impulse J and the position shift C = −Σ_k t_k J_k, so that p(dt) = p + v' dt + Σ ±C/m
exactly (the same ±1/m structure as the impulse, so the centre of mass of a free scene moves
exactly ballistically).
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass, replace
from typing import Callable

import torch
from torch import Tensor

from .contact_kernel import (Contacts, eq4_response, kinetic_energy, rotational_energy,  # noqa: F401 (Contacts: the API)
                             rough_response)
from .event_loop import EventLoop, LoopResult
from .frame_windows import Window, merged
from .neighbours import BodyTree, NeighbourList, candidate_pairs, clusters, safe_norm

MAX_EVENTS_PER_FRAME = 20_000  # loop iterations of one window; past it see ``on_cap``
SKIN_SPEEDS = 2.0  # extra speed bound, in the scene's top speed: one hit at most doubles a speed
SPLIT_SKIN_RMS = 2.0  # the same for big scenes, in the scene's rms speed (the top grows with N; overruns re-solve)
SPLIT_MIN_BODIES = 64  # bodies; a bigger scene is cut into windows and clusters
WINDOWS_PER_FRAME = 16  # a big scene's shortest window is dt / this (measured: 8–32 differ by noise)
CLUSTER_BODIES = 64  # a window is halved until no cluster has more bodies (fewer events per unit)
CROWDED_LINKS = 0.9  # links per body past which a span is halved without clustering (see _span)
LIST_FRAMES = 2.0  # a kept neighbour list's skin, in frames of the fastest body's flight (both ends)
SPEED_TOL = 1e-12  # relative; an impulse's round-off is no overrun
RAISE_SPEEDS = 2.0  # an overrun body's new bound, in its peak speed
ON_CAP = ("warn", "raise", "flag")


class FrameCapError(RuntimeError):
    """Scenes of a frame that needed more than ``MAX_EVENTS_PER_FRAME`` loop iterations in one window
    (``on_cap='raise'``): ``scenes`` their indices in the batch, ``cap`` the limit."""

    def __init__(self, scenes: list[int], cap: int):
        self.scenes, self.cap = scenes, cap
        super().__init__(f"frame solver: scene {', '.join(map(str, scenes))}: more than {cap} event "
                         f"iterations in one window of the frame")


@dataclass
class FrameEvents:
    """One resolved frame of a batch. pos, vel (N, 2) at the end of the frame, float64.

    pairs (2, P) the body pairs (i < j) that touched inside the frame, pair_impulse (P, 2) the
    total impulse on pairs[1] (−it on pairs[0]), pair_shift (P, 2) C = −Σ t_k J_k, pair_time (P,)
    the first contact time; wall_body, wall_side (K,) the walls touched (side 0..3 = xmin, ymin,
    xmax, ymax), wall_impulse, wall_shift (K, 2) the same for the impulse each wall gave its body,
    wall_time (K,). events (B,) contacts per scene; capped (B,) scenes that hit MAX_EVENTS_PER_FRAME
    (their capped window ended ballistically); re_solved (B,) scenes where a cluster was re-solved
    because a body outran its speed bound. Rough disks: spin ω (N,) at the end of the frame and
    turn (N,) the angle each disk turned in it (None for a smooth batch).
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
    re_solved: Tensor
    spin: Tensor | None = None  # rough disks: ω (N,) at the end of the frame
    turn: Tensor | None = None  # rough disks: angle turned in the frame (N,)


def resolve_frame(pos: Tensor, vel: Tensor, mass: Tensor, radius: Tensor, restitution: Tensor,
                  batch: Tensor, box: Tensor | None, dt: float, num_scenes: int | None = None,
                  response: Callable[[Contacts], Tensor] | None = None, on_cap: str = "warn",
                  neighbours: NeighbourList | None = None, spin: Tensor | None = None,
                  friction: Tensor | None = None) -> FrameEvents:
    """Every contact of the frame [0, dt] of each scene, in time order (see the module docstring).

    pos, vel (N, 2); mass, radius, restitution (N,) (restitution: the scene's e per body);
    batch (N,) long; box (B, 4) with NaN rows for free space, or None. ``response`` gives each
    contact's impulse (default :func:`eq4_response`, the exact engine); a learned model passes its
    network here, so the kinematics (which contact, when, along which normal) stay exact.
    ``on_cap``: what a scene past ``MAX_EVENTS_PER_FRAME`` does: ``warn`` (one warning with the
    count; a model's prior), ``raise`` (:class:`FrameCapError` naming the scenes; an engine) or
    ``flag`` (only ``capped``). ``neighbours``: a :class:`NeighbourList` a rollout keeps from frame to
    frame, so that a big scene's k-d tree is queried every few frames, not every one (the same result).
    ``spin`` ω (N,) rad/s and ``friction`` μ (N,) (the scene's μ per body) make the batch rough (DESIGN §1
    *Rough disks*): the default response is then :func:`rough_response` (eq. 4 and Coulomb friction), the
    response sees both spins and μ, and its tangential impulse turns the disks. Without them none of
    this runs: a smooth batch's frame is the same, bit for bit.

    Differentiable: out.pos and out.vel carry gradients w.r.t. pos, vel, mass and restitution
    (contact times included) and w.r.t. whatever the response computes; the discrete choices
    (which contact comes next, the clusters) are constant pieces, as in any event-driven model.
    """
    if on_cap not in ON_CAP:
        raise ValueError(f"on_cap must be one of {', '.join(ON_CAP)}, got {on_cap!r}")
    b = int(num_scenes if num_scenes is not None else (len(box) if box is not None
                                                      else int(batch.max()) + 1 if len(batch) else 0))
    if (spin is None) != (friction is None):
        raise ValueError("resolve_frame: a rough batch needs both spin and friction (or neither)")
    box_rows = None if box is None else box.double()[batch]
    rough = None if spin is None else (spin.double(), friction.double())
    if response is None:
        response = eq4_response if rough is None else rough_response
    frame = _Frame(pos.double(), vel.double(), mass.double(), radius.double(), restitution.double(), batch,
                   box_rows, dt, b, response, NeighbourList() if neighbours is None else neighbours, rough)
    out = frame.solve()
    capped = out.capped.nonzero().flatten().tolist()
    if capped and on_cap == "raise":
        raise FrameCapError(capped, MAX_EVENTS_PER_FRAME)
    if capped and on_cap == "warn":
        warnings.warn(f"frame solver: {len(capped)} of {b} scenes hit MAX_EVENTS_PER_FRAME = "
                      f"{MAX_EVENTS_PER_FRAME} in this frame; the rest of their window was ballistic",
                      RuntimeWarning, stacklevel=2)
    return out


class _Frame:
    """One frame of a batch: speed bounds, candidate pairs, windows; see the module docstring."""

    def __init__(self, p, v, m, r, e, batch, box_rows, dt, b, response, neighbours, rough=None):
        self.p, self.v, self.m, self.e, self.batch = p, v, m, e, batch
        self.spin, self.friction = (None, None) if rough is None else rough
        # the loop reads r and the box rows as given (a forward-mode caller gives them zero tangents: see
        # event_loop.py); which pairs and walls to watch is a choice, read off them detached
        self.loop_r, self.loop_box = r, box_rows
        self.r, self.box = r.detach(), None if box_rows is None else box_rows.detach()
        self.dt, self.b, self.response, self.n = dt, b, response, len(p)
        speed = self.speed = safe_norm(v.detach())  # the kept list's skin reads its top too
        zeros = torch.zeros(b, dtype=p.dtype, device=p.device)
        energy = kinetic_energy(v.detach(), m.detach(), batch, b)
        if self.spin is not None:  # friction can turn spin into flight: the spin's energy counts too
            energy = energy + rotational_energy(self.spin.detach(), m.detach(), self.r, batch, b)
            speed = speed + self.spin.detach().abs() * self.r  # the guess reads each rim's speed too
        self.limit = (2.0 * energy[batch] / m.detach()).sqrt()
        sizes = torch.bincount(batch, minlength=b) if len(batch) else zeros.long()
        self.split = bool(len(sizes)) and int(sizes.max()) > SPLIT_MIN_BODIES
        if self.split:  # a hit kicks a light body harder: by (1 + e) m_k/(m_i + m_k) u_n, m_k here the scene's mean
            rms = (zeros.index_add(0, batch, speed**2) / sizes.clamp_min(1)).sqrt()
            mean_mass = (zeros.index_add(0, batch, m.detach()) / sizes.clamp_min(1))[batch]
            ref = (rms * SPLIT_SKIN_RMS)[batch] * (2.0 * mean_mass / (m.detach() + mean_mass))
        else:
            ref = (zeros.scatter_reduce(0, batch, speed, "amax") * SKIN_SPEEDS)[batch]
        self.bound = torch.minimum(speed + ref, self.limit)
        self.re_solved = torch.zeros(b, dtype=torch.bool, device=p.device)
        self.neighbours, self.tree, self.drift = neighbours, None, 0.0
        self.pairs = self._candidates(p, 0.0)
        self.windows: list[Window] = []

    def solve(self) -> FrameEvents:
        """The frame window by window: each as long as keeps its biggest cluster to CLUSTER_BODIES
        (a sparse scene takes the frame in one window, a crowded one in up to WINDOWS_PER_FRAME)."""
        p, v, tick, ticks = self.p, self.v, 0, WINDOWS_PER_FRAME
        spin, turn = self.spin, None if self.spin is None else torch.zeros_like(self.spin)
        while tick < WINDOWS_PER_FRAME:
            ticks, units = self._span(p, tick, 2 * ticks)
            t0 = self.dt * tick / WINDOWS_PER_FRAME
            span = self.dt - t0 if tick + ticks == WINDOWS_PER_FRAME else self.dt * ticks / WINDOWS_PER_FRAME
            window = self._window(p, v, spin, t0, span, units)
            self.windows.append(window)
            p, v, tick = window.pos, window.vel, tick + ticks
            if spin is not None:
                spin, turn = window.spin, turn + window.turn
        events = self._events(p, v)
        return events if spin is None else replace(events, spin=spin, turn=turn)

    def _span(self, p: Tensor, tick: int, longest: int) -> tuple[int, tuple]:
        """The longest window from ``tick`` (in frame / WINDOWS_PER_FRAME), of at most ``longest`` ticks
        (twice the last: crowding changes slowly), whose biggest cluster has at most CLUSTER_BODIES
        bodies (or one tick), and its links, wall bodies and cluster labels. A span with more than
        CROWDED_LINKS links a body is halved without clustering it: on the bench's crowded and sparse
        scenes (1k–10k disks) every span that clustered within the limit had at most 0.71 links a
        body and every one that did not at least 1.07; a span refused so costs its links only (clustering
        them costs 2–3× as much: 260–580 µs at 1,000–3,000 crowded disks)."""
        ticks = min(WINDOWS_PER_FRAME - tick, longest) if self.split else WINDOWS_PER_FRAME
        gaps = self._gaps(p)  # the same for every span tried from here
        while True:
            links = self._links(self.dt * ticks / WINDOWS_PER_FRAME, gaps)
            if ticks > 1 and self.split and links[0].shape[1] > CROWDED_LINKS * self.n:
                ticks //= 2  # too crowded to cluster small: no need to find the clusters to see it
                continue
            units = self._clustered(*links)
            if ticks == 1 or not self.split or int(torch.bincount(units[3]).max()) <= CLUSTER_BODIES:
                return ticks, units
            ticks //= 2

    def _window(self, p: Tensor, v: Tensor, spin: Tensor | None, t0: float, span: float, units: tuple) -> Window:
        """One window from (p, v, ω) at t0, re-solved locally until every body kept within its bound."""
        window, _ = self._solve_units(p, v, spin, t0, span, None, units)
        while True:
            over = window.peak > self.bound * (1.0 + SPEED_TOL)
            if not bool(over.any()):
                return window
            peak = window.peak
            # a response that adds energy (a learned one may) can pass √(2E/m): then only the peak counts
            raised = torch.where(peak < self.limit, torch.minimum(RAISE_SPEEDS * peak, self.limit), RAISE_SPEEDS * peak)
            self.bound = torch.where(over, raised, self.bound)
            self.pairs = self._candidates(p, t0, over.nonzero().flatten())
            links = self._raised_links(p, span, over, units)
            if _links_nothing_new(units, links):
                continue  # the window was solved on the links the raised bounds give: it stands
            self.re_solved[self.batch[over]] = True
            fresh_units = self._merged_units(units, *links)
            fresh, redo = self._solve_units(p, v, spin, t0, span, over, fresh_units)
            window, units = window.spliced(fresh, redo, self.n), fresh_units

    @torch.no_grad()  # which pairs to watch is a discrete choice: no gradient
    def _candidates(self, p: Tensor, t0: float, raised: Tensor | None = None) -> Tensor:
        """Pairs (2, P) that may touch within [t0, dt] while every body keeps within its bound; with
        ``raised`` (bodies whose bound just grew), the current pairs and those of the raised bodies,
        found in the k-d tree (a body x is within drift + bound_x × t0 of where the tree saw it)."""
        p, budget = p.detach(), self.bound * (self.dt - t0)
        within = lambda pairs: pairs[:, _gap(p, self.r, pairs) <= budget.index_select(0, pairs[0])
                                     + budget.index_select(0, pairs[1])]
        if raised is not None and self.tree is not None:
            # only pairs of a raised body are new; the current ones still hold (bounds only grow)
            top = self.bound.max()
            reach = (self.r[raised] + self.r.max() + (self.bound[raised] + top) * (self.dt - t0) + top * t0
                     + self.drift)
            extra = within(self.tree.partners(raised, p[raised], reach))
            keys = _merged_keys(self.pairs[0] * self.n + self.pairs[1], extra[0] * self.n + extra[1])
            return torch.stack([keys // self.n, keys % self.n])
        reach = float(2.0 * self.r.max() + 2.0 * budget.max()) if self.n else 0.0
        if not self.split:
            return within(candidate_pairs(p, self.batch, reach))
        skin = 2.0 * LIST_FRAMES * float(self.speed.max()) * self.dt
        listed, self.drift = self.neighbours.pairs(p, self.batch, reach, skin)
        self.tree = self.neighbours.tree  # kept for the re-solves' local queries
        pairs = within(listed)  # sorted once filtered: far fewer to sort
        keys = (pairs[0] * self.n + pairs[1]).sort().values
        return torch.stack([keys // self.n, keys % self.n])

    @torch.no_grad()
    def _gaps(self, p: Tensor) -> tuple[Tensor, Tensor | None] | None:
        """Big scenes: the surface gap of every candidate pair (P,) and each body's room to its
        nearest wall (N,) (None in free space) at ``p``; small scenes: None (every candidate links)."""
        if not self.split:
            return None
        return _gap(p.detach(), self.r, self.pairs), self._room(p)

    def _room(self, p: Tensor) -> Tensor | None:
        """Each body's room to its nearest wall (N,) at ``p``; None in free space (NaN rows of a
        batch's free scenes compare False wherever it is used)."""
        if self.box is None:
            return None
        p = p.detach()
        return torch.minimum(p - self.box[:, :2], self.box[:, 2:] - p).min(1).values - self.r

    @torch.no_grad()
    def _links(self, span: float, gaps) -> tuple[Tensor, Tensor]:
        """The window's links (2, L) (candidate pairs that may touch within ``span``) and the bodies
        that may reach a wall in it (N,) bool; for small scenes every candidate and boxed body."""
        boxed = (torch.zeros(self.n, dtype=torch.bool, device=self.r.device) if self.box is None
                 else torch.isfinite(self.box[:, 0]))
        if not self.split:
            return self.pairs, boxed
        (gap, room), reach, (i, j) = gaps, self.bound * span, self.pairs
        links = self.pairs[:, gap <= reach.index_select(0, i) + reach.index_select(0, j)]
        if room is not None:
            boxed = boxed & (room <= reach)
        return links, boxed

    @torch.no_grad()
    def _raised_links(self, p: Tensor, span: float, over: Tensor, units: tuple) -> tuple[Tensor, Tensor, Tensor]:
        """:meth:`_links` at ``p`` once the bounds of ``over`` (N,) bool have grown, from the window's
        ``units`` and only the raised bodies' pairs and walls: bounds only grow, so every other link and
        wall body stands. Returns the links (ascending keys), the wall bodies, and the raised bodies' own
        links (2, K) (what :meth:`_merged_units` joins clusters along)."""
        links, walls, n = units[0], units[1], self.n
        if not self.split:  # a small scene links every candidate: the candidates are the links
            return self._links(span, None) + (links[:, :0],)
        pairs, reach = self.pairs, self.bound * span
        mine = pairs[:, (over.index_select(0, pairs[0]) | over.index_select(0, pairs[1])).nonzero().squeeze(1)]
        gap = _gap(p.detach(), self.r, mine)
        own = mine[:, gap <= reach.index_select(0, mine[0]) + reach.index_select(0, mine[1])]
        keys = _merged_keys(links[0] * n + links[1], own[0] * n + own[1])
        room = self._room(p)
        if room is not None:
            walls = walls | (over & (room <= reach))
        return torch.stack([keys // n, keys % n]), walls, own

    def _merged_units(self, units: tuple, links: Tensor, walls: Tensor, own: Tensor) -> tuple:
        """:meth:`_clustered` for :meth:`_raised_links`: the window's clusters joined along the raised
        bodies' own links (the same partition as clustering every link again, from a few links)."""
        if not self.split:
            return self._clustered(links, walls)
        _, _, involved, label = units
        involved = involved | walls
        involved[own.flatten()] = True
        return links, walls, involved, clusters(self.n, label[own]).index_select(0, label)

    def _units(self, p: Tensor, span: float, gaps=None) -> tuple[Tensor, Tensor, Tensor, Tensor]:
        """The window's links, the bodies that may reach a wall, the bodies in the loop (N,) bool and
        each body's unit label (N,): its cluster (big scenes) or its scene (small ones). ``gaps``:
        :meth:`_gaps` at p, when the caller has them."""
        return self._clustered(*self._links(span, self._gaps(p) if gaps is None else gaps))

    def _clustered(self, links: Tensor, walls: Tensor) -> tuple[Tensor, Tensor, Tensor, Tensor]:
        """:meth:`_units` from the window's links and wall bodies."""
        if not self.split:
            return links, walls, torch.ones(self.n, dtype=torch.bool, device=links.device), self.batch
        involved = walls.clone()
        involved[links.flatten()] = True
        return links, walls, involved, clusters(self.n, links)

    def _solve_units(self, p, v, spin, t0, span, over, units) -> tuple[Window, Tensor]:
        """The event loop over the window's units from (p, v, ω) at t0; with ``over`` (N,) bool only over
        the units that hold an overrun body. Returns the window and the bodies it solved (N,) bool."""
        links, walls, involved, label = units
        if over is None and not self.split and self.n:  # a batch of small scenes: every body, no gathers
            rep = torch.full((self.b,), self.n, dtype=torch.long, device=p.device)
            rep = rep.scatter_reduce(0, self.batch, torch.arange(self.n, device=p.device), "amin").clamp_max(self.n - 1)
            loop = EventLoop(p, v, self.m, self.loop_r, self.e, self.batch, torch.arange(self.b, device=p.device),
                             self.loop_box, links, walls.nonzero().flatten(), t0, span, self.response,
                             MAX_EVENTS_PER_FRAME, spin, self.friction)
            return self._window_of(loop.run(), p, v, spin, span, None, links, rep), involved
        mask = involved if over is None else torch.isin(label, label[over])
        bodies = mask.nonzero().flatten()
        _, unit = torch.unique(label.index_select(0, bodies), return_inverse=True)
        rep = torch.full((int(unit.max()) + 1 if len(unit) else 0,), self.n, dtype=torch.long, device=p.device)
        rep = rep.scatter_reduce(0, unit, bodies, "amin")
        local = torch.full((self.n,), -1, dtype=torch.long, device=p.device)
        local[bodies] = torch.arange(len(bodies), device=p.device)
        inside = links[:, mask.index_select(0, links[0])]  # a link never leaves its unit
        wall_bodies = local[(walls & mask).nonzero().flatten()]
        rows = lambda x: None if x is None else x.index_select(0, bodies)
        loop = EventLoop(rows(p), rows(v), rows(self.m), rows(self.loop_r), rows(self.e), unit,
                         self.batch.index_select(0, rep),
                         rows(self.loop_box), local.index_select(0, inside.flatten()).view(2, -1), wall_bodies,
                         t0, span, _in_batch_ids(self.response, bodies), MAX_EVENTS_PER_FRAME, rows(spin),
                         rows(self.friction))
        return self._window_of(loop.run(), p, v, spin, span, bodies, inside, rep), mask

    def _window_of(self, res: LoopResult, p, v, spin, span, bodies, inside, rep) -> Window:
        """The loop's result on ``bodies`` (None: every body) as a window of the whole batch (the rest flies):
        its contact records keyed by pair (i·N + j) and wall (body·4 + side) in the batch's numbering."""
        (k, jp, tp), (wk, jw, tw) = res.pairs, res.walls
        pair_key = (inside[0] * self.n + inside[1]).index_select(0, k)
        records = lambda j, t: (j, -(t[:, None] * j), t.detach())  # impulse, shift −t·J, first time
        if bodies is None:
            return Window(res.pos, res.vel, res.peak, pair_key, records(jp, tp), wk, records(jw, tw), rep, res.count,
                          res.capped, res.spin, res.turn)
        rough = () if spin is None else (spin.index_put((bodies,), res.spin), (spin * span).index_put((bodies,), res.turn))
        return Window((p + v * span).index_put((bodies,), res.pos), v.index_put((bodies,), res.vel),
                      safe_norm(v.detach()).index_put((bodies,), res.peak), pair_key, records(jp, tp),
                      bodies.index_select(0, wk // 4) * 4 + wk % 4, records(jw, tw), rep, res.count, res.capped,
                      *rough)

    def _events(self, p: Tensor, v: Tensor) -> FrameEvents:
        """The frame's contacts from its windows' records: per pair and per wall, summed over windows."""
        ws = self.windows
        pi, pj, p_imp, p_shift, p_time = merged([w.pair_key for w in ws], [w.pair_rec for w in ws], self.n)
        wb, side, w_imp, w_shift, w_time = merged([w.wall_key for w in ws], [w.wall_rec for w in ws], 4)
        rep = torch.cat([w.unit_rep for w in ws])
        count = torch.zeros(self.b, dtype=torch.long, device=p.device).index_add(0, self.batch[rep],
                                                                                 torch.cat([w.unit_count for w in ws]))
        capped = torch.zeros(self.b, dtype=torch.bool, device=p.device)
        capped[self.batch[rep[torch.cat([w.unit_capped for w in ws])]]] = True
        return FrameEvents(p, v, torch.stack([pi, pj]), p_imp, p_shift, p_time, wb, side, w_imp, w_shift, w_time,
                           count, capped, self.re_solved)


def _merged_keys(keys: Tensor, new: Tensor) -> Tensor:
    """Two ascending key lists (K,) and (k,), k small, merged ascending without repeats, in
    O(K log k): the raised bodies' few pairs slotted into the frame's many, with no sort of them all."""
    if len(keys):
        at = torch.searchsorted(keys, new)
        new = new[keys[at.clamp_max(len(keys) - 1)] != new]
    if not len(new):
        return keys
    out = keys.new_empty(len(keys) + len(new))
    out[torch.arange(len(keys), device=keys.device) + torch.searchsorted(new, keys)] = keys
    out[torch.searchsorted(keys, new) + torch.arange(len(new), device=new.device)] = new
    return out


def _links_nothing_new(solved: tuple, raised: tuple) -> bool:  # (links, wall bodies, ...) each
    """Did raising some bounds link no new pair and bring no new body within reach of a wall?
    Bounds only grow, so the raised links and wall bodies hold the solved ones: equal counts mean
    equal sets, and the loop already saw every contact the raised bounds allow."""
    return solved[0].shape[1] == raised[0].shape[1] and int(solved[1].sum()) == int(raised[1].sum())


def _gap(p: Tensor, r: Tensor, pairs: Tensor) -> Tensor:
    """Surface gap (P,) of each pair (2, P); rows by index_select (~3× p[i] on the CPU, same values)."""
    i, j = pairs
    dp = p.index_select(0, j) - p.index_select(0, i)
    return safe_norm(dp) - r.index_select(0, i) - r.index_select(0, j)


def _in_batch_ids(response, bodies: Tensor):
    """The response seen with the batch's body indices: a loop over gathered ``bodies`` numbers them
    0..len−1, but a response may look bodies up by index (a learned one reads their embeddings).
    Eq. 4 reads no index, so it is handed over as it is."""
    if response is eq4_response:
        return response

    def call(c: Contacts) -> Tensor:
        first = torch.where(c.first >= 0, bodies[c.first.clamp_min(0)], c.first)
        return response(replace(c, first=first, second=bodies[c.second]))
    return call

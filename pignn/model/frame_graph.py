"""Preprocess: the graph a learned simulator's network sees for one frame (no weights involved).

    edges    = builder(state)              pairs that can interact (contact: within dt)
    ghosts   = wall images of bodies that can reach a wall within dt (+ margin)
    features = node and pair-frame edge features of the bodies with an edge, float64

With a prior (the hybrid), the frame is solved first and the graph is the frame's contacts: the
pairs and walls the solver saw touch. A body with no edge is left out: it costs nothing.
"""
from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor

from ..graphs.builders import build_graph, contact_graph, pair_speed, safe_norm, wall_contacts
from ..graphs.features import edge_features, make_ghosts, node_features, pair_frame
from ..physics.frame_solver import FrameEvents, resolve_frame
from .decoders import PairPrior
from .spec import SimulatorSpec
from .state import State


@dataclass
class FrameGraph:
    """Bodies plus ghosts ("ext" nodes), pairs over them, features of the active nodes; with a
    prior, the solved frame it corrects."""

    edge_index: Tensor  # (2, E) body–body
    pairs: Tensor  # (2, P) over ext nodes: body pairs, then (body, ghost) pairs
    num_body_pairs: int
    wall_body: Tensor
    wall_side: Tensor
    active: Tensor  # (N',) ext indices of nodes with an edge, sorted
    local_pairs: Tensor  # (2, P) into active
    frame: object
    inv_mass: Tensor  # (N',) of active nodes
    node_x: Tensor  # (N', F_node) float64
    edge_x: Tensor  # (2P, F_edge) float64
    events: FrameEvents | None = None  # the prior's solved frame

    @classmethod
    def of_events(cls, ev: FrameEvents) -> "FrameGraph":
        """The solved frame's contacts as a graph without nodes or features (nothing will read them)."""
        none = ev.pairs.new_zeros(0)
        nothing = ev.pos.new_zeros(0, 0)
        return cls(torch.cat([ev.pairs, ev.pairs.flip(0)], dim=1), ev.pairs, ev.pairs.shape[1], ev.wall_body,
                   ev.wall_side, none, none.view(2, 0), None, nothing, nothing, nothing, ev)

    @property
    def empty(self) -> bool:
        return not self.pairs.shape[1]

    def pair_prior(self, n: int) -> PairPrior:
        """The solver's impulse, shift and first contact time for each decoder pair, in ``pairs`` order:
        body pairs (found by key among the solver's sorted pairs; a builder-only pair did not touch),
        then the wall pairs, which are the solver's own wall contacts in its order. A wall pair's
        impulse is the one on the ghost: minus what the wall gave the body."""
        ev, body = self.events, self.pairs[:, : self.num_body_pairs]
        keys, ev_keys = body[0] * n + body[1], ev.pairs[0] * n + ev.pairs[1]
        impulse = body.new_zeros(len(keys), 2, dtype=torch.float64)
        shift = torch.zeros_like(impulse)
        time = torch.full((len(keys),), torch.inf, dtype=torch.float64, device=keys.device)
        if len(ev_keys):
            at = torch.searchsorted(ev_keys, keys).clamp_max(len(ev_keys) - 1)
            found = ev_keys[at] == keys
            impulse[found], shift[found], time[found] = (ev.pair_impulse[at[found]], ev.pair_shift[at[found]],
                                                         ev.pair_time[at[found]])
        return PairPrior(torch.cat([impulse, -ev.wall_impulse]), torch.cat([shift, -ev.wall_shift]),
                         torch.cat([time, ev.wall_time]))


def frame_graph(spec: SimulatorSpec, s: State) -> FrameGraph:
    """The frame's graph: from the builder, or, with a prior, from the contacts of the solved frame
    (for graph.kind=full|radius the builder's pairs as well, the correction staying gated to real
    contacts)."""
    if not spec.prior:
        return _assemble(spec, s, *graph_edges(spec, s))
    ev = solved_frame(spec, s)
    if not spec.correction:  # the prior alone: no network runs, so no features either
        return FrameGraph.of_events(ev)
    pairs = ev.pairs
    if spec.graph_kind != "contact":
        built = build_graph(spec.graph_kind, s.pos, s.vel, s.radius, s.batch, spec.dt,
                            spec.radius_cutoff, spec.contact_margin)
        pairs = _union_pairs(built[:, : built.shape[1] // 2], pairs, len(s.pos))
    g = _assemble(spec, s, torch.cat([pairs, pairs.flip(0)], dim=1), ev.wall_body, ev.wall_side)
    g.events = ev
    return g


@torch.no_grad()
def solved_frame(spec: SimulatorSpec, s: State) -> FrameEvents:
    """Every contact of the frame, chains included, from the frame solver (the prior)."""
    return resolve_frame(s.pos, s.vel, s.mass, s.radius, s.restitution, s.batch, s.box, spec.dt, s.num_scenes,
                         neighbours=s.neighbours)


@torch.no_grad()  # integer outputs: the float tests inside need no autograd graph
def graph_edges(spec: SimulatorSpec, s: State) -> tuple[Tensor, Tensor, Tensor]:
    """Body–body edge_index (2, E) and wall contacts (body, side), each (K,).

    For the contact graph with ``contact_chain``, chain collisions in one frame are covered both
    ways: a body that can hit a wall may be kicked into a pair (``extra_kick``), and a body a pair
    can kick may reach a wall (``extra_speed``); see builders.contact_graph.
    """
    args = (s.pos, s.vel, s.radius, s.batch)
    wall = lambda extra=None: wall_contacts(*args, s.box, spec.dt, spec.contact_margin, extra)
    if spec.graph_kind != "contact" or not spec.contact_chain:
        ei = build_graph(spec.graph_kind, *args, spec.dt, spec.radius_cutoff, spec.contact_margin, chain=False)
        return (ei, *wall())
    wb, _ = wall()
    wall_kick = torch.zeros(len(s.pos), dtype=torch.float64, device=s.pos.device)
    wall_kick[wb] = 2 * safe_norm(s.vel[wb].double())  # a wall changes v by <= (1 + e)|v|
    ei = contact_graph(*args, spec.dt, spec.contact_margin, chain=True, extra_kick=wall_kick)
    return (ei, *wall(2 * pair_speed(ei[:, : ei.shape[1] // 2], s.vel)))


def _assemble(spec: SimulatorSpec, s: State, ei: Tensor, wb: Tensor, ws: Tensor) -> FrameGraph:
    n, device = len(s.pos), s.pos.device
    body_pairs = ei[:, : ei.shape[1] // 2]
    g = make_ghosts(s.pos, s.vel, s.batch, s.box, wb, ws)
    ghost_ids = n + torch.arange(len(wb), device=device)
    pairs = torch.cat([body_pairs, torch.stack([wb, ghost_ids])], dim=1)
    active = torch.unique(pairs.flatten())
    local = torch.full((n + len(wb),), -1, dtype=torch.long, device=device)
    local[active] = torch.arange(len(active), device=device)
    # ext node arrays restricted to the active nodes
    pos = torch.cat([s.pos, g.pos])[active]
    vel = torch.cat([s.vel, g.vel])[active]
    ext = torch.cat([torch.arange(n, device=device), wb])[active]  # the body behind each
    is_ghost = (active >= n).double()
    mass, radius, e = s.mass[ext].double(), s.radius[ext].double(), s.restitution[ext].double()
    inv_mass = torch.where(is_ghost > 0, torch.zeros_like(mass), 1.0 / mass)
    lp = local[pairs]
    frame = pair_frame(pos, vel, radius, lp[0], lp[1], spec.dt)
    is_wall = torch.cat([torch.zeros(body_pairs.shape[1]), torch.ones(len(wb))]).to(pos)
    node_x = node_features(spec.features, pos, vel, mass, radius, e, is_ghost)
    edge_x = edge_features(spec.features, frame, pos, lp[0], lp[1], inv_mass, e[lp[0]], is_wall, spec.dt)
    return FrameGraph(ei, pairs, body_pairs.shape[1], wb, ws, active, lp, frame, inv_mass, node_x, edge_x)


def _union_pairs(a: Tensor, b: Tensor, n: int) -> Tensor:
    """Undirected pairs (2, ·) in either set, i < j, sorted by (i, j)."""
    keys = torch.unique(torch.cat([a[0] * n + a[1], b[0] * n + b[1]]))  # sorted
    return torch.stack([keys // n, keys % n])

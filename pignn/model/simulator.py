"""The learned simulator: graph → features → network → decoder → integrated state.

One frame (``forward``)::

    edges   = builder(state)               pairs that can interact (contact: within dt)
    ghosts  = wall images of bodies that can reach a wall within dt (+ margin)
    h, e    = network(features)            only on bodies with an edge: a free body costs nothing
    Δv, Δp  = decoder(h, e, pair frame)    float64
    v'      = v + Δv
    p'      = p + v' dt + Δp               Δp: mid-frame contact correction (see decoders)
    p', v'  = keep_in_box(p', v')          safety net: no body ends outside its box

A body with no edge and no wall contact moves ballistically, exactly:
Δv = 0, p' = p + v dt. A frame with no edge at all runs no network.
State is integrated in float64; the network runs in float32.

Collisions between frames: a contact at t* inside the frame gives the exact
p(dt) = p + v' dt − t* Δv; the impulse decoder builds that −t*·J term in (with t*
from the pair frame) and learns the rest, with the same ±1/m structure as the
impulse, so the centre of mass stays exactly ballistic. Here (``kinematics=frame``) a
chain inside one frame (A hits B, B then hits C or a wall) gets its second edge only from
the contact graph's optional second pass (``contact_chain``, off: it cost one-step accuracy);
without it that hit comes a frame late. The default event model (``event_simulator.py``)
finds chained contacts in the frame solver's own loop and needs no second pass.
"""
from __future__ import annotations

import copy
import warnings
from dataclasses import dataclass, replace
from typing import Iterable

import torch
from torch import Tensor, nn

from ..graphs.builders import KINDS, build_graph, contact_graph, pair_speed, safe_norm, wall_contacts
from ..graphs.features import (EDGE_DIM, FEATURE_KINDS, NODE_DIM, edge_features, make_ghosts,
                               node_features, pair_frame)
from ..graphs.normalise import Normaliser, RunningMoments
from ..physics.frame_solver import FrameEvents, resolve_frame
from .decoders import DECODERS, ImpulseDecoder, PairPrior
from .network import EncodeProcess, recording_attention

DIVERGE_FACTOR = 100.0  # a scene whose speed exceeds this × its initial max speed has diverged
CONTACT_CHAIN = False  # the contact graph's chain pass (builders.contact_graph), for models without the prior


@dataclass
class State:
    """A batch of scenes at one frame. pos, vel (N, 2) float64; mass, radius, restitution (N,)
    float64 (restitution: the scene's e per body); batch (N,) long; box (B, 4) float64 with
    NaN rows for free-space scenes, or None when no scene has a box."""

    pos: Tensor
    vel: Tensor
    mass: Tensor
    radius: Tensor
    restitution: Tensor
    batch: Tensor
    box: Tensor | None = None

    @property
    def num_scenes(self) -> int:
        return len(self.box) if self.box is not None else int(self.batch.max()) + 1 if len(self.batch) else 0

    def to(self, device) -> "State":
        return State(*(None if t is None else t.to(device) for t in
                       (self.pos, self.vel, self.mass, self.radius, self.restitution, self.batch, self.box)))


@dataclass
class StepOutput:
    """One predicted frame. pos, vel, dv (N, 2) float64; pos_raw (N, 2): pos before the box
    safety net (use it in losses: the net has no gradient where it clamps);
    edge_index (2, E) body–body edges (builders' layout), num_edges = E;
    pairs (2, P) the undirected body–body pairs and impulse (P, 2) the impulse on pairs[1]
    (−impulse on pairs[0]; None for the node decoder); wall_body, wall_side (K,) the wall
    contacts and wall_impulse (K, 2) the impulse each wall gives its body."""

    pos: Tensor
    vel: Tensor
    dv: Tensor
    edge_index: Tensor
    num_edges: int
    pos_raw: Tensor
    pairs: Tensor
    impulse: Tensor | None
    wall_body: Tensor
    wall_side: Tensor
    wall_impulse: Tensor | None

    @property
    def num_wall_contacts(self) -> int:
        return len(self.wall_body)


@dataclass
class _Graph:
    """Bodies plus ghosts ("ext" nodes), pairs over them, features of the active nodes."""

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


class LearnedSimulator(nn.Module):
    """Learned one-frame simulator of colliding disks (DESIGN §3–4); see the module docstring."""

    def __init__(self, hidden=128, layers=3, heads=8, attention=True, decoder="impulse",
                 graph_kind="contact", features="invariant", radius_cutoff=2.0, contact_margin=0.1,
                 dt=0.1, contact_chain=CONTACT_CHAIN, prior=False, correction=True, impulse_scale="global",
                 impulse_form="linear"):
        super().__init__()
        if graph_kind not in KINDS:
            raise ValueError(f"graph.kind must be one of {', '.join(KINDS)}, got {graph_kind!r}")
        if features not in FEATURE_KINDS:
            raise ValueError(f"features must be one of {', '.join(FEATURE_KINDS)}, got {features!r}")
        if decoder not in DECODERS:
            raise ValueError(f"model.decoder must be one of {', '.join(DECODERS)}, got {decoder!r}")
        self.config = dict(hidden=hidden, layers=layers, heads=heads, attention=attention,
                           decoder=decoder, graph_kind=graph_kind, features=features,
                           radius_cutoff=radius_cutoff, contact_margin=contact_margin, dt=dt,
                           contact_chain=contact_chain, prior=prior, correction=correction,
                           impulse_scale=impulse_scale, impulse_form=impulse_form)
        self.graph_kind, self.features, self.dt = graph_kind, features, float(dt)
        self.radius_cutoff, self.contact_margin = float(radius_cutoff), float(contact_margin)
        self.contact_chain = bool(contact_chain)
        self.prior = bool(prior)
        # False: the frame solver's answer alone, and no network runs (without_correction, correction=false)
        self.correction = bool(correction)
        if not (self.prior or self.correction):
            raise ValueError("model.correction=false needs model.prior=true (nothing would be left to predict)")
        self.normaliser = Normaliser(NODE_DIM[features], EDGE_DIM[features])
        self.network = EncodeProcess(NODE_DIM[features], EDGE_DIM[features], hidden, layers, heads,
                                     attention)
        decoder_args = {"form": impulse_form} if decoder == "impulse" else {}
        self.decoder = DECODERS[decoder](hidden, prior=prior, scale=impulse_scale, **decoder_args)

    # --- graph and features (no weights involved) ---------------------------------------
    @torch.no_grad()  # integer outputs: the float tests inside need no autograd graph
    def _edges(self, s: State) -> tuple[Tensor, Tensor, Tensor]:
        """Body–body edge_index (2, E) and wall contacts (body, side), each (K,).

        For the contact graph, chain collisions in one frame are covered both ways: a body
        that can hit a wall may be kicked into a pair (``extra_kick``), and a body a pair
        can kick may reach a wall (``extra_speed``); see builders.contact_graph.
        """
        args = (s.pos, s.vel, s.radius, s.batch)
        wall = lambda extra=None: wall_contacts(*args, s.box, self.dt, self.contact_margin, extra)
        if self.graph_kind != "contact" or not self.contact_chain:
            ei = build_graph(self.graph_kind, *args, self.dt, self.radius_cutoff, self.contact_margin,
                             chain=False)
            return (ei, *wall())
        wb, _ = wall()
        wall_kick = torch.zeros(len(s.pos), dtype=torch.float64, device=s.pos.device)
        wall_kick[wb] = 2 * safe_norm(s.vel[wb].double())  # a wall changes v by <= (1 + e)|v|
        ei = contact_graph(*args, self.dt, self.contact_margin, chain=True, extra_kick=wall_kick)
        return (ei, *wall(2 * pair_speed(ei[:, : ei.shape[1] // 2], s.vel)))

    @torch.no_grad()
    def _events(self, s: State) -> FrameEvents:
        """Every contact of the frame, chains included, from the frame solver (the prior)."""
        return resolve_frame(s.pos, s.vel, s.mass, s.radius, s.restitution, s.batch, s.box, self.dt,
                             s.num_scenes)

    def _graph_and_prior(self, s: State) -> tuple["_Graph", FrameEvents | None]:
        """The graph the network sees and, with the prior, the solved frame it corrects.

        With the prior the graph is the frame's contacts: the pairs and walls the solver saw
        touch (for graph.kind=full|radius, the builder's pairs as well, the correction staying
        gated to real contacts). A body that touches nothing in the frame has no edge."""
        if not self.prior:
            return self._graph(s), None
        ev = self._events(s)
        pairs = ev.pairs
        if self.graph_kind != "contact":
            built = build_graph(self.graph_kind, s.pos, s.vel, s.radius, s.batch, self.dt,
                                self.radius_cutoff, self.contact_margin)
            pairs = _union_pairs(built[:, : built.shape[1] // 2], pairs, len(s.pos))
        return self._graph(s, (torch.cat([pairs, pairs.flip(0)], dim=1), ev.wall_body, ev.wall_side)), ev

    def _graph(self, s: State, edges: tuple[Tensor, Tensor, Tensor] | None = None) -> _Graph:
        n = len(s.pos)
        ei, wb, ws = self._edges(s) if edges is None else edges
        body_pairs = ei[:, : ei.shape[1] // 2]
        g = make_ghosts(s.pos, s.vel, s.batch, s.box, wb, ws)
        ghost_ids = n + torch.arange(len(wb), device=s.pos.device)
        pairs = torch.cat([body_pairs, torch.stack([wb, ghost_ids])], dim=1)
        active = torch.unique(pairs.flatten())
        local = torch.full((n + len(wb),), -1, dtype=torch.long, device=s.pos.device)
        local[active] = torch.arange(len(active), device=s.pos.device)
        # ext node arrays restricted to the active nodes
        pos = torch.cat([s.pos, g.pos])[active]
        vel = torch.cat([s.vel, g.vel])[active]
        ext = torch.cat([torch.arange(n, device=s.pos.device), wb])[active]  # the body behind each
        is_ghost = (active >= n).double()
        mass, radius, e = s.mass[ext].double(), s.radius[ext].double(), s.restitution[ext].double()
        inv_mass = torch.where(is_ghost > 0, torch.zeros_like(mass), 1.0 / mass)
        lp = local[pairs]
        frame = pair_frame(pos, vel, radius, lp[0], lp[1], self.dt)
        is_wall = torch.cat([torch.zeros(body_pairs.shape[1]), torch.ones(len(wb))]).to(pos)
        node_x = node_features(self.features, pos, vel, mass, radius, e, is_ghost)
        edge_x = edge_features(self.features, frame, pos, lp[0], lp[1], inv_mass, e[lp[0]], is_wall,
                               self.dt)
        return _Graph(ei, pairs, body_pairs.shape[1], wb, ws, active, lp, frame, inv_mass, node_x, edge_x)

    def without_correction(self) -> "LearnedSimulator":
        """A copy that runs the prior (the frame solver) alone and no network; this one is unchanged."""
        if not self.prior:
            raise ValueError("correction=false needs a model with model.prior=true (there is no prior to keep)")
        alone = copy.deepcopy(self)
        alone.correction = False
        return alone

    # --- one frame ------------------------------------------------------------------------
    def forward(self, state: State) -> StepOutput:
        """Predict the frame ``dt`` ahead of ``state``; differentiable w.r.t. the weights."""
        if self.prior and not self.correction:
            return self._solver_step(state)
        g, ev = self._graph_and_prior(state)
        n = len(state.pos)
        dv = state.vel.new_zeros(n, 2, dtype=torch.float64)
        dp = torch.zeros_like(dv)
        impulse = wall_impulse = None
        if g.pairs.shape[1]:
            x, ea = self.normaliser.node(g.node_x), self.normaliser.edge(g.edge_x)
            edge_index = torch.cat([g.local_pairs, g.local_pairs.flip(0)], dim=1)
            h, e = self.network(x, edge_index, ea)
            prior = None if ev is None else _pair_prior(ev, g, n)
            dv_l, dp_l, imp = self.decoder(h, e, g.local_pairs, g.frame, g.inv_mass,
                                           self.normaliser.vel_scale, self.dt, prior)
            real = g.active < n
            dv = dv.index_put((g.active[real],), dv_l[real])
            dp = dp.index_put((g.active[real],), dp_l[real])
            if imp is not None:
                impulse, wall_impulse = imp[: g.num_body_pairs], -imp[g.num_body_pairs:]
        elif isinstance(self.decoder, ImpulseDecoder):
            impulse = wall_impulse = dv.new_zeros(0, 2)
        vel = state.vel.double() + dv
        pos_raw = state.pos.double() + vel * self.dt + dp
        pos, vel = keep_in_box(pos_raw, vel, state)
        return StepOutput(pos, vel, dv, g.edge_index, int(g.edge_index.shape[1]), pos_raw,
                          g.pairs[:, : g.num_body_pairs], impulse, g.wall_body, g.wall_side,
                          wall_impulse)

    def _solver_step(self, state: State) -> StepOutput:
        """The prior alone: the frame solver's state, no network (nothing learned to add)."""
        ev = self._events(state)
        pos, vel = keep_in_box(ev.pos, ev.vel, state)
        return StepOutput(pos, vel, ev.vel - state.vel.double(), torch.cat([ev.pairs, ev.pairs.flip(0)], 1),
                          2 * ev.pairs.shape[1], ev.pos, ev.pairs, ev.pair_impulse, ev.wall_body,
                          ev.wall_side, ev.wall_impulse)

    @torch.no_grad()
    def attention_weights(self, state: State) -> tuple[Tensor, list]:
        """Edges (2, E) over bodies and wall ghosts (index ≥ N: a ghost of body ``wall_body``) and,
        per processor layer, the attention (E, heads) each edge got in this frame; [] without attention."""
        g, _ = self._graph_and_prior(state)
        with recording_attention(self.network) as layers:
            self(state)
        edges = g.active[torch.cat([g.local_pairs, g.local_pairs.flip(0)], dim=1)]
        return edges, [layer.attention for layer in layers if layer.attention is not None]

    # --- normalisation ----------------------------------------------------------------------
    @torch.no_grad()
    def fit_normaliser(self, states: Iterable[State]) -> None:
        """Feature mean/std (over the edges and active nodes the network sees) and the RMS
        body speed, from the training split; stored in buffers (state_dict, checkpoints)."""
        node = RunningMoments(self.normaliser.node_mean.numel())
        edge = RunningMoments(self.normaliser.edge_mean.numel())
        speed_sq, bodies = 0.0, 0
        for s in states:
            g, _ = self._graph_and_prior(s)
            node.add(g.node_x)
            edge.add(g.edge_x)
            speed_sq += float((s.vel.double() ** 2).sum())
            bodies += len(s.vel)
        self.normaliser.set(node, edge, speed_sq, bodies)

    # --- autoregressive rollout ---------------------------------------------------------------
    def rollout(self, state: State, steps: int) -> tuple[Tensor, Tensor, Tensor]:
        """positions (T+1, N, 2), velocities (T+1, N, 2) float64, diverged (B,) bool; frame 0 = input.

        A scene whose state turns non-finite or whose speed exceeds DIVERGE_FACTOR × its
        initial max speed (at least × the fitted velocity scale) is marked diverged and held
        at its last good state; one warning names how many scenes diverged.
        """
        with torch.set_grad_enabled(self.training and torch.is_grad_enabled()):
            b = state.num_scenes
            speed0 = state.vel.double().norm(dim=1)
            vmax = torch.zeros(b, dtype=torch.float64, device=speed0.device)
            vmax = vmax.scatter_reduce(0, state.batch, speed0, "amax")
            limit = DIVERGE_FACTOR * torch.maximum(vmax, self.normaliser.vel_scale.to(vmax))
            diverged = torch.zeros(b, dtype=torch.bool, device=speed0.device)
            cur = replace(state, pos=state.pos.double(), vel=state.vel.double())
            ps, vs = [cur.pos], [cur.vel]
            for _ in range(steps):
                out = self(cur)
                ok = torch.isfinite(out.pos).all(1) & torch.isfinite(out.vel).all(1)
                ok &= out.vel.norm(dim=1) <= limit[state.batch]  # NaN compares False
                bad = torch.zeros(b, dtype=torch.bool, device=ok.device).index_put(
                    (state.batch[~ok],), torch.tensor(True, device=ok.device))
                diverged |= bad
                hold = diverged[state.batch][:, None]
                cur = replace(cur, pos=torch.where(hold, cur.pos, out.pos),
                              vel=torch.where(hold, cur.vel, out.vel))
                ps.append(cur.pos)
                vs.append(cur.vel)
            if diverged.any():
                warnings.warn(f"learned rollout: {int(diverged.sum())} of {b} scenes diverged "
                              f"(non-finite or > {DIVERGE_FACTOR:g}x initial speed); held at their "
                              "last good state", RuntimeWarning, stacklevel=2)
            return torch.stack(ps), torch.stack(vs), diverged


def _union_pairs(a: Tensor, b: Tensor, n: int) -> Tensor:
    """Undirected pairs (2, ·) in either set, i < j, sorted by (i, j)."""
    keys = torch.unique(torch.cat([a[0] * n + a[1], b[0] * n + b[1]]))  # sorted
    return torch.stack([keys // n, keys % n])


def _pair_prior(ev: FrameEvents, g: "_Graph", n: int) -> PairPrior:
    """The solver's impulse, shift and first contact time for each decoder pair, in g.pairs order:
    body pairs (found by key among the solver's sorted pairs; a builder-only pair did not touch),
    then the wall pairs, which are the solver's own wall contacts in its order. A wall pair's
    impulse is the one on the ghost: minus what the wall gave the body."""
    body = g.pairs[:, : g.num_body_pairs]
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


def clamp_to_box(pos: Tensor, state: State) -> Tensor:
    """Safety net of a model with exact kinematics: positions clamped into the box, nothing else.

    The event loop finds every wall contact, so a body can only be outside by round-off; the net
    reads no e and touches no velocity (a body left moving outward meets the wall at the start
    of the next frame, and the learned response answers it). Free-space scenes are untouched."""
    if state.box is None:
        return pos
    bb = state.box[state.batch].to(pos)
    r = state.radius.to(pos)[:, None]
    lo, hi = bb[:, :2] + r, bb[:, 2:] - r
    return torch.where(torch.isfinite(bb[:, :2]), torch.minimum(torch.maximum(pos, lo), hi), pos)


def keep_in_box(pos: Tensor, vel: Tensor, state: State) -> tuple[Tensor, Tensor]:
    """Safety net: a body past a wall is reflected back inside (by e × its excursion, then
    clamped to the box) and its outward normal velocity reversed and scaled by e.

    The wall ghosts should make this a no-op for a trained model; it guarantees that no
    body ends outside the box whatever the network predicts. Free-space scenes (NaN box
    rows) and ``box=None`` are untouched.
    """
    if state.box is None:
        return pos, vel
    bb = state.box[state.batch].to(pos)
    r, e = state.radius.to(pos)[:, None], state.restitution.to(pos)[:, None]
    lo, hi = bb[:, :2] + r, bb[:, 2:] - r
    below, above = pos < lo, pos > hi  # NaN bounds compare False
    pos = torch.where(below, lo + e * (lo - pos), pos)
    pos = torch.where(above, hi - e * (pos - hi), pos)
    boxed = torch.isfinite(bb[:, :2])
    pos = torch.where(boxed, torch.minimum(torch.maximum(pos, lo), hi), pos)
    vel = torch.where(below & (vel < 0), -e * vel, vel)
    vel = torch.where(above & (vel > 0), -e * vel, vel)
    return pos, vel

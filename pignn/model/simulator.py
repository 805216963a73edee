"""The learned simulator: preprocess → network → postprocess, one frame at a time (learning_to_simulate's layout).

One frame (``forward``)::

    g       = preprocess(state)            the frame graph (frame_graph.py): contact edges, wall ghosts,
                                           pair-frame features; with the prior, the solved frame
    h, e    = network(g)                   only on bodies with an edge: a free body costs nothing
    Δv, Δp  = decoder(h, e, pair frame)    float64 (postprocess)
    v'      = v + Δv
    p'      = p + v' dt + Δp               Δp: mid-frame contact correction (see decoders)
    p', v'  = keep_in_box(p', v')          safety net: no body ends outside its box (safety.py)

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
from dataclasses import replace
from typing import Iterable

import torch
from torch import Tensor, nn

from ..graphs.builders import KINDS
from ..graphs.features import EDGE_DIM, FEATURE_KINDS, NODE_DIM
from ..graphs.normalise import Normaliser, RunningMoments
from .decoders import DECODERS, ImpulseDecoder
from .frame_graph import FrameGraph, frame_graph
from .network import EncodeProcess, recording_attention
from .safety import RolloutFrames, guarded_rollout, keep_in_box
from .spec import SimulatorSpec
from .state import State, StepOutput


class LearnedSimulator(nn.Module):
    """Learned one-frame simulator of colliding disks (DESIGN §3–4); see the module docstring.

    Built from a :class:`SimulatorSpec` (``simulator_from_config`` reads one from a run config);
    keyword arguments change fields of it, or of the package defaults when no spec is given."""

    KINEMATICS = "frame"  # one impulse per edge for the whole frame (EventSimulator: "events")

    def __init__(self, spec: SimulatorSpec | None = None, **changes):
        super().__init__()
        spec = replace(replace(spec or SimulatorSpec.default(), **changes), kinematics=self.KINEMATICS)
        if spec.graph_kind not in KINDS:
            raise ValueError(f"graph.kind must be one of {', '.join(KINDS)}, got {spec.graph_kind!r}")
        if spec.features not in FEATURE_KINDS:
            raise ValueError(f"features must be one of {', '.join(FEATURE_KINDS)}, got {spec.features!r}")
        if spec.decoder not in DECODERS:
            raise ValueError(f"model.decoder must be one of {', '.join(DECODERS)}, got {spec.decoder!r}")
        if not (spec.prior or spec.correction):
            raise ValueError("model.correction=false needs model.prior=true (nothing would be left to predict)")
        self.spec = spec
        self.normaliser = Normaliser(NODE_DIM[spec.features], EDGE_DIM[spec.features])
        self.network = EncodeProcess(NODE_DIM[spec.features], EDGE_DIM[spec.features], spec.hidden, spec.layers,
                                     spec.heads, spec.attention, spec.conv)
        decoder_args = {"form": spec.impulse_form} if spec.decoder == "impulse" else {}
        self.decoder = DECODERS[spec.decoder](spec.hidden, prior=spec.prior, scale=spec.impulse_scale,
                                              **decoder_args)

    @property
    def config(self) -> dict:
        """The spec as a plain dict (what benches and reports print)."""
        return self.spec.as_dict()

    @property
    def dt(self) -> float:
        return float(self.spec.dt)

    @property
    def turns_disks(self) -> bool:
        """Whether the model's contacts turn disks (a rough-disk response): its state then always
        carries ω and μ, zeros for a smooth scene, in training and in rollouts alike."""
        return False

    @property
    def prior(self) -> bool:
        return self.spec.prior

    @property
    def correction(self) -> bool:
        """False: the frame solver's answer alone, and no network runs (``without_correction``)."""
        return self.spec.correction

    def without_correction(self) -> "LearnedSimulator":
        """A copy that runs the prior (the frame solver) alone and no network; this one is unchanged."""
        if not self.prior:
            raise ValueError("correction=false needs a model with model.prior=true (there is no prior to keep)")
        alone = copy.deepcopy(self)
        alone.spec = replace(self.spec, correction=False)
        return alone

    # --- one frame ------------------------------------------------------------------------
    def forward(self, state: State) -> StepOutput:
        """Predict the frame ``dt`` ahead of ``state``; differentiable w.r.t. the weights."""
        g = self.preprocess(state)
        return self.postprocess(state, g, self.process(g))

    def preprocess(self, state: State) -> FrameGraph:
        """The frame graph the network sees (no weights involved; ``frame_graph.py``)."""
        return frame_graph(self.spec, state)

    def process(self, g: FrameGraph) -> tuple[Tensor, Tensor] | None:
        """Node and edge embeddings of the graph's active nodes; None when no network runs (no edge,
        or the prior alone)."""
        if g.empty or not self.correction:
            return None
        x, ea = self.normaliser.node(g.node_x), self.normaliser.edge(g.edge_x)
        return self.network(x, torch.cat([g.local_pairs, g.local_pairs.flip(0)], dim=1), ea)

    def postprocess(self, state: State, g: FrameGraph, embedded: tuple[Tensor, Tensor] | None) -> StepOutput:
        """Decode the embeddings into Δv and Δp, integrate in float64, and apply the box safety net."""
        if g.events is not None and not self.correction:  # the prior alone: the solver's own state
            ev = g.events
            pos, vel = keep_in_box(ev.pos, ev.vel, state)
            return StepOutput(pos, vel, ev.vel - state.vel.double(), g.edge_index, int(g.edge_index.shape[1]),
                              ev.pos, ev.pairs, ev.pair_impulse, ev.wall_body, ev.wall_side, ev.wall_impulse)
        n = len(state.pos)
        dv = state.vel.new_zeros(n, 2, dtype=torch.float64)
        dp = torch.zeros_like(dv)
        impulse = wall_impulse = None
        if embedded is not None:
            h, e = embedded
            prior = None if g.events is None else g.pair_prior(n)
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
                          g.pairs[:, : g.num_body_pairs], impulse, g.wall_body, g.wall_side, wall_impulse)

    @torch.no_grad()
    def attention_weights(self, state: State) -> tuple[Tensor, list]:
        """Edges (2, E) over bodies and wall ghosts (index ≥ N: a ghost of body ``wall_body``) and,
        per processor layer, the attention (E, heads) each edge got in this frame; [] without attention."""
        g = self.preprocess(state)
        with recording_attention(self.network) as layers:  # the network alone: nothing to decode
            self.process(g)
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
            g = self.preprocess(s)
            node.add(g.node_x)
            edge.add(g.edge_x)
            speed_sq += float((s.vel.double() ** 2).sum())
            bodies += len(s.vel)
        self.normaliser.set(node, edge, speed_sq, bodies)

    # --- autoregressive rollout ---------------------------------------------------------------
    def rollout(self, state: State, steps: int) -> tuple[Tensor, Tensor, Tensor]:
        """positions (T+1, N, 2), velocities (T+1, N, 2) float64, diverged (B,) bool; frame 0 = input.
        A scene that diverges is held at its last good state, with one warning (``safety.guarded_rollout``)."""
        frames = self.rollout_frames(state, steps)
        return frames.pos, frames.vel, frames.diverged

    def rollout_frames(self, state: State, steps: int) -> RolloutFrames:
        """:meth:`rollout` with the spins and angles of a rough batch (:class:`safety.RolloutFrames`)."""
        with torch.set_grad_enabled(self.training and torch.is_grad_enabled()):
            return guarded_rollout(self, state, steps, self.normaliser.vel_scale)

"""The learned PI-GNN with exact kinematics: the network decides every contact of the frame.

One frame (``forward``)::

    graph   = contact graph + wall ghosts      pairs and walls that can touch within dt
    events  = resolve_frame(state, response)   every contact in time order (frame solver)
    h       = network(features)                on the graph's components that a contact reaches
    J_k     = response(contact k, h)           the network's impulse, at the moment of contact

The kinematics are structure (DESIGN §4): which pair or wall touches next, when, along which
normal, and the straight flight between contacts, all from the frame solver. The collision
response is learned (``response.ContactResponse``): e, the masses and the approach enter the
network as inputs and no formula of eq. 4 is used. A body that nothing can reach within the
frame has no edge, runs no message passing and moves ballistically, exactly.

The embeddings are computed on demand (:class:`LazyContext`): message passing never crosses from
one connected component of the contact graph to another, so each component's embeddings are the
same whether the network sees it alone or with the rest. The first time a contact of a component
fires, its whole component goes through the network; a component where nothing fires (about half
the nodes of a crowded box) costs no message passing.

Training goes through the event loop: the solver is differentiable in what the response
returns, so the loss on the state at the end of the frame reaches every contact's impulse.
Without a gradient (rollouts, evaluation, benches) a batch of small scenes runs the same loop compiled
(``physics/compiled_rounds.py``, numba): one compiled call per round of contacts between two response
calls, the same frames to round-off. ``compiled = False`` on a simulator, or ``COMPILED = False`` here,
asks for the torch loop; without numba it is the only one.
"""
from __future__ import annotations

import torch
from torch import Tensor

from ..physics.frame_solver import Contacts, resolve_frame
from ..physics.neighbours import as_directed, clusters
from .response import ContactResponse
from .network import recording_attention
from .safety import clamp_to_box
from .simulator import LearnedSimulator
from .spec import SimulatorSpec
from .state import State, StepOutput

try:
    from ..physics import compiled_rounds
except ImportError:  # numba missing: the torch loop, with no error
    compiled_rounds = None

COMPILED = compiled_rounds is not None  # False: every simulator's frames through the torch loop


class EventSimulator(LearnedSimulator):
    """:class:`LearnedSimulator`'s graph and network, with the decoder replaced by a contact
    response called inside the frame solver's event loop (see the module docstring)."""

    KINEMATICS = "events"

    def __init__(self, spec: SimulatorSpec | None = None, **changes):
        super().__init__(spec, **changes)
        self.decoder = ContactResponse(self.spec.hidden, self.spec.hidden, self.spec.response,
                                       self.spec.response_friction, self.spec.stick_zone,
                                       self.spec.response_features, self.spec.slip_floor)
        self.compiled = True  # without a gradient, small scenes' rounds compiled (the same frames); False: torch

    @property
    def turns_disks(self) -> bool:
        return self.spec.response == "bounded"

    def forward(self, state: State) -> StepOutput:
        """Predict the frame ``dt`` ahead of ``state``; differentiable w.r.t. the weights.

        preprocess (the frame graph), then the frame solver, whose every contact asks the response,
        which runs the network on the contact's component the first time one needs it."""
        g = self.preprocess(state)
        context = LazyContext(self, g, len(state.pos))
        response = lambda contacts: self.decoder(contacts, context.covering(contacts))
        solve = compiled_rounds.resolve_frame if self._compiled_frame(state) else resolve_frame
        ev = solve(state.pos, state.vel, state.mass, state.radius, state.restitution, state.batch, state.box,
                   self.dt, state.num_scenes, response=response, neighbours=state.neighbours, spin=state.spin,
                   friction=state.friction)
        pos, vel = clamp_to_box(ev.pos, state), ev.vel  # no safety net reads e (DESIGN §4)
        # edge_index: the graph's body-body edges (what message passing ran on, and what the collision
        # loss checks for overlap); pairs: the ones that touched inside the frame
        return StepOutput(pos, vel, ev.vel - state.vel.double(), g.edge_index, int(g.edge_index.shape[1]), ev.pos,
                          ev.pairs, ev.pair_impulse, ev.wall_body, ev.wall_side, ev.wall_impulse, ev.spin, ev.turn)

    def _compiled_frame(self, state: State) -> bool:
        """Run this frame's rounds compiled? Only where no gradient is asked (training keeps the torch
        loop) and the batch is one the compiled rounds handle (small scenes on the CPU)."""
        return (self.compiled and COMPILED and not torch.is_grad_enabled()
                and compiled_rounds.handles(state.pos, state.batch))

    @torch.no_grad()
    def attention_weights(self, state: State) -> tuple[Tensor, list]:
        """As :meth:`LearnedSimulator.attention_weights`, over the whole contact graph of the frame
        (the event loop runs the network on the components that fire only)."""
        g = self.preprocess(state)
        if g.empty:
            return g.active.new_zeros(2, 0), []
        with recording_attention(self.network) as layers:
            LazyContext(self, g, len(state.pos)).of_nodes(torch.ones(len(g.active), dtype=torch.bool))
        return g.active[as_directed(g.local_pairs)], [layer.attention for layer in layers if layer.attention is not None]


BALLISTIC_HIT = 1e-9  # m: a pair frame's gap at t* this small is a contact in straight flight within dt


class LazyContext:
    """Per-body embeddings (N, H) of one frame, run through the network one set of connected
    components of the contact graph ``g`` at a time, when a contact first needs them.

    Bodies with no edge keep zeros (the response's "no context"); ``h`` is None until some
    component has run, so a frame where nothing fires runs no network at all. The first call also
    runs every component holding a pair or wall that touches in straight flight within the frame
    (most of what will fire), so that a frame makes one large network call and few small ones. While
    autograd records, each update is out of place, so contacts resolved earlier in the frame keep their
    history; in inference the table is filled in place.
    """

    def __init__(self, sim: EventSimulator, g, n: int):
        self.sim, self.g, self.n = sim, g, n
        self.h: Tensor | None = None
        self.done = torch.zeros(len(g.active), dtype=torch.bool, device=g.active.device)
        self._component: Tensor | None = None

    def covering(self, c: Contacts) -> Tensor | None:
        """The embeddings, with every component that holds a body of ``c`` computed."""
        if not self.g.pairs.shape[1]:
            return None
        bodies = torch.cat([c.first[c.first >= 0], c.second])
        slot = torch.searchsorted(self.g.active, bodies).clamp_max(len(self.g.active) - 1)
        slot = slot[self.g.active[slot] == bodies]  # bodies outside the graph have no context
        needed = slot[~self.done[slot]]
        if self.h is None:  # the first contacts: also every pair and wall that touches in straight flight
            needed = torch.cat([needed, self.g.local_pairs[0, self.g.frame.gap_star <= BALLISTIC_HIT]])
        if len(needed):
            self.of_nodes(torch.isin(self.component, self.component[needed]))
        return self.h

    @property
    def component(self) -> Tensor:
        """(N',) connected-component label of each graph node (bodies and wall ghosts)."""
        if self._component is None:
            self._component = clusters(len(self.g.active), self.g.local_pairs)
        return self._component

    def of_nodes(self, chosen: Tensor) -> Tensor | None:
        """Run the network on the graph nodes ``chosen`` (N',) bool, whole components only, and
        return the embeddings with theirs filled in."""
        g, chosen = self.g, chosen & ~self.done
        if not g.pairs.shape[1] or not chosen.any():
            return self.h
        nodes = chosen.nonzero().squeeze(1)
        local = torch.full_like(g.active, -1).index_put((nodes,), torch.arange(len(nodes), device=nodes.device))
        keep = chosen[g.local_pairs[0]].nonzero().squeeze(1)  # a pair lies inside one component: one end decides
        edge_rows = torch.cat([keep, keep + g.local_pairs.shape[1]])
        x = self.sim.normaliser.node(g.node_x.index_select(0, nodes))
        ea = self.sim.normaliser.edge(g.edge_x.index_select(0, edge_rows))
        h, _ = self.sim.network(x, as_directed(local[g.local_pairs.index_select(1, keep)]), ea)
        bodies = g.active.index_select(0, nodes)
        real = (bodies < self.n).nonzero().squeeze(1)
        rows, values = bodies.index_select(0, real), h.index_select(0, real)
        if self.h is None:
            self.h = h.new_zeros(self.n, h.shape[1]).index_put_((rows,), values)
        elif torch.is_grad_enabled():  # out of place: earlier contacts keep their autograd history
            self.h = self.h.index_put((rows,), values)
        else:  # inference: no history to keep, so no copy of the (N, H) table per call
            self.h.index_put_((rows,), values)
        self.done |= chosen
        return self.h

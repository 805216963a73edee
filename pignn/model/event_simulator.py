"""The learned PI-GNN with exact kinematics: the network decides every contact of the frame.

One frame (``forward``)::

    graph   = contact graph + wall ghosts      pairs and walls that can touch within dt
    h       = network(features)                once per frame, only on bodies with an edge
    events  = resolve_frame(state, response)   every contact in time order (frame solver)
    J_k     = response(contact k, h)           the network's impulse, at the moment of contact

The kinematics are structure (DESIGN §4): which pair or wall touches next, when, along which
normal, and the straight flight between contacts, all from the frame solver. The collision
response is learned (``response.ContactResponse``): e, the masses and the approach enter the
network as inputs and no formula of eq. 4 is used. A body that nothing can reach within the
frame has no edge, runs no message passing and moves ballistically, exactly.

Training goes through the event loop: the solver is differentiable in what the response
returns, so the loss on the state at the end of the frame reaches every contact's impulse.
"""
from __future__ import annotations

from torch import Tensor

from ..physics.frame_solver import resolve_frame
from ..physics.neighbours import as_directed
from .response import ContactResponse
from .simulator import LearnedSimulator, State, StepOutput, keep_in_box


class EventSimulator(LearnedSimulator):
    """:class:`LearnedSimulator`'s graph and network, with the decoder replaced by a contact
    response called inside the frame solver's event loop (see the module docstring)."""

    def __init__(self, **kwargs):
        kwargs.setdefault("decoder", "impulse")
        super().__init__(**kwargs)
        self.config["kinematics"] = "events"
        self.decoder = ContactResponse(self.config["hidden"], self.config["hidden"])

    def forward(self, state: State) -> StepOutput:
        """Predict the frame ``dt`` ahead of ``state``; differentiable w.r.t. the weights."""
        g = self._graph(state)
        h = self._context(g, len(state.pos))
        response = lambda contacts: self.decoder(contacts, h)
        ev = resolve_frame(state.pos, state.vel, state.mass, state.radius, state.restitution, state.batch,
                           state.box, self.dt, state.num_scenes, response=response)
        pos, vel = keep_in_box(ev.pos, ev.vel, state)
        # edge_index: the graph's body-body edges (what message passing ran on, and what the collision
        # loss checks for overlap); pairs: the ones that touched inside the frame
        return StepOutput(pos, vel, ev.vel - state.vel.double(), g.edge_index, int(g.edge_index.shape[1]), ev.pos,
                          ev.pairs, ev.pair_impulse, ev.wall_body, ev.wall_side, ev.wall_impulse)

    def _context(self, g, n: int) -> Tensor | None:
        """Per-body embeddings (N, H) from the network on this frame's contact graph ``g``; zeros for
        bodies without an edge; None when the frame has no edge at all (no network runs)."""
        if not g.pairs.shape[1]:
            return None
        x, ea = self.normaliser.node(g.node_x), self.normaliser.edge(g.edge_x)
        h, _ = self.network(x, as_directed(g.local_pairs), ea)
        real = g.active < n
        out = h.new_zeros(n, h.shape[1])
        return out.index_put((g.active[real],), h[real])


"""What a learned simulator reads and writes for one frame: a batch of scenes, and its predicted next frame."""
from __future__ import annotations

from dataclasses import dataclass, field

from torch import Tensor

from ..physics.neighbours import NeighbourList


@dataclass
class State:
    """A batch of scenes at one frame. pos, vel (N, 2) float64; mass, radius, restitution (N,)
    float64 (restitution: the scene's e per body); batch (N,) long; box (B, 4) float64 with
    NaN rows for free-space scenes, or None when no scene has a box. ``neighbours``: the frame
    solver's neighbour list a rollout keeps from frame to frame (``physics.neighbours``), or None.
    Rough disks (None when every scene of the batch is smooth): spin ω (N,) rad/s and friction,
    the scene's μ per body (N,)."""

    pos: Tensor
    vel: Tensor
    mass: Tensor
    radius: Tensor
    restitution: Tensor
    batch: Tensor
    box: Tensor | None = None
    neighbours: NeighbourList | None = field(default=None, compare=False, repr=False)
    spin: Tensor | None = None
    friction: Tensor | None = None

    @property
    def num_scenes(self) -> int:
        return len(self.box) if self.box is not None else int(self.batch.max()) + 1 if len(self.batch) else 0

    def to(self, device) -> "State":
        moved = lambda t: None if t is None else t.to(device)
        return State(*(moved(t) for t in (self.pos, self.vel, self.mass, self.radius, self.restitution, self.batch,
                                          self.box)), spin=moved(self.spin), friction=moved(self.friction))


@dataclass
class StepOutput:
    """One predicted frame. pos, vel, dv (N, 2) float64; pos_raw (N, 2): pos before the box
    safety net (use it in losses: the net has no gradient where it clamps);
    edge_index (2, E) body–body edges (builders' layout), num_edges = E;
    pairs (2, P) the undirected body–body pairs and impulse (P, 2) the impulse on pairs[1]
    (−impulse on pairs[0]; None for the node decoder); wall_body, wall_side (K,) the wall
    contacts and wall_impulse (K, 2) the impulse each wall gives its body. Rough disks: spin ω (N,)
    at the end of the frame and turn (N,) the angle turned in it (None for a smooth batch)."""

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
    spin: Tensor | None = None
    turn: Tensor | None = None

    @property
    def num_wall_contacts(self) -> int:
        return len(self.wall_body)

"""The symmetries of a free-space scene: turning it about the origin or mirroring it.

Disks in free space obey the same laws turned and mirrored, so a turned copy of a trajectory is
another trajectory. Training uses that as data (the identifier's windows, the main module's
``loss.augment``) and the identifier averages its network over turns of a window. Walls are
axis-aligned, so a scene in a box only keeps the quarter turns: it is not turned here.
"""
from __future__ import annotations

import math

import torch


def rotation_matrices(angle: torch.Tensor) -> torch.Tensor:
    """(B, 2, 2) rotations by ``angle`` (B,), in its dtype; a column vector x turns to R @ x."""
    c, s = angle.cos(), angle.sin()
    return torch.stack([torch.stack([c, -s], -1), torch.stack([s, c], -1)], -2)


def random_turns(graphs: int, generator: torch.Generator | None = None, device=None,
                 dtype=torch.float32) -> torch.Tensor:
    """(B, 2, 2) rotations by uniform angles, half of them mirrored (a mirrored scene is as physical).

    Drawn on the CPU from ``generator`` (seeded runs repeat) and moved to ``device``."""
    angle = torch.rand(graphs, generator=generator, dtype=torch.float64) * 2 * math.pi
    mirror = torch.where(torch.rand(graphs, generator=generator) < 0.5, -1.0, 1.0).double()
    turn = rotation_matrices(angle)
    turn[:, :, 1] *= mirror[:, None]
    return turn.to(device=device, dtype=dtype)


def turned(vectors: torch.Tensor, turn: torch.Tensor, graph_of_node: torch.Tensor) -> torch.Tensor:
    """``vectors`` (N, ..., 2) of the nodes of a batch, each turned by its graph's ``turn`` (B, 2, 2)."""
    rot = turn.to(vectors.dtype)[graph_of_node]  # (N, 2, 2)
    flat = vectors.reshape(vectors.shape[0], -1, 2)
    return torch.einsum("nij,ntj->nti", rot, flat).reshape(vectors.shape)

"""Feature standardisation fitted on the training split, kept in registered buffers.

The buffers live in ``state_dict`` (and so in every checkpoint): a model loaded
from disk normalises exactly as it did in training.
"""
from __future__ import annotations

import torch
from torch import Tensor, nn

MIN_STD = 1e-8  # a feature constant over the training split is only centred, not divided by ~0


class RunningMoments:
    """Streaming float64 sums for mean and std of (rows, F) tensors."""

    def __init__(self, dim: int):
        self.count = 0
        self.sum = torch.zeros(dim, dtype=torch.float64)
        self.sq = torch.zeros(dim, dtype=torch.float64)

    def add(self, x: Tensor) -> None:
        x = x.detach().double().cpu()
        self.count += len(x)
        self.sum += x.sum(0)
        self.sq += (x * x).sum(0)

    def result(self) -> tuple[Tensor, Tensor]:
        if self.count == 0:
            return torch.zeros_like(self.sum), torch.ones_like(self.sum)
        mean = self.sum / self.count
        std = (self.sq / self.count - mean * mean).clamp_min(0).sqrt()
        return mean, torch.where(std < MIN_STD, torch.ones_like(std), std)


class Normaliser(nn.Module):
    """(x − mean) / std for node and edge features, plus a velocity scale (m/s).

    ``vel_scale`` (RMS body speed of the training split) scales the decoders' outputs
    so that the network predicts O(1) numbers. Before fitting: mean 0, std 1, scale 1.
    """

    def __init__(self, node_dim: int, edge_dim: int):
        super().__init__()
        self.register_buffer("node_mean", torch.zeros(node_dim, dtype=torch.float64))
        self.register_buffer("node_std", torch.ones(node_dim, dtype=torch.float64))
        self.register_buffer("edge_mean", torch.zeros(edge_dim, dtype=torch.float64))
        self.register_buffer("edge_std", torch.ones(edge_dim, dtype=torch.float64))
        self.register_buffer("vel_scale", torch.ones((), dtype=torch.float64))
        self.register_buffer("fitted", torch.zeros((), dtype=torch.bool))

    def node(self, x: Tensor) -> Tensor:
        return ((x - self.node_mean) / self.node_std).float()

    def edge(self, x: Tensor) -> Tensor:
        return ((x - self.edge_mean) / self.edge_std).float()

    @torch.no_grad()
    def set(self, node: RunningMoments, edge: RunningMoments, speed_sq_sum: float, bodies: int) -> None:
        for prefix, moments in (("node", node), ("edge", edge)):
            mean, std = moments.result()
            getattr(self, f"{prefix}_mean").copy_(mean)
            getattr(self, f"{prefix}_std").copy_(std)
        rms = (speed_sq_sum / max(bodies, 1)) ** 0.5
        self.vel_scale.fill_(rms if rms > 0 else 1.0)
        self.fitted.fill_(True)

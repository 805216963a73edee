"""The learned identifier's network: window features in, corrections to the kinematic reading out.

Encode → process (``model.network.EncodeProcess``, plain message passing) → three heads:
per body Δp, Δv at frame H (in units of POS_SCALE, VEL_SCALE) and Δlog m with its log-variance;
per scene Δe with its log-variance, from the mean and max of the body embeddings. It knows no
physics: which reading it corrects, and how, is ``learned.py``'s business.
"""
from __future__ import annotations

import torch
from torch import Tensor, nn
from torch_geometric.utils import scatter

from pignn.model.layers import mlp
from pignn.model.network import EncodeProcess

POS_SCALE = 0.01  # m: the network's Δp unit (the noise it removes is of this size)
VEL_SCALE = 0.1  # m/s: its Δv unit


class IdentifyNet(nn.Module):
    """x (N, F_node), edge_index (2, E), edge_attr (E, F_edge), batch (N,) graph of each node →
    {"state" (N, 4): Δp, Δv scaled; "log_m" (N,), "log_m_var" (N,) log-variance; "e" (B,), "e_var" (B,)}."""

    def __init__(self, node_dim: int, edge_dim: int, hidden: int = 96, layers: int = 3):
        super().__init__()
        self.hidden, self.layers = hidden, layers  # a later pass's checkpoint records its frozen passes' shapes
        self.core = EncodeProcess(node_dim, edge_dim, hidden, layers, attention=False)
        self.state = mlp(hidden, hidden, 4)
        self.mass = mlp(hidden, hidden, 2)
        self.restitution = mlp(2 * hidden, hidden, 2)

    def forward(self, x: Tensor, edge_index: Tensor, edge_attr: Tensor, batch: Tensor, graphs: int) -> dict:
        h, _ = self.core(x, edge_index, edge_attr)
        mass = self.mass(h)
        pooled = torch.cat([scatter(h, batch, 0, dim_size=graphs, reduce="mean"),
                            scatter(h, batch, 0, dim_size=graphs, reduce="max")], dim=-1)
        e = self.restitution(pooled)
        return {"state": self.state(h), "log_m": mass[:, 0], "log_m_var": mass[:, 1],
                "e": e[:, 0], "e_var": e[:, 1]}

"""Message-passing layers. Attention is a switch, not a fork (STYLE §4).

One :class:`ProcessorLayer` = edge update (GNS) + node update, both residual
with LayerNorm. ``attention=True`` swaps the node update's convolution for
PyG's ``TransformerConv`` (multi-head attention with edge features, the
cheapest attention layer measured here, DESIGN §10); ``attention=False`` uses
:class:`PlainConv`, a sum-aggregation MessagePassing of the same width.
Every operation is per node, per edge or a sum/softmax over a node's
neighbours, so the processor is permutation-equivariant.
"""
from __future__ import annotations

import torch
from torch import Tensor, nn
from torch_geometric.nn import MessagePassing, TransformerConv


def mlp(inp: int, hidden: int, out: int, norm: bool = False) -> nn.Sequential:
    """Linear → SiLU → Linear (→ LayerNorm)."""
    layers = [nn.Linear(inp, hidden), nn.SiLU(), nn.Linear(hidden, out)]
    if norm:
        layers.append(nn.LayerNorm(out))
    return nn.Sequential(*layers)


class PlainConv(MessagePassing):
    """m_ij = MLP([h_i, h_j, e_ij]);  out_i = Σ_j m_ij  (j → i along edge_index).

    h (N, H), edge_index (2, E) source→target, e (E, H). Returns (N, H).
    """

    def __init__(self, hidden: int):
        super().__init__(aggr="add")
        self.msg = mlp(3 * hidden, hidden, hidden)

    def forward(self, h: Tensor, edge_index: Tensor, e: Tensor) -> Tensor:
        return self.propagate(edge_index, h=h, e=e)

    def message(self, h_i: Tensor, h_j: Tensor, e: Tensor) -> Tensor:
        return self.msg(torch.cat([h_i, h_j, e], dim=-1))


class ProcessorLayer(nn.Module):
    """e' = e + LN(MLP([e, h_src, h_dst]));  h' = h + LN(MLP([h, conv(h, e')])).

    h (N, H), edge_index (2, E), e (E, H) → (h' (N, H), e' (E, H)).
    """

    def __init__(self, hidden: int, heads: int, attention: bool):
        super().__init__()
        if attention and hidden % heads:
            raise ValueError(f"model.hidden ({hidden}) must be a multiple of model.heads ({heads})")
        self.edge = mlp(3 * hidden, hidden, hidden, norm=True)
        self.conv = (TransformerConv(hidden, hidden // heads, heads=heads, edge_dim=hidden)
                     if attention else PlainConv(hidden))
        self.node = mlp(2 * hidden, hidden, hidden, norm=True)

    def forward(self, h: Tensor, edge_index: Tensor, e: Tensor) -> tuple[Tensor, Tensor]:
        src, dst = edge_index
        e = e + self.edge(torch.cat([e, h[src], h[dst]], dim=-1))
        h = h + self.node(torch.cat([h, self.conv(h, edge_index, e)], dim=-1))
        return h, e

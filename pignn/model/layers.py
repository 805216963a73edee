"""Message-passing layers. Attention is a switch, not a fork (STYLE §4).

One :class:`ProcessorLayer` = edge update (GNS) + node update, both residual
with LayerNorm. ``attention=True`` swaps the node update's convolution for
PyG's ``TransformerConv`` (multi-head attention with edge features, the
cheapest attention layer measured here, DESIGN §10) or, with ``conv="gat"``, ``GATConv`` (the
design card's layer, edge features in its attention); ``attention=False`` (or ``conv="plain"``)
uses :class:`PlainConv`, a sum-aggregation MessagePassing of the same width.
Every operation is per node, per edge or a sum/softmax over a node's
neighbours, so the processor is permutation-equivariant.
"""
from __future__ import annotations

import torch
from torch import Tensor, nn
from torch_geometric.nn import GATConv, MessagePassing, TransformerConv

CONVS = ("transformer", "gat", "plain")


def mlp(inp: int, hidden: int, out: int, norm: bool = False) -> nn.Sequential:
    """Linear → SiLU → Linear (→ LayerNorm)."""
    layers = [nn.Linear(inp, hidden), nn.SiLU(), nn.Linear(hidden, out)]
    if norm:
        layers.append(nn.LayerNorm(out))
    return nn.Sequential(*layers)


class PairMLP(nn.Module):
    """MLP([e, a, b]) for edge rows e (E, H) and node rows a, b gathered per edge.

    The first Linear is split, W [e, a, b] = W_e e + (W_a h)[src] + (W_b h)[dst], so the
    node parts are computed once per node instead of once per edge (the same function,
    ~3× fewer FLOPs on dense graphs).
    """

    def __init__(self, hidden: int, out: int, norm: bool = False):
        super().__init__()
        self.lin_e = nn.Linear(hidden, hidden)
        self.lin_a = nn.Linear(hidden, hidden, bias=False)
        self.lin_b = nn.Linear(hidden, hidden, bias=False)
        tail = [nn.SiLU(), nn.Linear(hidden, out)] + ([nn.LayerNorm(out)] if norm else [])
        self.tail = nn.Sequential(*tail)

    def node_parts(self, h: Tensor) -> tuple[Tensor, Tensor]:
        return self.lin_a(h), self.lin_b(h)

    def forward(self, e: Tensor, a: Tensor, b: Tensor) -> Tensor:
        """e (E, H); a, b (E, H): node_parts already gathered per edge."""
        return self.tail(self.lin_e(e) + a + b)


class PlainConv(MessagePassing):
    """m_ij = MLP([e_ij, h_i, h_j]);  out_i = Σ_j m_ij  (j → i along edge_index).

    h (N, H), edge_index (2, E) source→target, e (E, H). Returns (N, H).
    """

    def __init__(self, hidden: int):
        super().__init__(aggr="add")
        self.msg = PairMLP(hidden, hidden)

    def forward(self, h: Tensor, edge_index: Tensor, e: Tensor) -> Tensor:
        a, b = self.msg.node_parts(h)
        return self.propagate(edge_index, a=a, b=b, e=e)

    def message(self, a_i: Tensor, b_j: Tensor, e: Tensor) -> Tensor:
        return self.msg(e, a_i, b_j)


class ProcessorLayer(nn.Module):
    """e' = e + LN(MLP([e, h_src, h_dst]));  h' = h + LN(MLP([h, conv(h, e')])).

    h (N, H), edge_index (2, E), e (E, H) → (h' (N, H), e' (E, H)).
    """

    def __init__(self, hidden: int, heads: int, attention: bool, conv: str = "transformer"):
        super().__init__()
        if conv not in CONVS:
            raise ValueError(f"model.conv must be one of {', '.join(CONVS)}, got {conv!r}")
        attention = attention and conv != "plain"
        if attention and hidden % heads:
            raise ValueError(f"model.hidden ({hidden}) must be a multiple of model.heads ({heads})")
        self.edge = PairMLP(hidden, hidden, norm=True)
        if not attention:
            self.conv = PlainConv(hidden)
        elif conv == "gat":
            self.conv = GATConv(hidden, hidden // heads, heads=heads, edge_dim=hidden, add_self_loops=False)
        else:
            self.conv = TransformerConv(hidden, hidden // heads, heads=heads, edge_dim=hidden)
        self.node = mlp(2 * hidden, hidden, hidden, norm=True)
        self.record_attention = False  # set to keep the last attention weights (for figures)
        self.attention: Tensor | None = None  # (E, heads) after a forward with record_attention

    def forward(self, h: Tensor, edge_index: Tensor, e: Tensor) -> tuple[Tensor, Tensor]:
        src, dst = edge_index
        a, b = self.edge.node_parts(h)
        e = e + self.edge(e, a.index_select(0, src), b.index_select(0, dst))  # ~3× a[src] on the CPU
        if self.record_attention and isinstance(self.conv, (TransformerConv, GATConv)):
            msg, (_, alpha) = self.conv(h, edge_index, e, return_attention_weights=True)
            self.attention = alpha.detach()
        else:
            msg = self.conv(h, edge_index, e)
        h = h + self.node(torch.cat([h, msg], dim=-1))
        return h, e

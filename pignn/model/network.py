"""Encode → process → (embeddings). Knows no physics: features in, embeddings out."""
from __future__ import annotations

from contextlib import contextmanager

from torch import Tensor, nn

from .layers import ProcessorLayer, mlp


class EncodeProcess(nn.Module):
    """Node/edge encoder MLPs, then ``layers`` :class:`ProcessorLayer` of width ``hidden``.

    x (N, F_node), edge_attr (E, F_edge) float32, edge_index (2, E) →
    h (N, H), e (E, H).
    """

    def __init__(self, node_dim: int, edge_dim: int, hidden: int = 128, layers: int = 3,
                 heads: int = 8, attention: bool = True, conv: str = "transformer"):
        super().__init__()
        self.node_enc = mlp(node_dim, hidden, hidden, norm=True)
        self.edge_enc = mlp(edge_dim, hidden, hidden, norm=True)
        self.layers = nn.ModuleList(ProcessorLayer(hidden, heads, attention, conv) for _ in range(layers))

    def forward(self, x: Tensor, edge_index: Tensor, edge_attr: Tensor) -> tuple[Tensor, Tensor]:
        h, e = self.node_enc(x), self.edge_enc(edge_attr)
        for layer in self.layers:
            h, e = layer(h, edge_index, e)
        return h, e


@contextmanager
def recording_attention(network: EncodeProcess):
    """Inside the block every processor layer keeps its last attention weights (``layer.attention``)."""
    for layer in network.layers:
        layer.record_attention = True
    try:
        yield [layer for layer in network.layers]
    finally:
        for layer in network.layers:
            layer.record_attention = False

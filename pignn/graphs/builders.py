"""Graph builders: ``full``, ``radius`` and ``contact`` edges, batched over scenes.

Every builder returns a directed ``edge_index (2, E)`` holding both directions
of each undirected pair, in one fixed layout::

    edge_index = [pairs, pairs.flip(0)]      # edge k and edge k + E/2 are reverses

with ``pairs (2, E/2)`` sorted by (i, j) and i < j. The decoders rely on that
layout to find an edge's reverse without a search. No edge ever joins two
scenes (``batch (N,)`` gives the scene of each body).

Candidate pairs come from one of two searches, chosen by size:
- dense: every pair inside each scene, vectorised in torch — the fastest for
  many small scenes (the training regime: 2–5 bodies) and it runs on a GPU;
- k-d tree: SciPy's cKDTree over all bodies at once, each scene shifted along x
  by a spacing larger than the search radius so that no scene can reach another;
  used when a scene is large (> ``DENSE_MAX_BODIES``) so nothing is N×N.
Either search is followed by the exact float64 test of the builder.
"""
from __future__ import annotations

import numpy as np
import torch
from torch import Tensor

DENSE_MAX_BODIES = 48  # bodies per scene up to which the dense all-pairs search is used
DENSE_MAX_PAIRS = 4_000_000  # and at most this many candidate pairs in the batch
REACH_SLACK = 1e-9  # m; widens the k-d tree search so round-off never drops a pair

KINDS = ("full", "radius", "contact")


def as_directed(pairs: Tensor) -> Tensor:
    """(2, P) undirected pairs → (2, 2P) directed edges in the layout above."""
    return torch.cat([pairs, pairs.flip(0)], dim=1)


def _canonical(i: Tensor, j: Tensor, n: int) -> Tensor:
    """Pairs with i < j, sorted by (i, j), as a (2, P) long tensor."""
    a, b = torch.minimum(i, j), torch.maximum(i, j)
    order = torch.argsort(a * n + b)
    return torch.stack([a[order], b[order]])


def all_pairs(batch: Tensor) -> Tensor:
    """Every unordered pair of bodies inside each scene: (2, P), i < j.

    Vectorised with ``repeat_interleave``: body i of a scene is paired with the
    bodies after it in the same scene (bodies are first sorted by scene).
    """
    n = len(batch)
    device = batch.device
    if n < 2:
        return torch.zeros(2, 0, dtype=torch.long, device=device)
    perm = torch.argsort(batch, stable=True)
    sb = batch[perm]
    counts = torch.bincount(sb)
    ends = torch.cumsum(counts, 0)[sb]  # one past the last body of my scene (sorted order)
    idx = torch.arange(n, device=device)
    k = ends - 1 - idx  # partners after me in my scene
    total = int(k.sum())
    src = torch.repeat_interleave(idx, k)
    start = torch.cumsum(k, 0) - k
    dst = src + 1 + (torch.arange(total, device=device) - torch.repeat_interleave(start, k))
    return _canonical(perm[src], perm[dst], n)


def _kdtree_pairs(pos: Tensor, batch: Tensor, reach: float) -> Tensor:
    """Unordered pairs within ``reach`` (same scene only), from one k-d tree; (2, P)."""
    from scipy.spatial import cKDTree

    p = pos.detach().cpu().double().numpy()
    b = batch.cpu().numpy()
    nb = int(b.max()) + 1
    lo = np.full((nb, 2), np.inf)
    hi = np.full((nb, 2), -np.inf)
    np.minimum.at(lo, b, p)
    np.maximum.at(hi, b, p)
    spacing = float((hi[:, 0] - lo[:, 0]).max()) + 2.0 * reach + 1.0
    shifted = p - lo[b]
    shifted[:, 0] += b * spacing
    pairs = cKDTree(shifted).query_pairs(reach + REACH_SLACK * (1.0 + reach), output_type="ndarray")
    if len(pairs):
        pairs = pairs[b[pairs[:, 0]] == b[pairs[:, 1]]]
    pairs = torch.as_tensor(pairs.reshape(-1, 2).T.copy(), dtype=torch.long, device=pos.device)
    return _canonical(pairs[0], pairs[1], len(pos))


def candidate_pairs(pos: Tensor, batch: Tensor, reach: float | None) -> Tensor:
    """Pairs that may lie within ``reach`` (a superset); ``None`` means every pair."""
    if len(pos) < 2:
        return torch.zeros(2, 0, dtype=torch.long, device=pos.device)
    counts = torch.bincount(batch)
    if reach is None or (int(counts.max()) <= DENSE_MAX_BODIES
                         and int((counts * (counts - 1) // 2).sum()) <= DENSE_MAX_PAIRS):
        return all_pairs(batch)
    return _kdtree_pairs(pos, batch, reach)


def full_graph(batch: Tensor) -> Tensor:
    """All ordered pairs within each scene (the paper's graph): (2, Σ n_b (n_b − 1))."""
    return as_directed(all_pairs(batch))


def radius_graph(pos: Tensor, batch: Tensor, cutoff: float) -> Tensor:
    """Pairs whose centres are closer than ``cutoff`` (m): (2, E)."""
    pairs = candidate_pairs(pos, batch, cutoff)
    d = (pos[pairs[1]] - pos[pairs[0]]).double().norm(dim=1)
    return as_directed(pairs[:, d < cutoff])


def closest_approach(dp: Tensor, dv: Tensor, dt: float) -> tuple[Tensor, Tensor]:
    """min over t in [0, dt] of |dp + dv t|, and the t that attains it; each (P,)."""
    dv2 = (dv * dv).sum(-1)
    t = torch.where(dv2 > 0, -(dp * dv).sum(-1) / dv2.clamp_min(1e-300), torch.zeros_like(dv2))
    t = t.clamp(0.0, dt)
    return (dp + dv * t[:, None]).norm(dim=-1), t


def contact_graph(pos: Tensor, vel: Tensor, radius: Tensor, batch: Tensor, dt: float,
                  margin: float) -> Tensor:
    """Pairs that can touch within the next ``dt`` along current velocities: (2, E).

    Swept-disk test: min over t in [0, dt] of |dp + dv t| <= r_i + r_j + margin.
    A body with nothing within reach has no edge.
    """
    if len(pos) < 2:
        return torch.zeros(2, 0, dtype=torch.long, device=pos.device)
    # |dp| <= min_t |dp + dv t| + |dv| dt and |dv| <= 2 max|v|: a safe k-d tree radius
    reach = float(2 * radius.max() + margin + 2 * vel.double().norm(dim=1).max() * dt)
    pairs = candidate_pairs(pos, batch, reach)
    i, j = pairs
    dmin, _ = closest_approach((pos[j] - pos[i]).double(), (vel[j] - vel[i]).double(), dt)
    keep = dmin <= (radius[i] + radius[j]).double() + margin
    return as_directed(pairs[:, keep])


def wall_contacts(pos: Tensor, vel: Tensor, radius: Tensor, batch: Tensor, box: Tensor | None,
                  dt: float, margin: float) -> tuple[Tensor, Tensor]:
    """Bodies that can reach a wall of their scene's box within ``dt`` (+ ``margin``).

    box (B, 4) (xmin, ymin, xmax, ymax), NaN rows for free space. Returns
    ``body (K,)`` and ``side (K,)`` in 0..3 = xmin, ymin, xmax, ymax, sorted by (body, side).
    The test: gap to the wall minus the approach speed times dt <= margin.
    """
    empty = torch.zeros(0, dtype=torch.long, device=pos.device)
    if box is None or len(pos) == 0:
        return empty, empty
    bb = box[batch].double()  # (N, 4)
    p, v, r = pos.double(), vel.double(), radius.double()[:, None]
    gap = torch.cat([p - bb[:, :2] - r, bb[:, 2:] - p - r], dim=1)  # (N, 4)
    toward = torch.cat([-v, v], dim=1).clamp_min(0.0)  # speed toward each wall
    reach = (gap - toward * dt) <= margin  # NaN (free space) compares False
    body, side = reach.nonzero(as_tuple=True)
    return body, side


def build_graph(kind: str, pos: Tensor, vel: Tensor, radius: Tensor, batch: Tensor, dt: float,
                cutoff: float = 2.0, margin: float = 0.1) -> Tensor:
    """Dispatch on ``kind`` in ``KINDS``; all tensors (N, ...) of one batch of scenes."""
    if kind == "full":
        return full_graph(batch)
    if kind == "radius":
        return radius_graph(pos, batch, cutoff)
    if kind == "contact":
        return contact_graph(pos, vel, radius, batch, dt, margin)
    raise ValueError(f"graph.kind must be one of {', '.join(KINDS)}, got {kind!r}")

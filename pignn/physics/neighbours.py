"""Neighbour search over a batch of scenes, in torch: which pairs of bodies may be close.

Shared by the graph builders (``graphs/``) and the frame solver (``physics/frame_solver.py``),
so it lives in the physics room, which imports nothing of ours.

Candidate pairs come from one of two searches, chosen by size:
- dense: every pair inside each scene, vectorised in torch — the fastest for
  many small scenes (the training regime: 2–5 bodies) and it runs on a GPU;
- k-d tree: SciPy's cKDTree over all bodies at once, each scene shifted along x
  by a spacing larger than the search radius so that no scene can reach another;
  used when a scene is large (> ``DENSE_MAX_BODIES``) so nothing is N×N.
Pairs are returned as (2, P) long tensors with i < j, sorted by (i, j); no pair
ever joins two scenes (``batch (N,)`` gives the scene of each body).
"""
from __future__ import annotations

import math

import numpy as np
import torch
from torch import Tensor

DENSE_MAX_BODIES = 48  # bodies per scene up to which the dense all-pairs search is used
DENSE_MAX_PAIRS = 4_000_000  # and at most this many candidate pairs in the batch
FEW_LINKS = 128  # pairs up to which :func:`clusters` walks them in Python instead of calling SciPy
REACH_SLACK = 1e-9  # m; widens the k-d tree search so round-off never drops a pair
LIST_PAIRS = 8.0  # listed pairs a body past which a NeighbourList's skin shrinks (pairs grow as reach²)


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
    ordered = bool((batch[1:] >= batch[:-1]).all())  # the usual case: bodies stacked scene by scene
    perm = torch.arange(n, device=device) if ordered else torch.argsort(batch, stable=True)
    sb = batch[perm]
    counts = torch.bincount(sb)
    ends = torch.cumsum(counts, 0)[sb]  # one past the last body of my scene (sorted order)
    idx = torch.arange(n, device=device)
    k = ends - 1 - idx  # partners after me in my scene
    total = int(k.sum())
    src = torch.repeat_interleave(idx, k)
    start = torch.cumsum(k, 0) - k
    dst = src + 1 + (torch.arange(total, device=device) - torch.repeat_interleave(start, k))
    if ordered:  # src ascending, dst ascending within each src: already canonical, no sort needed
        return torch.stack([src, dst])
    return _canonical(perm[src], perm[dst], n)


class BodyTree:
    """SciPy's cKDTree over a batch's bodies at one instant, each scene shifted along x by a spacing
    larger than ``reach`` so that scenes sit apart; pairs are still checked to share a scene, so a
    later, longer query stays correct (only slower)."""

    def __init__(self, pos: Tensor, batch: Tensor, reach: float):
        from scipy.spatial import cKDTree

        p = pos.detach().cpu().double().numpy()
        self.scene, self.device, self.n = batch.cpu().numpy(), pos.device, len(p)
        nb = int(self.scene.max()) + 1
        self.one_scene = bool((self.scene == self.scene[0]).all())
        if self.one_scene:  # one big scene: its bounds without ufunc.at (~0.3 ms at 1,000 bodies)
            lo, hi = p.min(0, keepdims=True), p.max(0, keepdims=True)
            self.scene = np.zeros(len(p), dtype=np.int64)
        else:
            lo = np.full((nb, 2), np.inf)
            hi = np.full((nb, 2), -np.inf)
            np.minimum.at(lo, self.scene, p)
            np.maximum.at(hi, self.scene, p)
        spacing = float((hi[:, 0] - lo[:, 0]).max()) + 2.0 * reach + 1.0
        self.offset = -lo[self.scene]
        self.offset[:, 0] += self.scene * spacing
        self.tree = cKDTree(p + self.offset)

    def pairs(self, reach: float, ordered: bool = True) -> Tensor:
        """Unordered pairs within ``reach`` (same scene only); (2, P), i < j, sorted (``ordered=False``:
        in the tree's order, for a caller that filters them first and sorts what is left)."""
        pairs = self.tree.query_pairs(reach + REACH_SLACK * (1.0 + reach), output_type="ndarray").reshape(-1, 2)
        return self._pairs(pairs[:, 0], pairs[:, 1], ordered)

    def partners(self, bodies: Tensor, points: Tensor, reach: Tensor) -> Tensor:
        """Pairs (2, P), i < j, sorted, of each of ``bodies`` (K,) with every body of its scene whose
        position at the tree's instant lies within ``reach`` (K,) m of ``points`` (K, 2)."""
        k = bodies.cpu().numpy()
        r = reach.detach().cpu().numpy()
        found = self.tree.query_ball_point(points.detach().cpu().double().numpy() + self.offset[k],
                                           r + REACH_SLACK * (1.0 + r))
        counts = np.array([len(f) for f in found], dtype=np.int64)
        j = np.concatenate([np.asarray(f, dtype=np.int64) for f in found]) if counts.sum() else np.zeros(0, np.int64)
        i = np.repeat(k, counts)
        keep = i != j
        key = np.unique(np.minimum(i, j)[keep] * self.n + np.maximum(i, j)[keep])
        return self._pairs(key // self.n, key % self.n)

    def _pairs(self, i, j, ordered: bool = True) -> Tensor:
        if not self.one_scene:  # drop the pairs across scenes
            keep = self.scene[i] == self.scene[j]
            i, j = i[keep], j[keep]
        i = torch.as_tensor(np.ascontiguousarray(i), dtype=torch.long, device=self.device)
        j = torch.as_tensor(np.ascontiguousarray(j), dtype=torch.long, device=self.device)
        return _canonical(i, j, self.n) if ordered else torch.stack([i, j])  # query_pairs gives i < j


class NeighbourList:
    """A big scene's candidate pairs kept from frame to frame (a Verlet list): the k-d tree's pairs
    within a frame's reach plus a skin, queried again only when some body has drifted so far from
    where the tree saw it that a pair left out could have come within the reach asked for.

    A pair within ``reach`` now was within ``reach + 2 D`` when the tree was built, D the largest
    drift of any body since; so the listed pairs (within R then) hold every such pair while
    ``reach + 2 D <= R``. The solver filters them by each pair's own budget, so what it sees is
    the same set, sorted the same, as from a tree built this frame: bit-identical results.

    Where the last list held more than ``LIST_PAIRS`` pairs a body (a crowded scene), the skin
    shrinks so that the next one holds about that many: filtering a long list every frame costs
    more there than the tree it saves (measured on the scale bench's crowded boxes)."""

    def __init__(self):
        self.tree: BodyTree | None = None
        self.listed = self.origin = self.batch = None
        self.reach = 0.0

    def pairs(self, pos: Tensor, batch: Tensor, reach: float, skin: float) -> tuple[Tensor, float]:
        """Pairs (2, P), i < j, in no order, a superset of those within ``reach`` at ``pos``, and the
        drift D (m) of the tree the list came from (what a query of that tree must add to its reach)."""
        if self.tree is not None and len(pos) == len(self.origin) and torch.equal(batch, self.batch):
            drift = float(safe_norm(pos.detach() - self.origin).max()) if len(pos) else 0.0
            if reach + 2.0 * drift <= self.reach:
                return self.listed, drift
        if self.tree is not None and len(self.listed[0]) > LIST_PAIRS * len(pos):  # crowded: a smaller skin
            skin = min(skin, max(0.0, self.reach * math.sqrt(LIST_PAIRS * len(pos) / len(self.listed[0])) - reach))
        self.reach, self.origin, self.batch = reach + skin, pos.detach().clone(), batch
        self.tree = BodyTree(pos, batch, self.reach)
        self.listed = self.tree.pairs(self.reach, ordered=False)
        return self.listed, 0.0


def _kdtree_pairs(pos: Tensor, batch: Tensor, reach: float) -> Tensor:
    """Unordered pairs within ``reach`` (same scene only), from one k-d tree; (2, P)."""
    return BodyTree(pos, batch, reach).pairs(reach)


def candidate_pairs(pos: Tensor, batch: Tensor, reach: float | None) -> Tensor:
    """Pairs that may lie within ``reach`` (a superset); ``None`` means every pair."""
    if len(pos) < 2:
        return torch.zeros(2, 0, dtype=torch.long, device=pos.device)
    counts = torch.bincount(batch)
    if reach is None or (int(counts.max()) <= DENSE_MAX_BODIES
                         and int((counts * (counts - 1) // 2).sum()) <= DENSE_MAX_PAIRS):
        return all_pairs(batch)
    return _kdtree_pairs(pos, batch, reach)


def dot(a: Tensor, b: Tensor) -> Tensor:
    """Σ a b over the last axis. For 2-vectors it is written out: torch's reduction over an axis
    of length 2 costs about 4× two products and an add, which give the same value, bit for bit."""
    if a.shape[-1] == 2 and b.shape[-1] == 2:  # unbind: one call for both components
        a0, a1 = a.unbind(-1)
        b0, b1 = (a0, a1) if b is a else b.unbind(-1)
        return a0 * b0 + a1 * b1
    return (a * b).sum(-1)


def safe_norm(x: Tensor) -> Tensor:
    """|x| over the last axis, with a zero (not NaN) gradient at x = 0 (under ``torch.inference_mode``,
    where no gradient can be asked, the plain root: the same values)."""
    sq = dot(x, x)
    if torch.is_inference_mode_enabled():
        return sq.sqrt()
    pos = sq > 0
    return torch.where(pos, torch.where(pos, sq, torch.ones_like(sq)).sqrt(), torch.zeros_like(sq))


def clusters(n: int, pairs: Tensor) -> Tensor:
    """Connected components of the graph of ``n`` bodies and ``pairs`` (2, P): label (n,) long, equal
    for two bodies exactly when a chain of pairs joins them.

    On the CPU, SciPy's ``connected_components`` (one C call); elsewhere min-label propagation
    with pointer jumping in torch (a few large kernels per pass, no copy to the host): each label
    names a body of the same component with an index no larger, so ``label[label]`` is one too;
    at the fixed point every pair has one label.
    """
    if pairs.device.type == "cpu" and pairs.shape[1] <= FEW_LINKS:
        return _clusters_few(n, pairs)
    if pairs.device.type == "cpu":
        from scipy.sparse import csr_matrix
        from scipy.sparse.csgraph import connected_components

        # built as CSR with float64 weights and int32 indices, which connected_components takes as
        # they are (a COO matrix is converted and checked first: ~3× the time at ~500 pairs);
        # components are numbered in order of their lowest body, whatever the order of the pairs
        i, j = pairs.numpy()
        indptr = np.zeros(n + 1, dtype=np.int32)
        np.cumsum(np.bincount(i, minlength=n), out=indptr[1:])
        columns = j[np.argsort(i, kind="stable")].astype(np.int32)
        graph = csr_matrix((np.ones(len(i)), columns, indptr), shape=(n, n))
        return torch.from_numpy(connected_components(graph, directed=False)[1].astype(np.int64))
    return _clusters_torch(n, pairs)


def _clusters_few(n: int, pairs: Tensor) -> Tensor:
    """:func:`clusters` for a few pairs (a sparse scene's window): union–find over the pairs in
    Python, each component labelled by its lowest body; a body in no pair keeps its own index.
    Building a sparse matrix for SciPy costs more than the whole walk at these sizes."""
    parent: dict[int, int] = {}

    def root(x: int) -> int:
        while parent.get(x, x) != x:
            parent[x] = x = parent.get(parent[x], parent[x])  # path halving
        return x

    for a, b in zip(*pairs.tolist()):
        ra, rb = root(a), root(b)
        if ra != rb:
            parent[max(ra, rb)] = min(ra, rb)
    label = torch.arange(n, device=pairs.device)
    if parent:
        bodies = list(parent)
        label[torch.tensor(bodies)] = torch.tensor([root(k) for k in bodies])
    return label


def _clusters_torch(n: int, pairs: Tensor) -> Tensor:
    """:func:`clusters` in torch, on the pairs' device: each label the smallest body of its component."""
    label = torch.arange(n, device=pairs.device)
    i, j = pairs
    while True:
        low = torch.minimum(label[i], label[j])
        new = label.scatter_reduce(0, i, low, "amin").scatter_reduce(0, j, low, "amin")
        new = new[new]
        if torch.equal(new, label):
            return label
        label = new

"""Graph builders: ``full``, ``radius`` and ``contact`` edges, batched over scenes.

Every builder returns a directed ``edge_index (2, E)`` holding both directions
of each undirected pair, in one fixed layout::

    edge_index = [pairs, pairs.flip(0)]      # edge k and edge k + E/2 are reverses

with ``pairs (2, E/2)`` sorted by (i, j) and i < j. The decoders rely on that
layout to find an edge's reverse without a search. No edge ever joins two
scenes (``batch (N,)`` gives the scene of each body).

Candidate pairs come from physics/neighbours.py (dense all-pairs or one k-d tree, by size).
Either search is followed by the exact float64 test of the builder, the contact kernel's swept
tests (physics/contact_kernel.py), which the training windows use too.

Measured on sampler scenes along exact trajectories (2–5 bodies, free space): the
full graph has 2.9 directed edges per body-frame, the contact graph ~0.04. The
swept test misses 0.25–0.7 % of the bodies whose velocity changes in a frame (hit
by a body that was itself hit earlier in that frame); the optional chain pass of
:func:`contact_graph` finds them all at ~1.6–1.9× the edges, but cost one-step
accuracy in a short training comparison, so it is off by default.
"""
from __future__ import annotations

import torch
from torch import Tensor

from ..physics.contact_kernel import pairs_can_touch, walls_can_touch
from ..physics.neighbours import all_pairs, as_directed, candidate_pairs, safe_norm

__all__ = ["KINDS", "all_pairs", "as_directed", "candidate_pairs", "safe_norm", "build_graph",
           "contact_graph", "full_graph", "radius_graph", "wall_contacts", "pair_speed"]

KINDS = ("full", "radius", "contact")


def full_graph(batch: Tensor) -> Tensor:
    """All ordered pairs within each scene (the paper's graph): (2, Σ n_b (n_b − 1))."""
    return as_directed(all_pairs(batch))


def radius_graph(pos: Tensor, batch: Tensor, cutoff: float) -> Tensor:
    """Pairs whose centres are closer than ``cutoff`` (m): (2, E)."""
    pairs = candidate_pairs(pos, batch, cutoff)
    d = safe_norm((pos[pairs[1]] - pos[pairs[0]]).double())
    return as_directed(pairs[:, d < cutoff])


def contact_graph(pos: Tensor, vel: Tensor, radius: Tensor, batch: Tensor, dt: float,
                  margin: float, chain: bool = False, extra_kick: Tensor | None = None) -> Tensor:
    """Pairs that can touch within the next ``dt``: (2, E).

    Swept-disk test along current velocities: min over t in [0, dt] of |dp + dv t|
    <= r_i + r_j + margin. With ``chain``, a second pass adds the pairs a body can reach
    after being hit earlier in the same frame (one level of chain collisions): one hit
    changes v_i by at most (1 + e) m_k/(m_i + m_k) |dv| <= 2|dv|, so a body hit in the
    first pass moves at most at u_i = |v_i| + kick_i, kick_i = 2 max|dv| over its edges
    (+ ``extra_kick (N,)``, e.g. 2|v_i| for a body that can hit a wall), and the pair
    (i, j) is kept if either body has a kick and |dp| <= R + margin + (u_i + u_j) dt.
    A body with nothing within reach has no edge.
    """
    if len(pos) < 2:
        return torch.zeros(2, 0, dtype=torch.long, device=pos.device)
    p, v, r = pos.double(), vel.double(), radius.double()
    vmax = float(safe_norm(v).max())
    # |dp| <= min_t |dp + dv t| + |dv| dt, |dv| <= 2 max|v|, u <= 7 max|v|: a safe search radius
    reach = float(2 * r.max() + margin + (14 if chain else 2) * vmax * dt)
    pairs = candidate_pairs(pos, batch, reach)
    i, j = pairs
    row_i, row_j = lambda x: x.index_select(0, i), lambda x: x.index_select(0, j)  # ~3× x[i] on the CPU
    dp, sigma = row_j(p) - row_i(p), row_i(r) + row_j(r)
    keep = pairs_can_touch(dp, row_j(v) - row_i(v), sigma, dt, margin)
    if chain:
        kick = 2 * pair_speed(pairs[:, keep], v)
        if extra_kick is not None:
            kick = kick + extra_kick.to(kick)
        u = safe_norm(v) + kick
        second = ((row_i(kick) > 0) | (row_j(kick) > 0)) & ~keep
        reached = safe_norm(dp) <= sigma + margin + (row_i(u) + row_j(u)) * dt
        keep = keep | (second & reached)
    return as_directed(pairs[:, keep])


def pair_speed(pairs: Tensor, vel: Tensor) -> Tensor:
    """Per body, the largest relative speed |v_j − v_i| over its pairs (0 without one); (N,)."""
    i, j = pairs
    speed = safe_norm((vel.index_select(0, j) - vel.index_select(0, i)).double())
    out = torch.zeros(len(vel), dtype=torch.float64, device=vel.device)
    return out.scatter_reduce(0, i, speed, "amax").scatter_reduce(0, j, speed, "amax")


def wall_contacts(pos: Tensor, vel: Tensor, radius: Tensor, batch: Tensor, box: Tensor | None,
                  dt: float, margin: float, extra_speed: Tensor | None = None) -> tuple[Tensor, Tensor]:
    """Bodies that can reach a wall of their scene's box within ``dt`` (+ ``margin``).

    box (B, 4) (xmin, ymin, xmax, ymax), NaN rows for free space. Returns
    ``body (K,)`` and ``side (K,)`` in 0..3 = xmin, ymin, xmax, ymax, sorted by (body, side).
    The test is the kernel's :func:`walls_can_touch`; ``extra_speed (N,)`` adds to the approach
    speed (a body that a pair can kick this frame: see contact_graph).
    """
    empty = torch.zeros(0, dtype=torch.long, device=pos.device)
    if box is None or len(pos) == 0:
        return empty, empty
    reach = walls_can_touch(pos.double(), vel.double(), radius.double(), box[batch].double(), dt, margin,
                            extra_speed)
    body, side = reach.nonzero(as_tuple=True)
    return body, side


def build_graph(kind: str, pos: Tensor, vel: Tensor, radius: Tensor, batch: Tensor, dt: float,
                cutoff: float = 2.0, margin: float = 0.1, chain: bool = False) -> Tensor:
    """Dispatch on ``kind`` in ``KINDS``; all tensors (N, ...) of one batch of scenes."""
    if kind == "full":
        return full_graph(batch)
    if kind == "radius":
        return radius_graph(pos, batch, cutoff)
    if kind == "contact":
        return contact_graph(pos, vel, radius, batch, dt, margin, chain)
    raise ValueError(f"graph.kind must be one of {', '.join(KINDS)}, got {kind!r}")

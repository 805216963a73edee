"""Graph builders against float64 brute force, on random batched scenes."""
import numpy as np
import pytest
import torch

from pignn.physics import neighbours
from pignn.graphs.builders import (build_graph, contact_graph, full_graph, radius_graph,
                                   wall_contacts)

DT, MARGIN = 0.1, 0.1


def random_batch(seed, sizes=(1, 2, 3, 5, 8, 4), spread=4.0):
    """Random (possibly overlapping) disks: builders must not care."""
    g = torch.Generator().manual_seed(seed)
    n = sum(sizes)
    pos = (torch.rand(n, 2, generator=g, dtype=torch.float64) - 0.5) * 2 * spread
    vel = (torch.rand(n, 2, generator=g, dtype=torch.float64) - 0.5) * 6
    rad = 0.2 + 0.8 * torch.rand(n, generator=g, dtype=torch.float64)
    batch = torch.repeat_interleave(torch.arange(len(sizes)), torch.tensor(sizes))
    perm = torch.randperm(n, generator=g)  # bodies need not be sorted by scene
    return pos[perm], vel[perm], rad[perm], batch[perm]


def edge_set(ei):
    return set(map(tuple, ei.T.tolist()))


def brute(pos, vel, rad, batch, keep):
    """Every ordered same-scene pair (i, j), i != j, for which keep(i, j) holds."""
    p, v, r, b = (t.numpy() for t in (pos, vel, rad, batch))
    return {(i, j) for i in range(len(p)) for j in range(len(p))
            if i != j and b[i] == b[j] and keep(p, v, r, i, j)}


def swept_min(dp, dv, dt):
    """min over t in [0, dt] of |dp + dv t|: the endpoints and the vertex, independently."""
    cands = [np.linalg.norm(dp), np.linalg.norm(dp + dv * dt)]
    if dv @ dv > 0:
        tv = -(dp @ dv) / (dv @ dv)
        if 0 <= tv <= dt:
            cands.append(np.linalg.norm(dp + dv * tv))
    return min(cands)


def check_layout(ei):
    half = ei.shape[1] // 2
    assert ei.shape[1] % 2 == 0
    assert torch.equal(ei[:, half:], ei[:, :half].flip(0))  # edge k and k + E/2 are reverses
    assert bool((ei[0, :half] < ei[1, :half]).all())
    assert len(edge_set(ei)) == ei.shape[1]  # no duplicates


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_full_graph_is_all_same_scene_pairs(seed):
    pos, vel, rad, batch = random_batch(seed)
    ei = full_graph(batch)
    check_layout(ei)
    assert edge_set(ei) == brute(pos, vel, rad, batch, lambda p, v, r, i, j: True)


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("dense", [True, False])
def test_radius_graph_matches_brute_force(seed, dense, monkeypatch):
    if not dense:
        monkeypatch.setattr(neighbours, "DENSE_MAX_BODIES", 0)  # force the k-d tree path
    pos, vel, rad, batch = random_batch(seed)
    ei = radius_graph(pos, batch, 2.0)
    check_layout(ei)
    assert edge_set(ei) == brute(pos, vel, rad, batch,
                                 lambda p, v, r, i, j: np.linalg.norm(p[i] - p[j]) < 2.0)


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
@pytest.mark.parametrize("dense", [True, False])
def test_contact_graph_matches_swept_disk_brute_force(seed, dense, monkeypatch):
    if not dense:
        monkeypatch.setattr(neighbours, "DENSE_MAX_BODIES", 0)
    pos, vel, rad, batch = random_batch(seed, spread=6.0)
    ei = contact_graph(pos, vel, rad, batch, DT, MARGIN, chain=False)
    check_layout(ei)
    want = brute(pos, vel, rad, batch, lambda p, v, r, i, j:
                 swept_min(p[j] - p[i], v[j] - v[i], DT) <= r[i] + r[j] + MARGIN)
    assert edge_set(ei) == want
    assert len(want) > 0  # the test means something


def test_contact_graph_large_scenes_use_the_tree_and_agree():
    pos, vel, rad, batch = random_batch(7, sizes=(150, 120), spread=12.0)
    assert max(torch.bincount(batch)) > neighbours.DENSE_MAX_BODIES
    ei = contact_graph(pos, vel, rad, batch, DT, MARGIN, chain=False)
    want = brute(pos, vel, rad, batch, lambda p, v, r, i, j:
                 swept_min(p[j] - p[i], v[j] - v[i], DT) <= r[i] + r[j] + MARGIN)
    assert edge_set(ei) == want


def chain_brute(pos, vel, rad, batch, extra=None):
    """The two-pass rule of contact_graph(chain=True), pair by pair in float64."""
    first = brute(pos, vel, rad, batch, lambda p, v, r, i, j:
                  swept_min(p[j] - p[i], v[j] - v[i], DT) <= r[i] + r[j] + MARGIN)
    v = vel.numpy()
    kick = np.zeros(len(v)) if extra is None else extra.numpy().copy()
    for i, j in first:
        kick[i] = max(kick[i], 2 * np.linalg.norm(v[j] - v[i]) + (0 if extra is None else extra[i].item()))
    u = np.linalg.norm(v, axis=1) + kick
    return first | brute(pos, vel, rad, batch, lambda p, v_, r, i, j: (kick[i] > 0 or kick[j] > 0)
                         and np.linalg.norm(p[j] - p[i]) <= r[i] + r[j] + MARGIN + (u[i] + u[j]) * DT)


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("dense", [True, False])
def test_contact_graph_chain_pass_matches_brute_force(seed, dense, monkeypatch):
    if not dense:
        monkeypatch.setattr(neighbours, "DENSE_MAX_BODIES", 0)
    pos, vel, rad, batch = random_batch(seed, spread=6.0)
    plain = edge_set(contact_graph(pos, vel, rad, batch, DT, MARGIN, chain=False))
    ei = contact_graph(pos, vel, rad, batch, DT, MARGIN, chain=True)
    check_layout(ei)
    want = chain_brute(pos, vel, rad, batch)
    assert edge_set(ei) == want and plain <= want


def test_chain_pass_catches_a_hit_passed_on_within_one_frame():
    # 0 hits 1 at t = 0.025 s; 1 then runs into 2, which no current velocity brings near
    pos = torch.tensor([[0.0, 0.0], [1.1, 0.0], [2.3, 0.0]], dtype=torch.float64)
    vel = torch.tensor([[4.0, 0.0], [0.0, 0.0], [0.0, 0.0]], dtype=torch.float64)
    rad = torch.full((3,), 0.5, dtype=torch.float64)
    batch = torch.zeros(3, dtype=torch.long)
    assert edge_set(contact_graph(pos, vel, rad, batch, DT, MARGIN, chain=False)) == {(0, 1), (1, 0)}
    assert {(1, 2), (2, 1)} <= edge_set(contact_graph(pos, vel, rad, batch, DT, MARGIN, chain=True))


def test_far_body_gets_no_edge_and_no_cross_scene_edge():
    # scene 0: a colliding pair and a far body; scene 1: a body placed on top of scene 0's pair
    pos = torch.tensor([[0.0, 0.0], [1.05, 0.0], [50.0, 50.0], [0.5, 0.0]], dtype=torch.float64)
    vel = torch.tensor([[1.0, 0.0], [-1.0, 0.0], [3.0, 0.0], [0.0, 0.0]], dtype=torch.float64)
    rad = torch.full((4,), 0.5, dtype=torch.float64)
    batch = torch.tensor([0, 0, 0, 1])
    for kind in ("contact", "radius"):
        ei = build_graph(kind, pos, vel, rad, batch, DT, cutoff=2.0, margin=MARGIN)
        assert edge_set(ei) == {(0, 1), (1, 0)}, kind


def test_separating_pair_within_margin_only():
    pos = torch.tensor([[0.0, 0.0], [1.3, 0.0]], dtype=torch.float64)
    rad = torch.full((2,), 0.5, dtype=torch.float64)
    batch = torch.zeros(2, dtype=torch.long)
    apart = torch.tensor([[-1.0, 0.0], [1.0, 0.0]], dtype=torch.float64)
    closing = -apart
    assert contact_graph(pos, apart, rad, batch, DT, MARGIN).shape[1] == 0  # gap 0.3, separating
    assert contact_graph(pos, closing, rad, batch, DT, MARGIN).shape[1] == 2  # gap 0.1 after dt


def test_wall_contacts_match_brute_force():
    pos, vel, rad, batch = random_batch(3, sizes=(6, 6, 6), spread=4.0)
    box = torch.tensor([[-4.5, -4.5, 4.5, 4.5], [np.nan] * 4, [-5.0, -4.0, 6.0, 4.0]],
                       dtype=torch.float64)
    body, side = wall_contacts(pos, vel, rad, batch, box, DT, MARGIN)
    got = set(zip(body.tolist(), side.tolist()))
    want = set()
    for i in range(len(pos)):
        bx = box[batch[i]].numpy()
        if np.isnan(bx).any():
            continue
        p, v, r = pos[i].numpy(), vel[i].numpy(), float(rad[i])
        for s in range(4):
            a = s % 2
            gap = (p[a] - bx[s] - r) if s < 2 else (bx[s] - p[a] - r)
            toward = max(-v[a], 0) if s < 2 else max(v[a], 0)
            if gap - toward * DT <= MARGIN:
                want.add((i, s))
    assert got == want and len(want) > 0

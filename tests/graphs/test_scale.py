"""Model only what a scene needs, at scale: no N×N anywhere on the contact path."""
import numpy as np
import pytest
import torch

import pignn.graphs.builders as builders
from pignn.graphs.builders import contact_graph
from pignn.model.api import state_from_scenes
from pignn.model.simulator import LearnedSimulator
from pignn.physics.scene import Scene

DT, MARGIN = 0.1, 0.1


def lattice_scene(n, spacing=2.0, speed=1.0, seed=0, box=False):
    """n disks on a jittered square lattice (r ≤ 0.5; the jitter keeps them apart), random headings."""
    rng = np.random.default_rng(seed)
    side = int(np.ceil(np.sqrt(n)))
    grid = np.stack(np.meshgrid(np.arange(side), np.arange(side)), -1).reshape(-1, 2)[:n] * spacing
    jitter = 0.2 * (spacing - 1.0)  # two disks move at most 0.4 (spacing − 1) closer
    pos = grid + rng.uniform(-jitter, jitter, size=(n, 2))
    ang = rng.uniform(0, 2 * np.pi, n)
    vel = speed * np.stack([np.cos(ang), np.sin(ang)], 1)
    bounds = [-1.0, -1.0, side * spacing, side * spacing] if box else None
    return Scene(pos, vel, rng.uniform(0.5, 5, n), rng.uniform(0.2, 0.5, n), box=bounds)


def brute_force_contacts(pos, vel, radius):
    """Swept-disk test over all pairs, in row chunks (float64, never N×N at once)."""
    found = []
    for lo in range(0, len(pos), 256):
        dp = pos[None, :] - pos[lo:lo + 256, None]
        dv = vel[None, :] - vel[lo:lo + 256, None]
        dv2 = np.maximum((dv * dv).sum(-1), 1e-300)
        t = np.clip(-(dp * dv).sum(-1) / dv2, 0, DT)
        d = np.linalg.norm(dp + dv * t[..., None], axis=-1)
        i, j = np.nonzero(d <= radius[lo:lo + 256, None] + radius[None, :] + MARGIN)
        i = i + lo
        keep = i < j
        found.extend(zip(i[keep].tolist(), j[keep].tolist()))
    return sorted(found)


def test_2000_disk_contact_graph_uses_no_dense_search_and_misses_nothing(monkeypatch):
    scene = lattice_scene(2000, spacing=1.3, speed=3.0)

    def refuse(*args, **kwargs):
        raise AssertionError("the dense all-pairs search ran on a 2,000-disk scene")

    monkeypatch.setattr(builders, "all_pairs", refuse)
    monkeypatch.setattr(torch, "cdist", refuse)
    pos, vel = torch.tensor(scene.positions), torch.tensor(scene.velocities)
    rad, batch = torch.tensor(scene.radii), torch.zeros(2000, dtype=torch.long)
    ei = contact_graph(pos, vel, rad, batch, DT, MARGIN)
    half = ei[:, : ei.shape[1] // 2]
    assert sorted(map(tuple, half.T.tolist())) == brute_force_contacts(scene.positions, scene.velocities,
                                                                        scene.radii)
    assert 0 < ei.shape[1] < 20 * 2000  # sparse: a few contacts per body at most


def test_far_body_moves_ballistically_and_costs_no_message_passing():
    scene = lattice_scene(200, spacing=1.2, speed=2.0)
    far = Scene(np.vstack([scene.positions, [[500.0, 500.0]]]), np.vstack([scene.velocities, [[1.0, -2.0]]]),
                np.append(scene.masses, 2.0), np.append(scene.radii, 0.3))
    sim = LearnedSimulator(hidden=16, heads=2, layers=1)
    state = state_from_scenes([far])
    out = sim(state)
    assert not (out.edge_index == 200).any()
    assert torch.allclose(out.pos[200], torch.tensor([500.1, 499.8], dtype=torch.float64), atol=1e-12)
    assert torch.equal(out.vel[200], state.vel[200])


@pytest.mark.slow
@pytest.mark.parametrize("n, box", [(1000, False), (10_000, False), (10_000, True)])
def test_large_scenes_roll_out_finite_and_inside_the_box(n, box):
    scene = lattice_scene(n, spacing=1.4, speed=1.5, box=box)
    sim = LearnedSimulator(hidden=32, heads=4, layers=2, prior=True)
    pos, vel, diverged = sim.rollout(state_from_scenes([scene]), 5)
    assert torch.isfinite(pos).all() and not diverged.any()
    if box:
        lo, hi = torch.tensor(scene.box[:2]), torch.tensor(scene.box[2:])
        r = torch.tensor(scene.radii)[:, None]
        assert ((pos[-1] >= lo + r - 1e-9) & (pos[-1] <= hi - r + 1e-9)).all()

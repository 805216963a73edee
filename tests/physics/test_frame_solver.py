"""The frame solver (the prior's kernel) against the exact engine, frame by frame.

Each frame starts from the exact engine's state and must end where the exact engine ends,
to round-off: chains, pile-ups, crowded boxes, the rigorous re-solve, walls, inelastic.
"""
import numpy as np
import pytest
import torch

from pignn.data.sampler import SamplerConfig, sample_scenes
from pignn.physics import frame_solver as fs
from pignn.physics.exact import rollout
from pignn.physics.scene import Scene

ROUND_OFF = 1e-9  # m and m/s: what the two engines may differ by after one frame


def _batch(scenes, frame_states):
    pos = torch.tensor(np.concatenate([p for p, _ in frame_states]))
    vel = torch.tensor(np.concatenate([v for _, v in frame_states]))
    mass = torch.tensor(np.concatenate([s.masses for s in scenes]))
    radius = torch.tensor(np.concatenate([s.radii for s in scenes]))
    e = torch.tensor(np.concatenate([np.full(s.n, s.restitution) for s in scenes]))
    batch = torch.repeat_interleave(torch.arange(len(scenes)), torch.tensor([s.n for s in scenes]))
    box = None
    if any(s.box is not None for s in scenes):
        box = torch.tensor([s.box if s.box is not None else (np.nan,) * 4 for s in scenes], dtype=torch.float64)
    return pos, vel, mass, radius, e, batch, box


def pileup(n, seed):
    """DESIGN §6 pile-up: n disks in a square of side 3 + 2.2√n m, all aimed at its centre."""
    rng = np.random.default_rng(seed)
    side, pos, radii = 3 + 2.2 * np.sqrt(n), [], rng.uniform(0.2, 1.0, n)
    while len(pos) < n:
        p = rng.uniform(-side / 2, side / 2, 2)
        k = len(pos)
        if all(np.hypot(*(p - q)) > radii[k] + radii[m] + 0.05 for m, q in enumerate(pos)):
            pos.append(p)
    pos = np.array(pos)
    angle = np.arctan2(-pos[:, 1], -pos[:, 0]) + rng.uniform(-0.05, 0.05, n)
    vel = rng.uniform(0.5, 3.0, n)[:, None] * np.c_[np.cos(angle), np.sin(angle)]
    return Scene(pos, vel, rng.uniform(0.5, 5.0, n), radii)


def _frame_by_frame(scenes, steps):
    """Largest one-frame difference from the exact engine, and the solver outputs of every frame."""
    truths = [rollout(s, steps) for s in scenes]
    worst, outs = 0.0, []
    for k in range(steps):
        args = _batch(scenes, [(t.positions[k], t.velocities[k]) for t in truths])
        out = fs.resolve_frame(*args, 0.1, len(scenes))
        outs.append(out)
        p1 = np.concatenate([t.positions[k + 1] for t in truths])
        v1 = np.concatenate([t.velocities[k + 1] for t in truths])
        worst = max(worst, float(np.abs(out.pos.numpy() - p1).max()), float(np.abs(out.vel.numpy() - v1).max()))
    return worst, outs


def test_three_disk_chain_in_one_frame():
    """A (4 m/s) hits B, B then hits C, all within 0.1 s: the exact answer is (0, 0, 4)."""
    scene = Scene([[0.0, 0.0], [1.05, 0.0], [2.1, 0.0]], [[4.0, 0.0], [0.0, 0.0], [0.0, 0.0]],
                  [1.0, 1.0, 1.0], [0.5, 0.5, 0.5])
    out = fs.resolve_frame(*_batch([scene], [(scene.positions, scene.velocities)]), 0.1, 1)
    np.testing.assert_allclose(out.vel[:, 0].numpy(), [0.0, 0.0, 4.0], atol=1e-12)
    assert out.events.tolist() == [2] and out.pairs.tolist() == [[0, 1], [1, 2]]
    truth = rollout(scene, 1)
    np.testing.assert_allclose(out.pos.numpy(), truth.positions[1], atol=ROUND_OFF)


def test_disk_disk_wall_chain_in_one_frame():
    """A hits B, B then reaches the wall and comes back, inside one frame."""
    scene = Scene([[0.0, 0.0], [1.05, 0.0]], [[5.0, 0.0], [0.0, 0.0]], [1.0, 1.0], [0.5, 0.5],
                  box=(-2.0, -2.0, 1.65, 2.0))
    out = fs.resolve_frame(*_batch([scene], [(scene.positions, scene.velocities)]), 0.1, 1)
    truth = rollout(scene, 1)
    assert out.events.tolist() == [3]  # A–B, B–wall, B–A again
    assert out.wall_side.tolist() == [2]
    np.testing.assert_allclose(out.vel.numpy(), truth.velocities[1], atol=ROUND_OFF)
    np.testing.assert_allclose(out.pos.numpy(), truth.positions[1], atol=ROUND_OFF)


def test_impulses_and_shifts_rebuild_the_frame():
    """p(dt) = p + v' dt + Σ ±C/m and v' = v + Σ ±J/m: the bookkeeping the decoder uses."""
    cfg = SamplerConfig(n_bodies=(20,), radius=(0.2, 0.45), box=(-3.5, -3.5, 3.5, 3.5), restitution=(0.8, 1.0))
    scenes = sample_scenes(cfg, 8, 3)
    args = _batch(scenes, [(s.positions, s.velocities) for s in scenes])
    pos, vel, mass = args[0], args[1], args[2]
    out = fs.resolve_frame(*args, 0.1, len(scenes))
    assert out.pairs.shape[1] > 0 and len(out.wall_body) > 0
    dv, dp = torch.zeros_like(vel), torch.zeros_like(pos)
    i, j = out.pairs
    for vec, acc in ((out.pair_impulse, dv), (out.pair_shift, dp)):
        acc.index_add_(0, j, vec / mass[j, None])
        acc.index_add_(0, i, -vec / mass[i, None])
    dv.index_add_(0, out.wall_body, out.wall_impulse / mass[out.wall_body, None])
    dp.index_add_(0, out.wall_body, out.wall_shift / mass[out.wall_body, None])
    torch.testing.assert_close(out.vel, vel + dv, rtol=0, atol=1e-12)
    torch.testing.assert_close(out.pos, pos + out.vel * 0.1 + dp, rtol=0, atol=1e-12)


@pytest.mark.parametrize("n", [8, 20])
def test_pile_ups_match_the_exact_engine_frame_by_frame(n):
    scenes = [pileup(n, seed) for seed in range(6)]
    worst, outs = _frame_by_frame(scenes, 50)
    assert worst < ROUND_OFF
    assert max(int(o.events.max()) for o in outs) >= 3  # contacts really chain inside a frame


def test_crowded_box_matches_the_exact_engine_frame_by_frame():
    cfg = SamplerConfig(n_bodies=(20,), radius=(0.2, 0.45), box=(-3.5, -3.5, 3.5, 3.5), restitution=(0.8, 1.0))
    worst, outs = _frame_by_frame(sample_scenes(cfg, 6, 0), 30)
    assert worst < ROUND_OFF
    assert max(int(o.events.max()) for o in outs) >= 3


def test_a_body_that_outruns_its_budget_is_resolved_rigorously():
    """Heavy → lighter → lighter → lightest: each hit doubles the speed, so the last disk leaves at
    ~8× the top speed and reaches a disk that was out of the first pass's reach (gap 1.5 m against
    budgets of 2 × 0.6 m); the re-solve must find that contact."""
    scene = Scene([[0.0, 0.0], [0.41, 0.0], [0.82, 0.0], [1.23, 0.0], [3.13, 0.0]],
                  [[3.0, 0.0]] + [[0.0, 0.0]] * 4, [1000.0, 10.0, 0.1, 0.001, 1.0], [0.2] * 5)
    out = fs.resolve_frame(*_batch([scene], [(scene.positions, scene.velocities)]), 0.1, 1)
    assert out.re_solved.tolist() == [True]
    truth = rollout(scene, 1)
    assert truth.collisions >= 2  # light → third disk happened inside the frame
    np.testing.assert_allclose(out.vel.numpy(), truth.velocities[1], atol=ROUND_OFF)
    np.testing.assert_allclose(out.pos.numpy(), truth.positions[1], atol=ROUND_OFF)


def test_a_free_frame_has_no_event_and_is_ballistic():
    scene = Scene([[0.0, 0.0], [5.0, 0.0]], [[1.0, 0.5], [0.3, -1.0]], [1.0, 2.0], [0.5, 0.5])
    args = _batch([scene], [(scene.positions, scene.velocities)])
    out = fs.resolve_frame(*args, 0.1, 1)
    assert out.events.tolist() == [0] and out.pairs.shape[1] == 0
    torch.testing.assert_close(out.pos, args[0] + 0.1 * args[1], rtol=0, atol=0)


def test_the_event_cap_ends_a_frame_ballistically_and_flags_it(monkeypatch):
    scene = Scene([[0.0, 0.0], [1.05, 0.0], [2.1, 0.0]], [[4.0, 0.0], [0.0, 0.0], [0.0, 0.0]],
                  [1.0, 1.0, 1.0], [0.5, 0.5, 0.5])
    monkeypatch.setattr(fs, "MAX_EVENTS_PER_FRAME", 1)
    out = fs.resolve_frame(*_batch([scene], [(scene.positions, scene.velocities)]), 0.1, 1, on_cap="flag")
    assert out.capped.tolist() == [True] and out.events.tolist() == [1]

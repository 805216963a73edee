"""The exact event-driven solver: each test asserts a physical fact."""
from __future__ import annotations

import time

import numpy as np
import pytest

from pignn.physics.exact import DENSE_MAX, EventLimitError, ExactSolver, contact_times, rollout
from pignn.physics.quantities import (kinetic_energy, momentum, momentum_scale, penetration,
                                      wall_penetration)
from pignn.data.sampler import SamplerConfig, sample_scenes
from pignn.physics.scene import Scene

CONSERVATION_TOL = 1e-12  # relative
OVERLAP_TOL = 1e-9  # relative to the smaller radius, as quantities.penetration reports it


def _line(xs, vs, masses, radii=0.5, restitution=1.0, box=None) -> ExactSolver:
    """Disks on the x axis."""
    n = len(xs)
    pos = np.stack([xs, np.zeros(n)], axis=1)
    vel = np.stack([vs, np.zeros(n)], axis=1)
    return ExactSolver(pos, vel, masses, np.broadcast_to(radii, (n,)), restitution, box)


def _drift(traj, scene):
    energy = kinetic_energy(traj.velocities, scene.masses)
    mom = momentum(traj.velocities, scene.masses)
    de = np.abs(energy / energy[0] - 1.0).max()
    dp = np.abs(mom - mom[0]).max() / momentum_scale(scene.velocities, scene.masses)
    return energy, de, dp


# --- conservation -------------------------------------------------------------
def test_elastic_free_space_conserves_energy_and_momentum():
    scenes = sample_scenes(SamplerConfig(steps=20), 300, seed=11)
    collisions = 0
    for scene in scenes:
        traj = rollout(scene, scene.steps)
        _, de, dp = _drift(traj, scene)
        assert de < CONSERVATION_TOL and dp < CONSERVATION_TOL
        collisions += traj.collisions
    assert collisions > 150  # the scenes did collide


def test_inelastic_conserves_momentum_and_loses_energy():
    scenes = sample_scenes(SamplerConfig(restitution=(0.0, 0.9), steps=20), 150, seed=12)
    for scene in scenes:
        traj = rollout(scene, scene.steps)
        energy, _, dp = _drift(traj, scene)
        assert dp < CONSERVATION_TOL
        assert np.all(np.diff(energy) <= CONSERVATION_TOL * energy[0])


# --- analytic collisions ------------------------------------------------------
def test_head_on_equal_masses_swap_velocities():
    s = _line([0.0, 3.0], [1.0, -0.5], [2.0, 2.0])
    s.advance_to(10.0)
    pos, vel = s.state()
    np.testing.assert_allclose(vel, [[-0.5, 0.0], [1.0, 0.0]], atol=1e-15)
    assert s.pair_events == 1
    # contact at t = 2/1.5 with the disks at x = 4/3 and 7/3, then free flight
    t_c = 2.0 / 1.5
    np.testing.assert_allclose(pos[:, 0], [4 / 3 - 0.5 * (10 - t_c), 7 / 3 + (10 - t_c)], atol=1e-12)


@pytest.mark.parametrize("m1, m2, e", [(1.0, 3.0, 1.0), (5.0, 0.5, 0.6), (2.0, 1.0, 0.0), (1.0, 1.0, 0.3)])
def test_one_dimensional_formulas(m1, m2, e):
    v1, v2 = 1.5, -0.7
    s = _line([0.0, 4.0], [v1, v2], [m1, m2], restitution=e)
    s.advance_to(50.0)
    vel = s.state()[1][:, 0]
    want1 = ((m1 - e * m2) * v1 + (1 + e) * m2 * v2) / (m1 + m2)
    want2 = ((m2 - e * m1) * v2 + (1 + e) * m1 * v1) / (m1 + m2)
    np.testing.assert_allclose(vel, [want1, want2], rtol=0, atol=1e-14)
    assert s.pair_events == 1


def test_perfectly_inelastic_head_on_gives_common_velocity():
    s = _line([0.0, 2.0], [2.0, -1.0], [1.0, 2.0], restitution=0.0)
    s.advance_to(20.0)
    pos, vel = s.state()
    np.testing.assert_allclose(vel[:, 0], [0.0, 0.0], atol=1e-15)  # (1·2 + 2·(−1)) / 3 = 0
    np.testing.assert_allclose(pos[1, 0] - pos[0, 0], 1.0, atol=1e-12)  # they stay touching
    s = _line([0.0, 2.0], [3.0, 0.0], [1.0, 2.0], restitution=0.0)
    s.advance_to(20.0)
    np.testing.assert_allclose(s.state()[1][:, 0], [1.0, 1.0], atol=1e-14)
    assert s.pair_events == 1


@pytest.mark.parametrize("ratio, count", [(1e2, 31), (1e3, 99), (1e4, 314), (1e6, 3141)])
def test_galperin_collision_count(ratio, count):
    """Light disk between a wall and a heavy disk: floor(π √ratio) contacts, pair + wall."""
    box = (0.0, -10.0, 1e9, 10.0)
    s = _line([2.0, 5.0], [0.0, -1.0], [1.0, ratio], box=box)
    s.advance_to(1e4, max_events=10 * count)
    vel = s.state()[1][:, 0]
    assert s.pair_events + s.wall_events == count
    assert 0.0 <= vel[0] <= vel[1]  # both move away, the heavy one faster: no more contacts


@pytest.mark.parametrize("gap", [1e-3, 1e-6, 1e-9])
def test_grazing_hit_collides_and_near_miss_does_not(gap):
    r, sigma = 0.5, 1.0
    for offset, hits in ((sigma - gap, True), (sigma + gap, False)):
        s = ExactSolver([[0.0, 0.0], [4.0, offset]], [[1.0, 0.0], [0.0, 0.0]], [1.0, 1.0], [r, r])
        s.advance_to(10.0)
        vel = s.state()[1]
        assert s.pair_events == int(hits)
        if hits:  # equal masses, elastic: the target takes the normal component (v . n) n
            n = np.array([np.sqrt(1.0 - (offset / sigma) ** 2), offset / sigma])
            np.testing.assert_allclose(vel[1], n[0] * n, rtol=1e-6, atol=1e-15)
            np.testing.assert_allclose(vel.sum(axis=0), [1.0, 0.0], atol=1e-15)
        else:
            np.testing.assert_array_equal(vel, [[1.0, 0.0], [0.0, 0.0]])


def test_contact_times_closed_form():
    # dp = (3, 0), dv = (−1, 0), σ = 1: gap 2 closes at t = 2
    t = contact_times(np.array([[3.0, 0.0], [3.0, 0.0], [1.0, 0.0]]),
                      np.array([[-1.0, 0.0], [1.0, 0.0], [0.0, 0.0]]), np.array([1.0, 1.0, 1.0]))
    np.testing.assert_allclose(t, [2.0, np.inf, np.inf])


# --- time order, reversibility -------------------------------------------------
def test_time_reversal_recovers_the_start():
    scenes = sample_scenes(SamplerConfig(steps=30), 20, seed=5)
    for scene in scenes:
        fwd = rollout(scene, scene.steps)
        back = rollout(scene.with_state(fwd.positions[-1], -fwd.velocities[-1]), scene.steps)
        np.testing.assert_allclose(back.positions[-1], scene.positions, atol=1e-9)
        np.testing.assert_allclose(back.velocities[-1], -scene.velocities, atol=1e-9)
        assert back.collisions == fwd.collisions


def test_newtons_cradle_passes_momentum_through():
    s = _line([-3.0, 0.0, 1.0, 2.0, 3.0], [1.0, 0, 0, 0, 0], np.ones(5))
    s.advance_to(5.0)
    np.testing.assert_allclose(s.state()[1][:, 0], [0, 0, 0, 0, 1.0], atol=1e-15)


def test_light_disk_squeezed_from_both_sides():
    s = _line([-2.0, 0.0, 2.0], [1.0, 0.0, -1.0], [1.0, 0.01, 1.0])
    s.advance_to(10.0)
    pos, vel = s.state()
    masses = np.array([1.0, 0.01, 1.0])
    assert abs(momentum(vel, masses)[0]) < 1e-14
    assert abs(kinetic_energy(vel, masses) - 1.0) < 1e-14
    assert vel[0, 0] < 0 < vel[2, 0]  # both heavy disks bounce back
    assert penetration(pos, np.full(3, 0.5)) <= OVERLAP_TOL


# --- contacts never overlap ----------------------------------------------------
def test_no_overlap_on_random_scenes():
    for scene in sample_scenes(SamplerConfig(n_bodies=(5, 8, 12), restitution=(0.5, 1.0)), 40, seed=3):
        traj = rollout(scene, scene.steps)
        assert penetration(traj.positions, scene.radii).max() <= OVERLAP_TOL


@pytest.mark.parametrize("e", [1.0, 0.7])
def test_dense_box_keeps_disks_apart_and_inside(e):
    cfg = SamplerConfig(n_bodies=(36,), radius=(0.3, 0.5), box=(0.0, 0.0, 10.0, 10.0), restitution=(e, e))
    for scene in sample_scenes(cfg, 2, seed=8):
        traj = rollout(scene, scene.steps)
        assert penetration(traj.positions, scene.radii).max() <= OVERLAP_TOL
        assert wall_penetration(traj.positions, scene.radii, scene.box).max() <= OVERLAP_TOL
        assert traj.collisions > 50 and traj.wall_collisions > 10
        if e == 1.0:
            energy = kinetic_energy(traj.velocities, scene.masses)
            assert np.abs(energy / energy[0] - 1).max() < CONSERVATION_TOL


def test_neighbour_list_matches_dense_solver():
    """Above DENSE_MAX the k-d tree path runs; it must give the same trajectory as the dense one."""
    scene = sample_scenes(SamplerConfig(n_bodies=(80,), spread=1.5, steps=20), 1, seed=2)[0]
    dense = rollout(scene, scene.steps, neighbour_list=False)
    tree = rollout(scene, scene.steps, neighbour_list=True)
    assert dense.collisions == tree.collisions > 10
    np.testing.assert_allclose(tree.positions, dense.positions, atol=1e-9)
    assert DENSE_MAX >= 64


def test_large_free_space_scene():
    rng = np.random.default_rng(0)
    m = 20  # 400 disks on a jittered lattice
    pos = np.stack(np.meshgrid(np.arange(m), np.arange(m)), -1).reshape(-1, 2) * 2.5
    pos = pos + rng.uniform(-0.2, 0.2, pos.shape)
    ang = rng.uniform(0, 2 * np.pi, m * m)
    vel = rng.uniform(0.5, 3.0, m * m)[:, None] * np.stack([np.cos(ang), np.sin(ang)], 1)
    scene = Scene(pos, vel, rng.uniform(0.5, 5, m * m), rng.uniform(0.2, 1.0, m * m), steps=20)
    traj = rollout(scene, scene.steps)
    _, de, dp = _drift(traj, scene)
    assert de < CONSERVATION_TOL and dp < CONSERVATION_TOL
    assert penetration(traj.positions, scene.radii).max() <= OVERLAP_TOL
    assert traj.collisions > 50


# --- degenerate cases -------------------------------------------------------------
def test_lone_disk_moves_ballistically():
    scene = Scene([[1.0, -2.0]], [[0.3, 0.7]], [1.0], [0.4], steps=50)
    traj = rollout(scene, 50)
    t = np.arange(51) * scene.dt
    np.testing.assert_allclose(traj.positions[:, 0], np.array([1.0, -2.0]) + np.outer(t, [0.3, 0.7]),
                               atol=1e-13)
    assert traj.collisions == 0


def test_touching_disks_at_rest_stay_at_rest():
    scene = Scene([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]], np.zeros((3, 2)), [1.0, 2.0, 3.0], [0.5, 0.5, 0.5])
    traj = rollout(scene, 20)
    np.testing.assert_array_equal(traj.positions[-1], scene.positions)
    assert traj.collisions == 0


def test_perfectly_inelastic_crowded_box_finishes():
    cfg = SamplerConfig(n_bodies=(30,), mass=(1.0, 1.0), radius=(0.4, 0.5), box=(0.0, 0.0, 8.0, 8.0),
                        restitution=(0.0, 0.0), steps=20)
    scene = sample_scenes(cfg, 1, seed=4)[0]
    start = time.perf_counter()
    traj = rollout(scene, scene.steps, max_events_per_frame=50_000)
    assert time.perf_counter() - start < 60.0
    energy = kinetic_energy(traj.velocities, scene.masses)
    assert energy[-1] < 0.5 * energy[0]
    assert penetration(traj.positions, scene.radii).max() <= OVERLAP_TOL
    assert wall_penetration(traj.positions, scene.radii, scene.box).max() <= OVERLAP_TOL


def test_event_cap_raises_instead_of_hanging():
    s = _line([2.0, 5.0], [0.0, -1.0], [1.0, 1e6], box=(0.0, -10.0, 1e9, 10.0))
    with pytest.raises(EventLimitError):
        s.advance_to(1e4, max_events=100)


def test_rollout_frames_through_simulate():
    from pignn.physics.engines import simulate

    scene = sample_scenes(SamplerConfig(n_bodies=(4,)), 1, seed=9)[0]
    traj = simulate(scene, 7, engine="exact")
    assert traj.positions.shape == traj.velocities.shape == (8, 4, 2)
    assert traj.positions.dtype == np.float64 and traj.dt == scene.dt
    np.testing.assert_array_equal(traj.positions[0], scene.positions)
    # frame k is the state at t = k dt: rolling out 3 frames and then 4 more lands on frame 7
    mid = rollout(scene, 3)
    rest = rollout(scene.with_state(mid.positions[-1], mid.velocities[-1]), 4)
    np.testing.assert_allclose(rest.positions[-1], traj.positions[-1], atol=1e-12)

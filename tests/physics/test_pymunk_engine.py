"""pymunk engine: the corrected preset agrees with the exact engine; the naive one measurably does not."""
from __future__ import annotations

import math

import numpy as np
import pytest

from pignn.data.sampler import SamplerConfig, sample_scenes
from pignn.physics import exact
from pignn.physics import quantities as q
from pignn.physics import simulate
from pignn.physics.pymunk_engine import PRESETS, PymunkSettings, build_space, rollout, settings_for
from pignn.physics.scene import Scene

POS_TOL_100 = 2e-3  # m; mean position error at frame 10 with 100 substeps
ENERGY_TOL = 1e-6  # relative elastic energy drift of the corrected preset
E_TOL = 0.02  # tolerance on a measured effective restitution


def _free_scenes(count=5, seed=1):
    """Seeded free-space 5-disk scenes. Note: near-simultaneous contacts (two within one substep)
    are resolved in pymunk's order, not time order, and can cost ~0.1 m on a scene (seed 3, scene 9)."""
    return sample_scenes(SamplerConfig(n_bodies=(5,), steps=10), count, seed)


def _errors(preset, scenes, truths, substeps=None):
    """Mean position error at frame 10 and max elastic energy drift, over the scenes."""
    err, drift = [], []
    for scene, truth in zip(scenes, truths):
        traj = rollout(scene, 10, preset, substeps=substeps)
        err.append(np.linalg.norm(traj.positions[10] - truth.positions[10], axis=-1).mean())
        energy = q.kinetic_energy(traj.velocities, scene.masses)
        drift.append(np.abs(energy / energy[0] - 1).max())
    return float(np.mean(err)), float(np.max(drift))


def test_corrected_matches_exact_and_naive_is_worse():
    scenes = _free_scenes()
    truths = [exact.rollout(s, 10) for s in scenes]
    assert sum(t.collisions for t in truths) > 0, "the check needs collisions inside 10 frames"
    err, drift = _errors("corrected", scenes, truths, substeps=100)
    assert err < POS_TOL_100
    assert drift < ENERGY_TOL
    naive_err, naive_drift = _errors("naive", scenes, truths)
    assert naive_err >= 10 * err or naive_drift >= 10 * max(drift, 1e-15)


def test_error_shrinks_with_substeps():
    scenes = _free_scenes(3, seed=5)
    truths = [exact.rollout(s, 10) for s in scenes]
    errs = [_errors("corrected", scenes, truths, substeps=k)[0] for k in (1, 10, 100)]
    assert errs[0] > errs[1] > errs[2]


def test_trajectory_shapes_and_dtype():
    scene = _free_scenes(1)[0]
    traj = rollout(scene, 7)
    assert traj.positions.shape == traj.velocities.shape == (8, scene.n, 2)
    assert traj.positions.dtype == traj.velocities.dtype == np.float64
    np.testing.assert_array_equal(traj.positions[0], scene.positions)
    assert traj.dt == scene.dt
    via_api = simulate(scene, 7, engine="pymunk")
    np.testing.assert_array_equal(via_api.positions, traj.positions)


@pytest.mark.parametrize("preset, expected", [("corrected", 0.5), ("naive", 0.25)])
def test_head_on_restitution(preset, expected):
    scene = Scene([[0, 0], [3, 0]], [[1, 0], [-1, 0]], [1, 1], [0.5, 0.5], restitution=0.5)
    v = rollout(scene, 30, preset).velocities
    ratio = abs(v[-1, 1, 0] - v[-1, 0, 0]) / abs(v[0, 1, 0] - v[0, 0, 0])
    assert ratio == pytest.approx(expected, abs=E_TOL)


@pytest.mark.parametrize("preset, expected", [("corrected", 0.5), ("naive", 0.25)])
def test_wall_restitution(preset, expected):
    scene = Scene([[0, 0]], [[1, 0]], [1], [0.5], restitution=0.5, box=(-3, -3, 3, 3))
    traj = rollout(scene, 40, preset)
    assert abs(traj.velocities[-1, 0, 0]) == pytest.approx(expected, abs=E_TOL)
    assert traj.wall_collisions == 1 and traj.collisions == 0
    assert traj.us_per_frame > 0


def test_oblique_elastic_hit_keeps_energy_and_does_not_spin():
    scene = Scene([[0, 0], [2.5, 0.6]], [[2, 0], [0, 0]], [1, 2], [0.5, 0.5])
    traj = rollout(scene, 15)
    energy = q.kinetic_energy(traj.velocities, scene.masses)
    assert traj.collisions == 1
    assert abs(energy[-1] / energy[0] - 1) < 1e-9
    space, bodies, _ = build_space(scene, PRESETS["corrected"])
    for _ in range(150):
        space.step(0.01)
    assert all(math.isinf(b.moment) and b.angular_velocity == 0 for b in bodies)
    naive = rollout(scene, 15, "naive")
    naive_energy = q.kinetic_energy(naive.velocities, scene.masses)
    assert naive_energy[-1] < 0.99 * naive_energy[0]  # friction 0.7 turns energy into spin


def test_fast_small_disks_do_not_pass_through():
    # ±5 m/s, r = 0.2 m: one 0.1 s step moves them 1 m relative, more than the 0.8 m they can overlap.
    scene = Scene([[0, 0], [2.5, 0]], [[5, 0], [-5, 0]], [1, 1], [0.2, 0.2])
    corrected = rollout(scene, 10)
    assert corrected.collisions == 1
    assert corrected.positions[-1, 0, 0] < corrected.positions[-1, 1, 0]  # bounced back
    naive = rollout(scene, 10, "naive")
    assert naive.collisions == 0 and naive.positions[-1, 0, 0] > naive.positions[-1, 1, 0]  # tunnelled


def test_slop_leaves_no_overlap():
    scene = Scene([[0, 0], [3.05, 0]], [[1, 0], [-1, 0]], [1, 1], [0.5, 0.5], restitution=0.0)
    for substeps in (1, 10):
        assert q.penetration(rollout(scene, 30, substeps=substeps).positions[-1], scene.radii) < 1e-4
    assert q.penetration(rollout(scene, 30, "naive").positions[-1], scene.radii) > 0.1


def test_box_keeps_disks_inside():
    box = (-5.0, -5.0, 5.0, 5.0)
    scenes = sample_scenes(SamplerConfig(n_bodies=(5,), box=box, speed=(2.0, 3.0), steps=50), 3, 11)
    small = Scene([[0, 0]], [[3, 1.7]], [1], [0.2], box=(-2, -2, 2, 2))  # fast and small: leaks past thin walls
    for scene in scenes + [small]:
        traj = rollout(scene, 50)
        r = scene.radii[None, :, None]
        assert np.all(traj.positions >= np.array(scene.box[:2]) - 1e-9)
        assert np.all(traj.positions <= np.array(scene.box[2:]) + 1e-9)
        assert q.wall_penetration(traj.positions, scene.radii, scene.box).max() < 0.25
        assert np.all(traj.positions > np.array(scene.box[:2]) - r)  # centres never past the wall


def test_shared_boxed_scene(tmp_path):
    from pathlib import Path

    path = Path(__file__).resolve().parents[2].parent / "shared" / "scenes" / "boxed_four.json"
    if not path.exists():
        pytest.skip("shared scenes not present")
    scene = Scene.from_json(path)
    traj = rollout(scene, 50)
    assert q.wall_penetration(traj.positions, scene.radii, scene.box).max() < 0.25
    energy = q.kinetic_energy(traj.velocities, scene.masses)
    if scene.restitution == 1.0:
        assert abs(energy[-1] / energy[0] - 1) < ENERGY_TOL


def test_settings_are_checked():
    with pytest.raises(ValueError, match="unknown setting 'frction'"):
        settings_for("corrected", frction=0.0)
    with pytest.raises(ValueError, match="preset"):
        settings_for("fancy")
    with pytest.raises(ValueError, match="substeps"):
        PymunkSettings(substeps=0)
    assert settings_for("corrected", substeps=3).substeps == 3
    assert settings_for("naive", iterations=50).friction == PRESETS["naive"].friction


def test_corrected_matches_exact_many_scenes_box():
    scenes = sample_scenes(SamplerConfig(n_bodies=(5,), box=(-6, -6, 6, 6), steps=10), 20, 7)
    truths = [exact.rollout(s, 10) for s in scenes]
    err, drift = _errors("corrected", scenes, truths, substeps=100)
    assert err < POS_TOL_100 and drift < ENERGY_TOL


@pytest.mark.slow
def test_many_disks_stay_in_box_and_keep_energy():
    scene = sample_scenes(SamplerConfig(n_bodies=(100,), box=(-25, -25, 25, 25), steps=50), 1, 2)[0]
    traj = rollout(scene, 50)
    energy = q.kinetic_energy(traj.velocities, scene.masses)
    assert abs(energy[-1] / energy[0] - 1) < ENERGY_TOL
    assert q.wall_penetration(traj.positions, scene.radii, scene.box).max() < 0.25
    assert q.penetration(traj.positions, scene.radii).max() < 0.25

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
ROUGH_POS_TOL = 5e-3  # m; pymunk at 1,000 substeps against the closed form of DESIGN §1 (measured 1.5e-4–2.3e-4)
ROUGH_SPIN_TOL = 5e-3  # rad/s, and rad for the angles turned (measured 2e-5–3e-5 rad/s, 1e-4 rad)
MU_TOL = 1e-9  # effective μ of a sliding wall hit (measured to round-off)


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
    with pytest.raises(ValueError, match="'friction_rule' must be 'sqrt' or 'raw'"):
        PymunkSettings(friction_rule="square")
    with pytest.raises(ValueError, match="friction_rule"):
        settings_for("corrected", friction_rule=None)
    assert PRESETS["corrected"].friction_rule == "sqrt" and PRESETS["naive"].friction_rule == "raw"


# --- rough disks (DESIGN §1): friction μ and spin ω ------------------------------------------------

def _rough_pair(friction, spins):
    """The oblique binary hit of /work/shared/scenes/rough_oblique.json, with its μ and ω given."""
    return Scene([[-1.5, 0.0], [1.5, 0.45]], [[2.0, 0.0], [-1.0, 0.0]], [1.0, 2.5], [0.5, 0.4],
                 restitution=0.9, friction=friction, angular_velocities=spins)


def _rough_binary_closed_form(scene, steps):
    """Frames of one rough hit of two free disks, DESIGN §1 by hand: (pos, vel, ω, angle, regime).

    Contact time from the constant velocities, J_n of eq. 4, slip s = (v2 − v1)·t − ω1 r1 − ω2 r2,
    J_t = −sign(s) min(μ J_n, m_t |s|) on the second disk along t = (−n_y, n_x).
    """
    p, v, w = scene.positions, scene.velocities, scene.angular_velocities
    m, r, inertia, e, mu = scene.masses, scene.radii, scene.inertia, scene.restitution, scene.friction
    d, u, reach = p[1] - p[0], v[1] - v[0], r[0] + r[1]
    b, a, c = d @ u, u @ u, d @ d - reach**2
    t_hit = (-b - math.sqrt(b * b - a * c)) / a
    n = (d + u * t_hit) / reach
    tangent = np.array([-n[1], n[0]])
    jn = -(1 + e) * (u @ n) / (1 / m[0] + 1 / m[1])
    slip = u @ tangent - w[0] * r[0] - w[1] * r[1]
    m_t = 1 / (1 / m[0] + 1 / m[1] + r[0] ** 2 / inertia[0] + r[1] ** 2 / inertia[1])
    jt = -math.copysign(min(mu * jn, m_t * abs(slip)), slip)
    j = jn * n + jt * tangent
    v_after = v + np.array([-j / m[0], j / m[1]])
    w_after = w - r * jt / inertia
    assert (v_after[1] - v_after[0]) @ n > 0, "they separate: one hit only"
    t = np.arange(steps + 1)[:, None] * scene.dt
    before = t < t_hit
    pos = np.where(before[..., None], p + v * t[..., None], p + v * t_hit + v_after * (t - t_hit)[..., None])
    vel = np.where(before[..., None], v, v_after)
    spin = np.where(before, w, w_after)
    angle = np.where(before, w * t, w * t_hit + w_after * (t - t_hit))
    return pos, vel, spin, angle, "stick" if m_t * abs(slip) <= mu * jn else "slide"


@pytest.mark.parametrize("friction, spins, regime", [(0.4, [3.0, -1.0], "stick"),  # the shared scene
                                                     (0.2, [20.0, 5.0], "slide")])
def test_rough_oblique_hit_matches_closed_form(friction, spins, regime):
    scene = _rough_pair(friction, spins)
    pos, vel, spin, angle, found = _rough_binary_closed_form(scene, 50)
    assert found == regime
    traj = rollout(scene, 50, substeps=1000)
    assert traj.collisions == 1
    assert traj.angular_velocities.shape == traj.angles.shape == (51, 2)
    np.testing.assert_array_equal(traj.angular_velocities[0], spins)
    np.testing.assert_array_equal(traj.angles[0], 0.0)
    np.testing.assert_allclose(traj.positions, pos, rtol=0, atol=ROUGH_POS_TOL)
    np.testing.assert_allclose(traj.angular_velocities, spin, rtol=0, atol=ROUGH_SPIN_TOL)
    np.testing.assert_allclose(traj.angles, angle, rtol=0, atol=ROUGH_SPIN_TOL)
    spin_energy = 0.5 * (scene.inertia * traj.angular_velocities**2).sum(-1)
    energy = q.kinetic_energy(traj.velocities, scene.masses) + spin_energy
    assert energy[-1] < energy[0]  # e = 0.9 and friction: never rises


def test_rough_space_has_sqrt_mu_shapes_and_half_m_r2_moments():
    scene = Scene([[0, 0], [2, 0]], [[1, 0], [0, 0]], [1, 3], [0.5, 0.4], box=(-3, -3, 3, 3),
                  friction=0.36, angular_velocities=[2.0, -1.0])
    space, bodies, _ = build_space(scene, PRESETS["corrected"])
    np.testing.assert_allclose([b.moment for b in bodies], scene.inertia, rtol=1e-15)
    assert [b.angular_velocity for b in bodies] == [2.0, -1.0]
    assert {round(shape.friction, 15) for shape in space.shapes} == {0.6}  # disks and walls: sqrt(μ)
    naive_space, _, _ = build_space(scene, PRESETS["naive"])
    assert {shape.friction for shape in naive_space.shapes} == {0.36}  # the newcomer's μ per shape


@pytest.mark.parametrize("rule, expected", [("sqrt", 0.4), ("raw", 0.16)])
def test_rough_wall_hit_friction(rule, expected):
    """A disk sliding along a wall (v_t = 4 m/s against v_n = 1 m/s): walls get the rule too."""
    scene = Scene([[0, 0]], [[1, 4]], [1], [0.5], box=(-2, -20, 2, 20), friction=0.4)
    traj = rollout(scene, 25, friction_rule=rule)
    dv = traj.velocities[-1, 0] - traj.velocities[0, 0]
    assert traj.wall_collisions == 1
    assert abs(dv[1]) / abs(dv[0]) == pytest.approx(expected, abs=MU_TOL)


def test_spin_without_friction_turns_freely_and_moves_as_smooth():
    smooth = Scene([[0, 0], [2.5, 0.6]], [[2, 0], [0, 0]], [1, 2], [0.5, 0.5])
    spinning = Scene(smooth.positions, smooth.velocities, smooth.masses, smooth.radii,
                     angular_velocities=[3.0, -2.0])
    traj = rollout(spinning, 15)
    assert spinning.is_rough and traj.collisions == 1
    np.testing.assert_allclose(traj.angular_velocities, np.broadcast_to([3.0, -2.0], (16, 2)), rtol=0, atol=1e-12)
    np.testing.assert_allclose(traj.angles, np.outer(np.arange(16) * 0.1, [3.0, -2.0]), rtol=0, atol=1e-10)
    np.testing.assert_allclose(traj.positions, rollout(smooth, 15).positions, rtol=0, atol=1e-12)


@pytest.mark.parametrize("preset", ["corrected", "naive"])
def test_smooth_scene_unchanged_by_rough_fields_at_defaults(preset):
    free = _free_scenes(2, seed=4)
    boxed = sample_scenes(SamplerConfig(n_bodies=(5,), box=(-5, -5, 5, 5), steps=10), 2, 8)
    for scene in free + boxed:
        explicit = Scene(scene.positions, scene.velocities, scene.masses, scene.radii, scene.restitution,
                         scene.box, scene.steps, scene.dt, friction=0.0, angular_velocities=np.zeros(scene.n))
        a, b = rollout(scene, 10, preset), rollout(explicit, 10, preset)
        assert not explicit.is_rough and a.angular_velocities is None and a.angles is None
        assert b.angular_velocities is None and b.angles is None
        np.testing.assert_array_equal(a.positions, b.positions)
        np.testing.assert_array_equal(a.velocities, b.velocities)
        assert (a.collisions, a.wall_collisions) == (b.collisions, b.wall_collisions)
    space, bodies, _ = build_space(free[0], PRESETS[preset])
    assert all(shape.friction == PRESETS[preset].friction for shape in space.shapes)
    assert all(math.isinf(b.moment) != PRESETS[preset].rotation for b in bodies)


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

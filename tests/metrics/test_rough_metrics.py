"""DESIGN §6 for rough scenes: spin accuracy, the angular-momentum error and the spin's energy, against
hand-computed cases; smooth scenes score exactly as before."""
from __future__ import annotations

import numpy as np
import pytest

from pignn.benches.baselines import constant_velocity
from pignn.metrics.scores import CONSERVATION_TOL, SPIN_TOL, RolloutMetrics, aggregate, errors_from_arrays
from pignn.physics.scene import Scene, Trajectory

T = 4
SPIN_KEYS = ("spin_accuracy", "spin_error", "spin_accuracy_se", "angular_momentum_error",
             "angular_momentum_error_max", "angular_momentum_rate", "n_rough")


def rough_pair(box=None, spin=(2.0, 1.0), friction=0.3):
    """Two disks flying apart along x, off the origin in y (so each carries orbital angular momentum):
    m = (1, 2), r = (0.5, 1), I = (0.125, 1); p × v = (−1, −1) per unit mass."""
    return Scene(positions=[[0.0, 1.0], [-3.0, -1.0]], velocities=[[1.0, 0.0], [-1.0, 0.0]],
                 masses=[1.0, 2.0], radii=[0.5, 1.0], box=box, steps=T, friction=friction,
                 angular_velocities=spin)


def spun(traj, omega, dpos=0.0):
    """``traj`` with angular velocities ``omega`` (T+1, N) and positions moved by ``dpos``."""
    omega = np.asarray(omega, dtype=np.float64)
    return Trajectory(traj.positions + dpos, traj.velocities.copy(), traj.dt,
                      angular_velocities=omega, angles=np.cumsum(omega, axis=0) * traj.dt)


def held(scene):
    return np.tile(scene.angular_velocities, (T + 1, 1))


def test_spin_tolerance_is_the_design_one():
    assert SPIN_TOL == 0.1  # m/s of rim speed


def test_spin_accuracy_and_rim_error_on_a_hand_made_rollout():
    scene = rough_pair()
    truth = spun(constant_velocity(scene), held(scene))
    omega = held(scene).copy()
    omega[1:, 0] += 0.25  # body 0 (r = 0.5): rim error 0.125 m/s, a miss at every frame
    omega[1:3, 1] += 0.0625  # body 1 (r = 1): 0.0625 m/s, a hit at k = 1, 2 ...
    omega[3:, 1] += 0.5  # ... and 0.5 m/s, a miss at k = 3, 4
    m = aggregate([scene], [truth], [spun(truth, omega)])
    assert m["spin_accuracy"] == 2 / 8
    assert m["spin_error"] == (4 * 0.125 + 2 * 0.0625 + 2 * 0.5) / 8
    assert m["n_rough"] == 1 and m["spin_accuracy_2body"] == 2 / 8
    assert m["accuracy"] == 1.0 and m["momentum_error_max"] == 0.0  # the disks themselves are right


def test_a_prediction_without_spin_holds_the_initial_spin():
    scene = rough_pair()
    omega = held(scene)
    omega[2:, 0] = 2.5  # the truth's body 0 turns faster from k = 2: 0.25 m/s of rim speed off a held ω
    truth = spun(constant_velocity(scene), omega)
    m = aggregate([scene], [truth], [constant_velocity(scene)])  # no angular_velocities at all
    assert m["spin_accuracy"] == 5 / 8  # body 0 right at k = 1 only, body 1 at every frame
    assert m == aggregate([scene], [truth], [spun(truth, held(scene))])


def test_angular_momentum_error_on_a_hand_made_case():
    """ε_L = |ΔL| / (Σ m |p × v| + Σ I |ω|) = |−0.2 + 0.1| / (1 + 2 + 0.125·2 + 1·1)."""
    scene = rough_pair()
    truth = spun(constant_velocity(scene), held(scene))
    pred = spun(truth, held(scene) + [0.0, 0.1])  # body 1 spins 0.1 rad/s faster: ΔL = I₁ · 0.1 = +0.1
    pred.positions[1:, 0, 1] += 0.2  # body 0 0.2 m higher: m₀ (p × v) goes from −1 to −1.2, ΔL = −0.2
    m = aggregate([scene], [truth], [pred])
    assert m["angular_momentum_error"] == pytest.approx(0.1 / 4.25, rel=1e-12)
    assert m["angular_momentum_error_max"] == pytest.approx(0.1 / 4.25, rel=1e-12)
    assert m["angular_momentum_rate"] == 0.0 and 0.1 / 4.25 > CONSERVATION_TOL
    perfect = aggregate([scene], [truth], [spun(truth, held(scene))])
    assert perfect["angular_momentum_error_max"] == 0.0 and perfect["angular_momentum_rate"] == 1.0


def test_the_spins_energy_counts_in_the_energy_error():
    """E = ½ Σ m|v|² + ½ Σ I ω²: 1.5 + ½ (0.125·4 + 1·1) = 2.25 J at frame 0; ω₁ 1 → 1.0625 rad/s adds
    ½ · 1 · (1.0625² − 1) = 0.064453125 J, with the disks' own motion exact."""
    scene = rough_pair()
    truth = spun(constant_velocity(scene), held(scene))
    errors = errors_from_arrays(truth.positions, truth.velocities, truth.positions, truth.velocities,
                                scene.masses, scene.radii, None, truth.angular_velocities,
                                held(scene) + [0.0, 0.0625])
    np.testing.assert_allclose(errors["energy_error"], 0.064453125 / 2.25, rtol=1e-12)
    assert not errors["energy_ok"].any() and not errors["compliant"].any()
    assert errors["momentum_ok"].all() and errors["spin_ok"].all()  # right spin to 0.0625 m/s, wrong energy
    np.testing.assert_array_equal(errors["spin_err"], [[0.0, 0.0625]] * T)


def test_box_scenes_have_spin_but_no_angular_momentum_error():
    scene = rough_pair(box=(-10.0, -10.0, 10.0, 10.0))
    truth = spun(constant_velocity(scene), held(scene))
    m = aggregate([scene], [truth], [spun(truth, held(scene))])
    assert m["spin_accuracy"] == 1.0 and m["n_rough"] == 1
    assert not any(k.startswith("angular_momentum") for k in m)
    free = rough_pair()
    free_truth = spun(constant_velocity(free), held(free))
    both = aggregate([scene, free], [truth, free_truth], [truth, constant_velocity(free)])
    assert both["angular_momentum_rate"] == 1.0 and "angular_momentum_rate_box" not in both
    assert "angular_momentum_rate_free" in both and both["spin_accuracy_box"] == 1.0


def test_smooth_scenes_score_as_before_and_report_no_spin():
    smooth = Scene(positions=[[0.0, 1.0], [-3.0, -1.0]], velocities=[[1.0, 0.0], [-1.0, 0.0]],
                   masses=[1.0, 2.0], radii=[0.5, 1.0], steps=T)
    truth = constant_velocity(smooth)
    pred = Trajectory(truth.positions + 0.1, truth.velocities * 1.05, truth.dt)
    m = aggregate([smooth], [truth], [pred])
    assert not any(k.startswith(SPIN_KEYS) or k.endswith(("_rough", "_smooth")) for k in m)
    # a prediction that carries ω for a smooth truth: ignored
    assert aggregate([smooth], [truth], [spun(pred, np.ones((T + 1, 2)))]) == m
    # the same scene marked rough with no spin: the smooth numbers, and the spin metrics beside them
    still = rough_pair(spin=(0.0, 0.0))
    rough = aggregate([still], [spun(truth, np.zeros((T + 1, 2)))], [spun(pred, np.zeros((T + 1, 2)))])
    assert {k: v for k, v in rough.items() if not k.startswith(SPIN_KEYS) and not k.endswith("_rough")} == m
    assert rough["spin_accuracy"] == 1.0


def test_a_mixed_set_pools_spin_over_its_rough_scenes_and_groups_them():
    scene, smooth = rough_pair(), Scene(positions=[[0.0, 0.0], [3.0, 0.0], [0.0, 4.0]],
                                        velocities=[[-1.0, 0.0], [1.0, 0.0], [0.0, 1.0]],
                                        masses=[1.0, 1.0, 3.0], radii=[0.5, 0.5, 0.7], steps=T)
    truth, smooth_truth = spun(constant_velocity(scene), held(scene)), constant_velocity(smooth)
    omega = held(scene) + [0.25, 0.0]  # body 0: a miss at every frame
    smooth_pred = Trajectory(smooth_truth.positions + 0.2, smooth_truth.velocities, smooth_truth.dt)
    m = aggregate([scene, smooth], [truth, smooth_truth], [spun(truth, omega), smooth_pred])
    assert m["spin_accuracy"] == 0.5 and m["n_rough"] == 1 and m["n_scenes"] == 2
    assert m["n_scenes_rough"] == 1 and m["n_scenes_smooth"] == 1 and "spin_accuracy_smooth" not in m
    alone = aggregate([smooth], [smooth_truth], [smooth_pred])
    assert m["accuracy_smooth"] == alone["accuracy"] and m["energy_error_smooth"] == alone["energy_error"]
    assert m["accuracy_3body"] == alone["accuracy_3body"]


def test_rollout_metrics_equals_aggregate_on_rough_and_smooth_scenes():
    scene, smooth = rough_pair(), rough_pair(spin=(0.0, 0.0), friction=0.0)
    rng = np.random.default_rng(0)
    truths = [spun(constant_velocity(scene), held(scene) + rng.normal(0, 0.3, (T + 1, 2))),
              constant_velocity(smooth)]
    preds = [spun(truths[0], held(scene) + rng.normal(0, 0.3, (T + 1, 2)), dpos=0.05),
             Trajectory(truths[1].positions + 0.1, truths[1].velocities, truths[1].dt)]
    expected = aggregate([scene, smooth], truths, preds)
    cat = lambda trajs, attr: np.concatenate([getattr(t, attr) for t in trajs], axis=1)  # noqa: E731
    metric = RolloutMetrics()
    metric.update(cat(preds, "positions"), cat(preds, "velocities"), cat(truths, "positions"),
                  cat(truths, "velocities"), np.tile(scene.masses, 2), np.tile(scene.radii, 2),
                  np.repeat([0, 1], 2), None, 1.0,
                  true_spin=np.concatenate([truths[0].angular_velocities, np.zeros((T + 1, 2))], axis=1),
                  pred_spin=np.concatenate([preds[0].angular_velocities, np.zeros((T + 1, 2))], axis=1),
                  rough=[True, False])
    assert metric.compute() == expected
    with pytest.raises(ValueError, match="true_spin"):
        RolloutMetrics().update(preds[1].positions, preds[1].velocities, truths[1].positions,
                                truths[1].velocities, smooth.masses, smooth.radii, rough=True)


def test_non_finite_spin_is_a_diverged_rollout_and_bad_shapes_are_refused():
    scene = rough_pair()
    truth = spun(constant_velocity(scene), held(scene))
    omega = held(scene)
    omega[2:, 1] = np.nan
    m = aggregate([scene], [truth], [spun(truth, omega)])
    assert m["n_diverged"] == 1 and m["spin_accuracy"] == 5 / 8 and m["energy_error_max"] == np.inf
    with pytest.raises(ValueError, match="angular velocities"):
        errors_from_arrays(truth.positions, truth.velocities, truth.positions, truth.velocities,
                           scene.masses, scene.radii, None, truth.angular_velocities, held(scene)[:, :1])

"""DESIGN §6 metrics against hand-computed cases, and RolloutMetrics against aggregate."""
from __future__ import annotations

import warnings

import numpy as np
import pytest
import torch

from pignn.benches.baselines import constant_velocity, constant_velocity_batch
from pignn.metrics.scores import (ACCURACY_TAUS, CONSERVATION_TOL, HEADLINE_TAU, PENETRATION_TOL, RolloutMetrics,
                                aggregate, errors_from_arrays, pooled_share_se, scene_errors, valid_time)
from pignn.physics.scene import Scene, Trajectory, is_elastic


def two_apart(steps=10, box=None, restitution=1.0):
    """Two disks flying apart along x: no contact, ever. m = (1, 2), v = (+1, 0), (−1, 0)."""
    return Scene(positions=[[0.0, 0.0], [-3.0, 0.0]], velocities=[[1.0, 0.0], [-1.0, 0.0]],
                 masses=[1.0, 2.0], radii=[0.5, 1.0], restitution=restitution, box=box, steps=steps)


def copy(traj, dpos=0.0, vel_factor=None):
    v = traj.velocities.copy() if vel_factor is None else traj.velocities * vel_factor
    return Trajectory(traj.positions + dpos, v, traj.dt)


def test_thresholds_are_the_design_ones():
    assert ACCURACY_TAUS == (0.1, 0.25, 0.5, 1.0) and HEADLINE_TAU == 0.5
    assert CONSERVATION_TOL == 0.01 and PENETRATION_TOL == 0.05


def test_perfect_prediction_scores_one_and_zero_errors():
    scene = two_apart()
    truth = constant_velocity(scene)
    m = aggregate([scene], [truth], [copy(truth)])
    for key in ("accuracy", "accuracy@0.1", "accuracy@0.25", "accuracy@1.0", "compliance",
                "energy_rate", "momentum_rate", "valid_time"):
        assert m[key] == 1.0, key
    for key in ("ade_over_r", "fde_over_r", "energy_error", "energy_error_max", "momentum_error",
                "momentum_error_max", "penetration_max", "penetration_mean"):
        assert m[key] == 0.0, key
    assert m["n_scenes"] == 1 and m["n_diverged"] == 0


def test_offset_of_0_3_r_on_one_body_of_two():
    scene = two_apart()
    truth = constant_velocity(scene)
    pred = copy(truth)
    pred.positions[1:, 0, 1] += 0.3 * scene.radii[0]  # body 0, every predicted frame
    m = aggregate([scene], [truth], [pred])
    assert m["accuracy@0.1"] == 0.5 and m["accuracy@0.25"] == 0.5
    assert m["accuracy"] == 1.0 and m["accuracy@1.0"] == 1.0
    assert m["ade_over_r"] == pytest.approx(0.15) and m["fde_over_r"] == pytest.approx(0.15)
    assert m["valid_time"] == 1.0 and m["compliance"] == 1.0


def test_doubled_velocities_after_frame_k_give_the_hand_computed_energy_error():
    T, k = 10, 4
    scene = two_apart(steps=T)
    truth = constant_velocity(scene)
    pred = copy(truth)
    pred.velocities[k + 1:] *= 2.0  # frames k+1..T
    e = scene_errors(scene, truth, pred)
    # E(2v) = 4 E(v) = 4 E0, so ε_E = 3; P = 1·(1,0) + 2·(−1,0) = (−1, 0), Σ m|v| = 3, so ε_P = 1/3
    np.testing.assert_allclose(e["energy_error"], [0.0] * k + [3.0] * (T - k))
    np.testing.assert_allclose(e["momentum_error"], [0.0] * k + [1 / 3] * (T - k))
    m = aggregate([scene], [truth], [pred])
    assert m["energy_error"] == pytest.approx(3.0 * (T - k) / T)
    assert m["energy_error_max"] == pytest.approx(3.0)
    assert m["momentum_error"] == pytest.approx((T - k) / T / 3)
    assert m["energy_rate"] == m["momentum_rate"] == m["compliance"] == pytest.approx(k / T)
    assert m["accuracy"] == 1.0  # positions untouched


def test_penetration_of_disks_overlapping_by_0_1_m_with_min_radius_0_5():
    scene = two_apart(steps=3)
    truth = constant_velocity(scene)
    pred = copy(truth)
    pred.positions[2] = [[0.0, 0.0], [1.4, 0.0]]  # r = 0.5 and 1.0 at d = 1.4: overlap 0.1 m
    e = scene_errors(scene, truth, pred)
    np.testing.assert_allclose(e["penetration"], [0.0, 0.2, 0.0])
    assert e["compliant"].tolist() == [True, False, True]
    m = aggregate([scene], [truth], [pred])
    assert m["penetration_max"] == pytest.approx(0.2)
    assert m["penetration_mean"] == pytest.approx(0.2 / 3)


def test_wall_penetration_counts_in_a_box():
    scene = two_apart(steps=2, box=(-5.0, -5.0, 5.0, 5.0))
    truth = constant_velocity(scene)
    pred = copy(truth)
    pred.positions[1, 0] = [4.6, 0.0]  # r = 0.5, right wall at 5: 0.1 m past it
    e = scene_errors(scene, truth, pred)
    np.testing.assert_allclose(e["penetration"], [0.2, 0.0])


def test_valid_time_crosses_half_radius_at_frame_7_of_10():
    # convention: k* / T with k* the first (1-based) frame where err > 0.5 r; never -> T/T = 1
    scene = two_apart(steps=10)
    truth = constant_velocity(scene)
    pred = copy(truth)
    pred.positions[:, 1, 0] += 0.08 * scene.radii[1] * np.arange(11)  # 0.48 r at k=6, 0.56 r at k=7
    m = aggregate([scene], [truth], [pred])
    assert m["valid_time"] == pytest.approx(0.7)
    assert valid_time(np.zeros((10, 2))) == 1.0
    assert valid_time(np.full((10, 2), 0.5)) == 1.0  # exactly 0.5 r is still valid (err ≤ τ r)
    assert valid_time(np.full((10, 2), 0.6)) == pytest.approx(0.1)


def test_accuracy_pools_body_frames_not_scenes():
    good, bad = two_apart(), Scene(positions=[[0, 0], [3, 0], [6, 0], [9, 0]], velocities=np.zeros((4, 2)) + 1,
                                   masses=[1] * 4, radii=[0.5] * 4, steps=10)
    tg, tb = constant_velocity(good), constant_velocity(bad)
    m = aggregate([good, bad], [tg, tb], [copy(tg), copy(tb, dpos=10.0)])
    assert m["accuracy"] == pytest.approx(2 / 6)  # 2 good bodies of 6, not the scene mean 0.5
    assert m["accuracy_2body"] == 1.0 and m["accuracy_4body"] == 0.0
    assert m["valid_time"] == pytest.approx((1.0 + 0.1) / 2)  # scene mean


def test_standard_error_of_a_pooled_share_by_hand_and_against_a_bootstrap():
    # two scenes of one body-frame, one hit: share 1/2, SE = sqrt(2/1 · (1/4 + 1/4)) / 2 = 1/2
    assert pooled_share_se(np.array([1.0, 0.0]), np.array([1.0, 1.0])) == pytest.approx(0.5)
    assert pooled_share_se(np.array([3.0, 6.0]), np.array([5.0, 10.0])) == 0.0  # every scene at the same share
    assert np.isnan(pooled_share_se(np.array([1.0]), np.array([2.0])))  # one scene: no spread to see
    rng = np.random.default_rng(0)
    counts = rng.integers(50, 250, 200).astype(float)
    hits = rng.binomial(counts.astype(int), rng.uniform(0.3, 1.0, 200)).astype(float)
    boot = [hits[k].sum() / counts[k].sum() for k in (rng.integers(0, 200, 200) for _ in range(4000))]
    assert pooled_share_se(hits, counts) == pytest.approx(np.std(boot), rel=0.06)


def test_aggregate_reports_the_standard_errors_over_scenes():
    good, bad = two_apart(), two_apart()
    tg = constant_velocity(good)
    m = aggregate([good, bad], [tg, tg], [copy(tg), copy(tg, dpos=10.0)])
    assert m["accuracy"] == 0.5 and m["accuracy_se"] == pytest.approx(0.5)  # scene shares 1 and 0
    assert m["compliance_se"] == 0.0  # both scenes compliant on every frame (positions do not enter it)


def random_set(seed=0, n_scenes=9, steps=8):
    rng = np.random.default_rng(seed)
    scenes, truths, preds = [], [], []
    for s in range(n_scenes):
        n = (2, 3, 5)[s % 3]
        box = (-2.0, -3.0, 3.0 * n + 2.0, 3.0) if s % 2 else None
        scene = Scene(np.c_[3.0 * np.arange(n), np.zeros(n)], rng.normal(size=(n, 2)), rng.uniform(0.5, 5, n),
                      rng.uniform(0.2, 1.0, n), restitution=(1.0, 0.6)[s % 4 == 3], box=box, steps=steps)
        truth = constant_velocity(scene)
        noise = np.cumsum(rng.normal(scale=0.1, size=truth.positions.shape), axis=0)
        noise[0] = 0
        scenes.append(scene)
        truths.append(truth)
        scale = rng.uniform(0.98, 1.02, (steps + 1, n, 1))
        preds.append(Trajectory(truth.positions + noise, truth.velocities * scale))
    return scenes, truths, preds


def flat(trajs, scenes, attr):
    return np.concatenate([getattr(t, attr) for t in trajs], axis=1)


@pytest.mark.parametrize("as_torch", [True, False])
def test_rollout_metrics_equals_aggregate_on_random_data(as_torch):
    scenes, truths, preds = random_set()
    expected = aggregate(scenes, truths, preds)
    conv = (lambda a: torch.as_tensor(np.asarray(a, dtype=np.float64))) if as_torch else np.asarray
    metric = RolloutMetrics()
    for part in (slice(0, 4), slice(4, 9)):  # two validation batches
        sc, tr, pr = scenes[part], truths[part], preds[part]
        batch = np.repeat(np.arange(len(sc)), [s.n for s in sc])
        box = np.array([s.box if s.box is not None else [np.nan if as_torch else np.inf] * 4 for s in sc])
        metric.update(conv(flat(pr, sc, "positions")), conv(flat(pr, sc, "velocities")),
                      conv(flat(tr, sc, "positions")), conv(flat(tr, sc, "velocities")),
                      conv(np.concatenate([s.masses for s in sc])), conv(np.concatenate([s.radii for s in sc])),
                      conv(batch), conv(box), conv([s.restitution for s in sc]))
    assert metric.compute() == expected
    metric.reset()
    with warnings.catch_warnings():  # torchmetrics warns on compute() before update()
        warnings.simplefilter("ignore")
        assert metric.compute()["n_scenes"] == 0


def test_rollout_metrics_accepts_a_list_of_boxes_and_one_scene():
    scenes, truths, preds = random_set(n_scenes=2)
    metric = RolloutMetrics()
    batch = np.repeat([0, 1], [s.n for s in scenes])
    metric.update(flat(preds, scenes, "positions"), flat(preds, scenes, "velocities"),
                  flat(truths, scenes, "positions"), flat(truths, scenes, "velocities"),
                  np.concatenate([s.masses for s in scenes]), np.concatenate([s.radii for s in scenes]),
                  batch, [s.box for s in scenes], 1.0)
    assert metric.compute() == aggregate(scenes, truths, preds)
    single = RolloutMetrics()
    s, t, p = scenes[0], truths[0], preds[0]
    single.update(p.positions, p.velocities, t.positions, t.velocities, s.masses, s.radii)
    assert single.compute() == aggregate([s], [t], [p])
    single.update(p.positions, p.velocities, t.positions, t.velocities, s.masses, s.radii, diverged=True)
    assert single.compute()["n_diverged"] == 1 and single.compute()["n_scenes"] == 2


def test_group_keys_present_where_the_scenes_are():
    scenes, truths, preds = random_set()
    m = aggregate(scenes, truths, preds)
    for n in (2, 3, 5):
        for key in ("accuracy", "accuracy@0.1", "compliance", "energy_rate", "momentum_rate", "valid_time",
                    "n_scenes", "penetration_max", "ade_over_r", "fde_over_r"):
            assert f"{key}_{n}body" in m
    assert "accuracy_4body" not in m
    for g in ("elastic", "inelastic", "free", "box"):
        assert f"compliance_{g}" in m
    assert m["n_scenes_2body"] + m["n_scenes_3body"] + m["n_scenes_5body"] == m["n_scenes"] == 9
    assert m["n_scenes_free"] + m["n_scenes_box"] == 9
    elastic_only = aggregate([scenes[0]], [truths[0]], [preds[0]])
    assert "accuracy_elastic" in elastic_only and "accuracy_inelastic" not in elastic_only


@pytest.mark.parametrize("e, elastic", [(1.0, True), (1.0 - 1e-15, True), (1.0 - 1e-9, False), (0.9, False)])
def test_elastic_group_is_the_audits_rule(e, elastic):
    """One rule (physics.scene.is_elastic) for the metrics' groups and the audit's rows."""
    s = two_apart(restitution=e)
    truth = constant_velocity(s)  # the disks fly apart: no contact
    m = aggregate([s], [truth], [copy(truth)])
    assert ("n_scenes_elastic" in m) == elastic and ("n_scenes_inelastic" in m) == (not elastic)
    assert is_elastic(e) == elastic


def test_diverged_rollout_fails_every_threshold():
    scene = two_apart(steps=5)
    truth = constant_velocity(scene)
    pred = copy(truth)
    pred.positions[3:] = np.nan
    pred.velocities[3:] = np.inf
    m = aggregate([scene], [truth], [pred])
    assert m["n_diverged"] == 1
    assert m["accuracy"] == pytest.approx(4 / 10)
    assert m["compliance"] == pytest.approx(2 / 5)
    assert m["energy_error_max"] == np.inf and m["valid_time"] == pytest.approx(3 / 5)
    flagged = copy(truth)
    flagged.diverged = True
    assert aggregate([scene], [truth], [flagged])["n_diverged"] == 1


def test_shape_mismatch_is_refused():
    scene = two_apart(steps=4)
    truth = constant_velocity(scene)
    with pytest.raises(ValueError, match="shape"):
        errors_from_arrays(truth.positions, truth.velocities, truth.positions[:3], truth.velocities[:3],
                           scene.masses, scene.radii)


def test_constant_velocity_is_ballistic_and_batched_matches_single():
    scenes, _, _ = random_set(n_scenes=4, steps=6)
    for scene, traj in zip(scenes, constant_velocity_batch(scenes)):
        single = constant_velocity(scene)
        np.testing.assert_array_equal(traj.positions, single.positions)
        np.testing.assert_allclose(traj.positions[6], scene.positions + 0.6 * scene.velocities)
        np.testing.assert_array_equal(traj.velocities[-1], scene.velocities)
        assert traj.positions.shape == (7, scene.n, 2)

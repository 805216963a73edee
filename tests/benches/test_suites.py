"""DESIGN §6 suites: pile-up and crowded-box scenes, and the baseline columns of evaluate."""
import json

import numpy as np
import pytest

from pignn.benches.evaluate import evaluate_checkpoint, suite_scenes
from pignn.data.sampler import SamplerConfig, pileup_half_side, sample_scenes
from pignn.model.checkpoint import SHIPPED
from pignn.physics.exact import ExactSolver

PILEUP_NOISE = 0.05  # rad; the default aim noise of a pile-up
ANGLE_TOL = 1e-12  # rad; round-off of arctan2 on top of the drawn noise
CROWDED = SamplerConfig(n_bodies=(20,), radius=(0.2, 0.45), restitution=(0.8, 1.0), box=(-3.5, -3.5, 3.5, 3.5),
                        aim=0.0)
CROWDED_AREA = 7.0 * 7.0  # m²
# mean packing 20 π E[r²] / 49 m² with r ~ U(0.2, 0.45): E[r²] = (a² + ab + b²) / 3
CROWDED_PACKING = 20 * np.pi * (0.2**2 + 0.2 * 0.45 + 0.45**2) / 3 / CROWDED_AREA


@pytest.mark.parametrize("n", [8, 20])
def test_pileup_disks_aim_at_the_centre_and_lie_in_the_square(n):
    half = pileup_half_side(n)
    assert 2 * half == pytest.approx(3 + 2.2 * np.sqrt(n))
    for s in sample_scenes(SamplerConfig(n_bodies=(n,), layout="pileup"), 10, seed=3):
        assert s.n == n and s.box is None
        assert np.all(np.abs(s.positions) + s.radii[:, None] <= half)
        to_centre = np.arctan2(-s.positions[:, 1], -s.positions[:, 0])
        heading = np.arctan2(s.velocities[:, 1], s.velocities[:, 0])
        off = np.angle(np.exp(1j * (heading - to_centre)))  # wrapped to (-π, π]
        assert np.all(np.abs(off) <= PILEUP_NOISE + ANGLE_TOL)
        assert np.abs(off).max() > 0  # the noise is there


def test_same_seed_gives_identical_scenes():
    for cfg in (SamplerConfig(n_bodies=(10,), layout="pileup"), CROWDED):
        a, b = sample_scenes(cfg, 5, seed=11), sample_scenes(cfg, 5, seed=11)
        for x, y in zip(a, b):
            for field in ("positions", "velocities", "masses", "radii"):
                np.testing.assert_array_equal(getattr(x, field), getattr(y, field))
            assert x.restitution == y.restitution
        assert not np.array_equal(a[0].positions, sample_scenes(cfg, 1, seed=12)[0].positions)


def test_crowded_box_places_twenty_disks_without_overlap():
    scenes = sample_scenes(CROWDED, 50, seed=0)
    packing = [np.pi * float((s.radii ** 2).sum()) / CROWDED_AREA for s in scenes]
    # DESIGN §6 calls it "≈ 0.2": its r range gives 0.14 on average and 0.26 at most
    assert np.mean(packing) == pytest.approx(CROWDED_PACKING, abs=0.02)
    assert max(packing) <= 20 * np.pi * 0.45**2 / CROWDED_AREA
    for s in scenes:
        assert s.n == 20 and s.box == (-3.5, -3.5, 3.5, 3.5) and 0.8 <= s.restitution <= 1.0
        d = np.linalg.norm(s.positions[:, None] - s.positions[None], axis=-1)
        gap = d - s.radii[:, None] - s.radii[None]
        assert gap[np.triu_indices(s.n, 1)].min() > 0
        assert np.all(s.positions - s.radii[:, None] >= -3.5) and np.all(s.positions + s.radii[:, None] <= 3.5)


def test_pileup_contacts_chain_inside_one_frame():
    """The point of a pile-up: some frame resolves two or more pair contacts (the exact engine's counter)."""
    s = sample_scenes(SamplerConfig(n_bodies=(10,), layout="pileup"), 1, seed=0)[0]
    solver = ExactSolver(s.positions, s.velocities, s.masses, s.radii, s.restitution, s.box)
    per_frame = []
    for k in range(1, s.steps + 1):
        before = solver.pair_events
        solver.advance_to(k * s.dt)
        per_frame.append(solver.pair_events - before)
    assert max(per_frame) >= 2


@pytest.mark.parametrize("bad, message", [({"layout": "heap"}, "'layout' must be one of"),
                                          ({"layout": "pileup", "box": (0, 0, 9, 9)}, "free space"),
                                          ({"pileup_noise": -0.1}, "'pileup_noise'")])
def test_sampler_rejects_bad_layouts(bad, message):
    with pytest.raises(ValueError, match=message):
        SamplerConfig(**bad)


def test_suite_overrides_radius_and_rejects_unknown_keys():
    model_cfg = {"data": {"n_bodies": [2, 3], "mass": [0.5, 5.0], "radius": [0.2, 1.0], "speed": [0.5, 3.0],
                          "restitution": [1.0, 1.0], "steps": 10, "dt": 0.1}}
    scenes = suite_scenes(model_cfg, {"n_bodies": [20], "radius": [0.2, 0.45], "box": [-3.5, -3.5, 3.5, 3.5]},
                          3, seed=0)
    assert all(s.radii.max() <= 0.45 for s in scenes)
    with pytest.raises(ValueError, match="suites.x: unknown key 'radii'"):
        suite_scenes(model_cfg, {"radii": [0.2, 0.4]}, 3, seed=0, name="x")


SUITES = {"pileup_8": {"layout": "pileup", "n_bodies": [8], "steps": 5},
          "crowded": {"box": [-3.5, -3.5, 3.5, 3.5], "n_bodies": [20], "radius": [0.2, 0.45],
                      "restitution": [0.8, 1.0], "aim": 0.0, "steps": 5, "baseline_scenes": 2}}
BASELINE_KEYS = ("pymunk100_accuracy", "pymunk1000_accuracy", "chaos_floor_accuracy", "chaos_floor_valid_time")


@pytest.mark.skipif(not SHIPPED.is_file(), reason="no shipped checkpoint")
def test_evaluate_writes_the_baseline_columns(tmp_path):
    metrics = evaluate_checkpoint(None, tmp_path, SUITES, n_scenes=3, seed=0, test_split=False)
    saved = json.loads((tmp_path / "metrics.json").read_text())
    for suite in SUITES:
        assert 0.0 <= saved[f"{suite}/accuracy"] <= 1.0 and saved[f"{suite}/penetration_max"] >= 0
        for key in BASELINE_KEYS:
            assert 0.0 <= saved[f"{suite}/{key}"] <= 1.0
    assert metrics["pileup_8/baseline_scenes"] == 3 and metrics["crowded/baseline_scenes"] == 2
    # exact from 1e-6 m off, 5 frames: nothing can drift half a radius
    assert metrics["pileup_8/chaos_floor_accuracy"] == 1.0
    report = (tmp_path / "report.md").read_text()
    assert "pymunk1000_accuracy" in report and "first `baseline_scenes` scenes" in report


@pytest.mark.skipif(not SHIPPED.is_file(), reason="no shipped checkpoint")
def test_baselines_false_skips_them(tmp_path):
    metrics = evaluate_checkpoint(None, tmp_path, {"pileup_8": SUITES["pileup_8"]}, n_scenes=2, seed=0,
                                  test_split=False, baselines=False)
    assert "pileup_8/accuracy" in metrics
    assert not any(k.endswith(BASELINE_KEYS) for k in metrics)


def test_pileup_share_mixes_pile_ups_into_free_space_training_data():
    """data.pileup_share: that share of free-space scenes is a pile-up of pileup_n_bodies disks;
    0 leaves the stream exactly as it was."""
    from pignn.data.sampler import SamplerConfig, sample_scenes

    plain = sample_scenes(SamplerConfig(), 40, 0)
    same = sample_scenes(SamplerConfig(pileup_share=0.0), 40, 0)
    assert all(np.array_equal(a.positions, b.positions) for a, b in zip(plain, same))
    mixed = sample_scenes(SamplerConfig(pileup_share=0.5, pileup_n_bodies=(8,)), 200, 0)
    piles = [s for s in mixed if s.source == "sampler:pileup"]
    assert 70 < len(piles) < 130 and all(s.n == 8 for s in piles)
    with pytest.raises(ValueError, match="pileup_share"):
        SamplerConfig(pileup_share=1.5)

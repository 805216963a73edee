"""Every shipped checkpoint against an independent truth (the exact engine), on fixed seeded suites.

Each floor sits just under the value measured when the checkpoint was shipped, so a regression of a
model, of the kinematics it runs inside or of the frame solver fails here. The suites are small
(seconds) but cover the kinds DESIGN §6 names: aimed 2–5 disks, a 10 m box, an aimed pile-up,
a crowded box and inelastic scenes. Their seed is one no training split uses.
"""
from __future__ import annotations

import functools
import math
import warnings

import numpy as np
import pytest
import torch

from pignn.data.sampler import SamplerConfig, sample_scenes
from pignn.metrics.scores import aggregate
from pignn.model.checkpoint import SHIPPED, load_model, without_correction
from pignn.physics import quantities as q
from pignn.physics.engines import simulate

ELASTIC = (1.0, 1.0)
SUITES = {  # name -> (sampler, scenes)
    "aimed": (SamplerConfig(layout="aimed", restitution=ELASTIC), 16),
    "box": (SamplerConfig(n_bodies=(5,), box=(-5.0, -5.0, 5.0, 5.0), restitution=ELASTIC), 8),
    "pileup_10": (SamplerConfig(n_bodies=(10,), layout="aimed", restitution=ELASTIC), 6),
    "crowded_box": (SamplerConfig(n_bodies=(20,), radius=(0.2, 0.45), box=(-3.5, -3.5, 3.5, 3.5),
                                  restitution=(0.8, 1.0), aim=0.0), 4),
    "inelastic": (SamplerConfig(restitution=(0.5, 0.95)), 8),
}
SEED = 2026
# accuracy@0.5r against the exact engine, measured on these suites at shipping time, minus ~0.01
FLOORS = {
    # the learned PI-GNN (+experiment=shipped, ten stages, then pignn.refit; smooth and rough disks): measured 1.0,
    # 1.0, 1.0, 0.6342, 1.0 (the tenth stage before the refit: 0.715 in the crowded box, the smooth-only model before
    # it 0.6643; these four crowded scenes are chaotic, and pignn.evaluate's 200, README, compare them better:
    # 0.6931 against 0.7079)
    "pignn.ckpt": {"aimed": 0.99, "box": 0.99, "pileup_10": 0.99, "crowded_box": 0.62, "inelastic": 0.99},
    # the frame solver with its learned correction fitted to pymunk: measured 1.0, 0.998, 0.9667, 0.5182, 1.0
    "hybrid.ckpt": {"aimed": 0.99, "box": 0.99, "pileup_10": 0.955, "crowded_box": 0.505, "inelastic": 0.99},
    # the paper's own model (+experiment=paper_model, paper_model_finetune, paper_model_rollout, then
    # paper_model_conserve seven times, the last on 20,000 scenes, weight averages of that stage with
    # fine-tunes of it, and low-lr fine-tunes of those, README): measured 0.7718, 0.5515, 0.491, 0.1255, 0.5945
    "paper.ckpt": {"aimed": 0.76, "box": 0.54, "pileup_10": 0.48, "crowded_box": 0.12, "inelastic": 0.585},
    # +experiment=ablation_frame (no event loop): measured 0.9186, 0.8655, 0.7067, 0.2425, 0.6318
    "learned.ckpt": {"aimed": 0.905, "box": 0.855, "pileup_10": 0.695, "crowded_box": 0.23, "inelastic": 0.62},
}
PRETRAINED = SHIPPED.parent
# deepest overlap of the learned model, in the smaller radius, over every frame (issue 17 targets)
MAX_PENETRATION = {"aimed": 0.05, "box": 0.05, "inelastic": 0.05, "pileup_10": 0.25, "crowded_box": 0.25}
REDRAWN_CEILING = 0.70  # aimed accuracy of the shipped model with every weight redrawn: structure alone


@functools.lru_cache(maxsize=None)
def suite(name):
    cfg, count = SUITES[name]
    scenes = sample_scenes(cfg, count, SEED)
    return scenes, simulate(scenes, None, "exact")


def _score(model, name):
    scenes, truths = suite(name)
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)  # a diverged scene is a failure here
        preds = model.rollout(scenes)
    return aggregate(scenes, truths, preds), scenes, preds


needs_shipped = pytest.mark.skipif(not SHIPPED.is_file(), reason="no shipped checkpoint in this checkout")


@pytest.mark.parametrize("checkpoint, name", [(c, n) for c in FLOORS for n in FLOORS[c]])
def test_every_shipped_checkpoint_meets_its_floor_against_the_exact_engine(checkpoint, name):
    path = PRETRAINED / checkpoint
    if not path.is_file():
        pytest.skip(f"{checkpoint} is not shipped in this checkout")
    metrics, scenes, preds = _score(load_model(path), name)
    assert metrics["accuracy"] >= FLOORS[checkpoint][name], metrics["accuracy"]
    if checkpoint == "pignn.ckpt":
        worst = max(float(q.penetration(frame, s.radii)) for s, p in zip(scenes, preds) for frame in p.positions)
        assert worst <= MAX_PENETRATION[name], worst


@needs_shipped
def test_the_shipped_model_is_a_network_no_solver_decides_its_contacts():
    """load_model() is the learned model: redraw every weight (seed 0, N(0, 1/fan_in)) and the aimed
    suite falls below REDRAWN_CEILING; the kinematics it keeps cannot carry the result alone."""
    model = load_model()
    assert model.simulator.prior is False and model.config["model"]["kinematics"] == "events"
    trained, _, _ = _score(model, "aimed")
    g = torch.Generator().manual_seed(0)
    with torch.no_grad():
        for p in model.simulator.parameters():
            fan_in = p.shape[1] if p.dim() > 1 else p.numel()
            p.copy_(torch.randn(p.shape, generator=g, dtype=p.dtype) / math.sqrt(fan_in))
    redrawn, _, _ = _score(model, "aimed")
    assert redrawn["accuracy"] < REDRAWN_CEILING < trained["accuracy"], (redrawn["accuracy"], trained["accuracy"])


def test_the_hybrid_prior_alone_is_the_exact_engine_frame_by_frame():
    """without_correction(hybrid) really drops the correction: it then follows the exact engine to
    round-off on a pile-up (chains inside frames), frame by frame."""
    path = PRETRAINED / "hybrid.ckpt"
    if not path.is_file():
        pytest.skip("hybrid.ckpt is not shipped in this checkout")
    scenes, truths = suite("pileup_10")
    prior = without_correction(load_model(path))
    for s, t in zip(scenes[:2], truths[:2]):
        for k in range(0, s.steps, 5):
            one = prior.rollout(s.with_state_unchecked(t.positions[k], t.velocities[k]), steps=1)
            np.testing.assert_allclose(one.positions[1], t.positions[k + 1], atol=1e-9)
            np.testing.assert_allclose(one.velocities[1], t.velocities[k + 1], atol=1e-9)


# --- rough disks and the range of e (the shipped model covers smooth and rough disks, e in [0, 1]) ------------
ROUGH = dict(layout="aimed", friction=(0.05, 0.8), spin=2.0,
             mixture=((0.4, {"restitution": ELASTIC}), (0.6, {"restitution": (0.5, 1.0)})))  # DESIGN §6 rough
ROUGH_SUITES = {
    "rough_aimed": (SamplerConfig(**ROUGH), 12),
    "rough_pileup_10": (SamplerConfig(n_bodies=(10,), **ROUGH), 4),
    "rough_box": (SamplerConfig(n_bodies=(5,), box=(-5.0, -5.0, 5.0, 5.0), **ROUGH), 6),
}
# accuracy and spin accuracy of pignn.ckpt on these suites at shipping time (measured 1.0 / 0.9991, 0.9975 / 0.957,
# 0.994 / 1.0), minus ~0.01
ROUGH_FLOORS = {"rough_aimed": (0.99, 0.99), "rough_pileup_10": (0.985, 0.945),
                "rough_box": (0.984, 0.99)}


@functools.lru_cache(maxsize=None)
def rough_suite(name):
    cfg, count = ROUGH_SUITES[name]
    scenes = sample_scenes(cfg, count, SEED)
    return scenes, simulate(scenes, None, "exact")


@needs_shipped
@pytest.mark.parametrize("name", sorted(ROUGH_SUITES))
def test_the_shipped_model_meets_its_rough_floors(name):
    """Friction and spin against the exact rough engine: a response that ignores μ, or the slip's
    spin terms, loses the spins (and with them the positions after oblique contacts)."""
    scenes, truths = rough_suite(name)
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        preds = load_model().rollout(scenes)
    metrics = aggregate(scenes, truths, preds)
    accuracy, spin = ROUGH_FLOORS[name]
    assert metrics["accuracy"] >= accuracy and metrics["spin_accuracy"] >= spin, (
        metrics["accuracy"], metrics["spin_accuracy"])


def _head_on(e: float, m2: float, speed: float, box=None):
    from pignn import Scene

    return Scene([[-1.0, 0.0], [1.0, 0.0]], [[speed, 0.0], [-speed, 0.0]], [1.0, m2], [0.5, 0.5],
                 restitution=e, box=box, steps=20)


@needs_shipped
@pytest.mark.parametrize("m2, speed", [(1.0, 1.0), (3.0, 2.5), (0.3, 0.6)])
def test_at_e_zero_the_disks_do_not_bounce(m2, speed):
    """e = 0: the normal separation speed after the hit is at most 1 % of the approach speed."""
    traj = load_model().rollout(_head_on(0.0, m2, speed))
    separation = traj.velocities[-1, 1, 0] - traj.velocities[-1, 0, 0]
    assert abs(separation) <= 0.01 * 2 * speed, separation


@needs_shipped
@pytest.mark.parametrize("e", [0.25, 0.5, 0.75, 1.0])
def test_the_rebound_follows_e(e):
    """A head-on hit leaves at e times its approach speed (a response whose rebound ignores e fails)."""
    traj = load_model().rollout(_head_on(e, 2.0, 1.5))
    separation = traj.velocities[-1, 1, 0] - traj.velocities[-1, 0, 0]
    assert abs(separation - e * 3.0) <= 0.02 * 3.0, (separation, e * 3.0)


@needs_shipped
@pytest.mark.parametrize("friction", [0.05, 0.8])
def test_the_spins_after_an_oblique_hit_follow_the_friction(friction):
    """The same spinning oblique hit at low and high μ: the exact spins after it differ by 0.46 m/s at the
    rim, and the learned ones follow each to 0.1 m/s, so a response that ignores μ (the same spins at
    both) is 0.23 m/s off one of them at least. Measured on the shipped model: 0.005 at μ = 0.05 (a
    sliding contact; the tenth stage before the refit: 0.025), 2e-16 at μ = 0.8 (it sticks)."""
    from pignn import Scene

    scene = Scene([[-1.5, 0.0], [1.5, 0.45]], [[2.0, 0.0], [-1.0, 0.0]], [1.0, 2.5], [0.5, 0.4], restitution=0.9,
                  friction=friction, angular_velocities=[8.0, -2.0], steps=20)
    truth, pred = simulate(scene, 20, "exact"), load_model().rollout(scene)
    rim = np.abs(pred.angular_velocities[-1] - truth.angular_velocities[-1]) * scene.radii
    assert rim.max() <= 0.1, rim

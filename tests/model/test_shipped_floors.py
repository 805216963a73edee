"""Every shipped checkpoint against an independent truth (the exact engine), on fixed seeded suites.

Each floor sits just under the value measured when the checkpoint was shipped, so a 1 % regression
of the model, its prior or the frame solver fails here (issue 13). The suites are small (seconds)
but cover the kinds DESIGN §6 names: free 2–5 disks, a 10 m box, a pile-up and a crowded box.
"""
from __future__ import annotations

import functools
import warnings

import numpy as np
import pytest

from pignn.eval.metrics import aggregate
from pignn.model.checkpoint import SHIPPED, load_model, without_residual
from pignn.physics import quantities as q
from pignn.physics.engines import simulate
from pignn.physics.sampler import SamplerConfig, sample_scenes

SUITES = {  # name -> (sampler, scenes)
    "free": (SamplerConfig(), 16),
    "box": (SamplerConfig(n_bodies=(5,), box=(-5.0, -5.0, 5.0, 5.0)), 8),
    "pileup_10": (SamplerConfig(n_bodies=(10,), layout="pileup"), 6),
    "crowded_box": (SamplerConfig(n_bodies=(20,), radius=(0.2, 0.45), box=(-3.5, -3.5, 3.5, 3.5),
                                  restitution=(0.8, 1.0), aim=0.0), 4),
}
SEED = 2026
# accuracy@0.5r against the exact engine, measured on these suites at shipping time, minus 0.01
FLOORS = {
    "pignn.ckpt": {"free": 0.99, "box": 0.99, "pileup_10": 0.99, "crowded_box": 0.99},  # measured 1.0 each
    # the paper's own model, no prior (issue 11); measured 0.7035, 0.527, 0.2723, 0.1288
    "paper.ckpt": {"free": 0.69, "box": 0.51, "pileup_10": 0.26, "crowded_box": 0.11},
    # the impulse learned without the formula (issue 11: polar form, velocity_l1); measured 0.995, 0.8655,
    # 0.5287, 0.2425
    "learned.ckpt": {"free": 0.98, "box": 0.85, "pileup_10": 0.51, "crowded_box": 0.23},
}
PRETRAINED = SHIPPED.parent
MAX_PENETRATION = 0.05  # of the smaller radius (DESIGN §6 compliance bound), every suite, every frame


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


@pytest.mark.parametrize("checkpoint, name", [(c, n) for c in FLOORS for n in SUITES])
def test_every_shipped_checkpoint_meets_its_floor_against_the_exact_engine(checkpoint, name):
    path = PRETRAINED / checkpoint
    if not path.is_file():
        pytest.skip(f"{checkpoint} is not shipped in this checkout")
    metrics, scenes, preds = _score(load_model(path), name)
    assert metrics["accuracy"] >= FLOORS[checkpoint][name], metrics["accuracy"]
    if checkpoint == "pignn.ckpt":  # the frame solver never lets disks overlap
        worst = max(float(q.penetration(p.positions, s.radii).max()) for s, p in zip(scenes, preds))
        assert worst <= MAX_PENETRATION, worst


@needs_shipped
def test_crowded_box_rolls_50_frames_without_overlap_above_5_percent_of_r():
    """Issue 10: 20 disks in a 7 m box, 50 frames; before the frame solver disks went 2.2 r deep."""
    _, scenes, preds = _score(load_model(), "crowded_box")
    for s, p in zip(scenes, preds):
        assert p.positions.shape[0] == 51
        depth = [float(q.penetration(frame, s.radii)) for frame in p.positions]
        assert max(depth) <= MAX_PENETRATION, max(depth)


@needs_shipped
def test_the_prior_alone_is_the_exact_engine_frame_by_frame():
    """without_residual(model) must really drop the residual: it then follows the exact engine to
    round-off on a pile-up (chains inside frames), frame by frame."""
    scenes, truths = suite("pileup_10")
    prior = without_residual(load_model(residual=True))  # from a model whose correction is on
    for s, t in zip(scenes[:2], truths[:2]):
        for k in range(0, s.steps, 5):
            one = prior.rollout(s.moved_to(t.positions[k], t.velocities[k]), steps=1)
            np.testing.assert_allclose(one.positions[1], t.positions[k + 1], atol=1e-9)
            np.testing.assert_allclose(one.velocities[1], t.velocities[k + 1], atol=1e-9)


@needs_shipped
def test_the_shipped_default_is_its_prior_and_the_pymunk_residual_costs_accuracy_against_exact():
    """The shipped checkpoint runs its prior alone by default, because its residual, fitted to pymunk's
    contacts, is worse against the exact engine where contacts crowd (README, "The shipped model").
    Should a later checkpoint's residual stop costing accuracy, this test says it is time to ship it."""
    assert load_model().simulator.residual is False
    shipped, _, _ = _score(load_model(), "crowded_box")
    learned, _, _ = _score(load_model(residual=True), "crowded_box")
    assert learned["accuracy"] < shipped["accuracy"] - 0.05, (learned["accuracy"], shipped["accuracy"])

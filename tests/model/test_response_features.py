"""What the bounded response reads of a contact (``model/response.py``): its ratios in log scale too
(``model.response_features=log``), and how a plain-feature checkpoint carries over into them."""
import math
from dataclasses import fields, replace

import numpy as np
import pytest
import torch

from pignn import Scene
from pignn.model.api import PretrainedModel
from pignn.model.checkpoint import load_model, load_weights, read_checkpoint, upgraded
from pignn.model.event_simulator import EventSimulator
from pignn.model.response import (CONTACT_DIM, LOG_RATIO_CLIP, LOG_UNIT, MU_FLOOR, ContactResponse, log_features,
                                  with_log_inputs)
from pignn.model.spec import SimulatorSpec


def test_the_log_features_are_the_logs_of_the_contacts_ratios():
    approach = torch.tensor([1.0, 0.5, 2.0, 1.0], dtype=torch.float64)
    slip = torch.tensor([-0.25, 2.0, 0.0, 1e6], dtype=torch.float64)  # a/|s| = 4, 1/4, ∞ (no slip), 1e-6
    mu = torch.tensor([0.3, 0.0, 1.0, 0.05], dtype=torch.float64)
    e = torch.tensor([1.0, 0.0, 0.5, 0.9], dtype=torch.float64)
    x = log_features(approach, slip, mu, e) * LOG_UNIT
    ratio = [math.log(4.0), math.log(0.25), LOG_RATIO_CLIP, -LOG_RATIO_CLIP]  # both ends clipped
    expected = torch.tensor([ratio, [math.log(m + MU_FLOOR) for m in mu.tolist()], [math.log1p(v) for v in e.tolist()]],
                            dtype=torch.float64).T
    torch.testing.assert_close(x, expected, rtol=0, atol=1e-12)


def test_the_log_features_widen_only_the_bounded_heads_input():
    plain = ContactResponse(hidden=8, context=4, features="plain")
    log = ContactResponse(hidden=8, context=4, features="log")
    assert plain.head[0].in_features == CONTACT_DIM["bounded"] + 8
    assert log.head[0].in_features == CONTACT_DIM["bounded"] + 3 + 8
    free = ContactResponse(hidden=8, context=4, form="free", features="log")  # the free form has no slip: unchanged
    assert free.head[0].in_features == CONTACT_DIM["free"] + 8


def test_an_unknown_feature_set_is_refused_by_name():
    with pytest.raises(ValueError, match=r"model.response_features must be one of log, plain, got 'cubic'"):
        ContactResponse(features="cubic")


def test_widening_puts_zero_weights_on_the_new_inputs_only():
    w = torch.arange(2 * (CONTACT_DIM["bounded"] + 4), dtype=torch.float32).reshape(2, -1)
    out = with_log_inputs({"decoder.head.0.weight": w, "other": w})["decoder.head.0.weight"]
    at = CONTACT_DIM["bounded"]
    assert out.shape == (2, at + 3 + 4)
    assert torch.equal(out[:, :at], w[:, :at]) and torch.equal(out[:, at + 3:], w[:, at:])
    assert torch.count_nonzero(out[:, at:at + 3]) == 0


def _rough_scenes():
    return [Scene([[-1.5, 0.0], [1.5, 0.45]], [[2.0, 0.0], [-1.0, 0.0]], [1.0, 2.5], [0.5, 0.4], restitution=0.9,
                  friction=mu, angular_velocities=[8.0, -2.0], steps=12) for mu in (0.05, 0.6)]


def _plain_checkpoint(path) -> str:
    """A small event model with plain features and random weights, saved as a checkpoint."""
    torch.manual_seed(0)
    sim = EventSimulator(replace(SimulatorSpec.default(), hidden=16, layers=1, heads=2, response_features="plain"))
    with torch.no_grad():
        sim.decoder.head[-1].bias.copy_(torch.tensor([0.5, 0.3]))  # outputs inside the bounds, where a change shows
    cfg = {}
    for f in fields(sim.spec):
        section, key = f.metadata["key"].split(".")
        cfg.setdefault(section, {})[key] = getattr(sim.spec, f.name)
    torch.save({"hyper_parameters": {"cfg": cfg}, "state_dict": {f"sim.{k}": v for k, v in sim.state_dict().items()}},
               path)
    return str(path)


def test_a_plain_checkpoint_fine_tunes_into_log_features_starting_from_the_same_rollouts(tmp_path):
    path = _plain_checkpoint(tmp_path / "plain.ckpt")
    plain = load_model(path)
    sim = EventSimulator(replace(plain.simulator.spec, response_features="log"))
    load_weights(sim, path)
    assert torch.count_nonzero(sim.decoder.head[0].weight[:, CONTACT_DIM["bounded"]:][:, :3]) == 0
    scenes = _rough_scenes()
    before, after = plain.rollout(scenes), PretrainedModel.from_simulator(sim.eval()).rollout(scenes)
    assert any(np.abs(t.angular_velocities[-1] - t.angular_velocities[0]).max() > 0.1 for t in before)  # they touch
    for a, b in zip(before, after):  # float32 round-off of a longer sum, no more
        np.testing.assert_allclose(a.angular_velocities, b.angular_velocities, rtol=0, atol=1e-4)
        np.testing.assert_allclose(a.positions, b.positions, rtol=0, atol=1e-5)


def test_other_architecture_changes_are_still_refused(tmp_path):
    path = _plain_checkpoint(tmp_path / "plain.ckpt")
    wider = EventSimulator(replace(load_model(path).simulator.spec, hidden=32))
    with pytest.raises(ValueError, match="has another architecture"):
        load_weights(wider, path)


def test_a_checkpoint_from_before_the_key_reads_plain_features():
    cfg, _ = read_checkpoint(load_model().path)
    old = {**cfg, "model": {k: v for k, v in cfg["model"].items() if k != "response_features"}}
    assert upgraded(old)["model"]["response_features"] == "plain"
    assert SimulatorSpec.default().response_features == "log"  # new runs get them

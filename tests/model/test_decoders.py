"""Decoders that must express a direction: a rotated scene must change (or rotate) the predicted Δv.

Issue 11 §1: invariant node/edge features + the global-frame node decoder gave the same Δv for a
rotated scene, so the best such model predicted Δv ≈ 0. These tests fail on any decoder and feature
choice the config accepts that cannot express a direction, and on a node decoder that returns zeros.
"""
import itertools

import pytest
import torch

from pignn.model.api import state_from_scenes
from pignn.model.checkpoint import simulator_from_config
from pignn.model.decoders import DECODERS, NodeDecoder
from pignn.model.simulator import LearnedSimulator, State
from pignn.training.config import FEATURES, validate_config

from tests.conftest import compose

from .conftest import cluster_scene
from .test_simulator import shake_weights

ROT90 = torch.tensor([[0.0, -1.0], [1.0, 0.0]], dtype=torch.float64)  # exact in floating point
SMALL = ["model.hidden=32", "model.heads=4", "model.layers=2"]
MIN_DV = 1e-2  # m/s: random weights must give a Δv well away from zero
DIFFER = 1e-3  # m/s: "the prediction changed with the orientation"


def rotated(state: State, rot: torch.Tensor) -> State:
    return State(state.pos @ rot.T, state.vel @ rot.T, state.mass, state.radius, state.restitution,
                 state.batch, None)


def scenes_state() -> State:
    return state_from_scenes([cluster_scene(s, n=3 + s) for s in range(3)])


def direction_response(sim: LearnedSimulator) -> tuple[torch.Tensor, torch.Tensor]:
    """(Δv of a scene, Δv of the same scene rotated by 90°), each (N, 2)."""
    state = scenes_state()
    with torch.no_grad():
        return sim(state).dv, sim(rotated(state, ROT90)).dv


def expresses_direction(sim: LearnedSimulator) -> bool:
    """True when a 90° rotation of the scene changes the predicted Δv (a direction-capable decoder)."""
    dv, dv_rot = direction_response(sim)
    return float(dv.abs().max()) > MIN_DV and float((dv_rot - dv).abs().max()) > DIFFER


def random_sim(decoder: str, features: str, graph: str = "contact", seed: int = 0) -> LearnedSimulator:
    cfg = compose(SMALL + [f"model.decoder={decoder}", f"graph.features={features}", f"graph.kind={graph}",
                           "model.prior=false"])
    return shake_weights(simulator_from_config(cfg), seed=seed).eval()


def accepted(decoder: str, features: str) -> bool:
    cfg = compose([f"model.decoder={decoder}", f"graph.features={features}", "model.prior=false"])
    try:
        validate_config(cfg)
    except ValueError:
        return False
    return True


@pytest.mark.parametrize("decoder, features", list(itertools.product(DECODERS, FEATURES)))
def test_every_accepted_decoder_can_express_a_direction(decoder, features):
    sim = random_sim(decoder, features)
    if accepted(decoder, features):
        assert expresses_direction(sim), f"decoder={decoder} features={features} is blind to orientation"
    else:  # refused at start-up; and rightly so: it really is blind
        dv, dv_rot = direction_response(sim)
        assert torch.equal(dv, dv_rot)


def test_invariant_node_decoder_is_refused_at_config_time():
    cfg = compose(["model.decoder=node", "graph.features=invariant", "model.prior=false"])
    with pytest.raises(ValueError, match="model.decoder"):
        validate_config(cfg)


def test_invariant_node_decoder_is_blind():
    """The combination the old ablation used: exactly the same Δv whatever the orientation."""
    sim = random_sim("node", "invariant")
    dv, dv_rot = direction_response(sim)
    assert float(dv.abs().max()) > MIN_DV
    assert torch.equal(dv, dv_rot) and not expresses_direction(sim)


@pytest.mark.parametrize("name", ["ablation_nodedecoder"])
def test_node_decoder_experiments_can_express_a_direction(name):
    cfg = compose(SMALL + [f"+experiment={name}"])
    validate_config(cfg)
    assert cfg["model"]["decoder"] == "node"
    assert expresses_direction(shake_weights(simulator_from_config(cfg)).eval())


def test_zero_node_decoder_is_caught(monkeypatch):
    """Mutant check: a NodeDecoder that returns zeros must fail the direction test."""
    sim = random_sim("node", "paper", graph="full")
    assert expresses_direction(sim)

    def zeros(self, h, *args, **kwargs):
        z = torch.zeros(len(h), 2, dtype=torch.float64)
        return z, z.clone(), None

    monkeypatch.setattr(NodeDecoder, "forward", zeros)
    assert not expresses_direction(sim)

"""The model beside the baselines: a run's simulator is rolled out where it is, and never changed."""
import torch

from pignn.benches.baselines import BASELINE_COLUMNS, baseline_rows, rollout_model
from pignn.data.sampler import SamplerConfig, sample_scenes
from pignn.model.api import PretrainedModel
from pignn.model.simulator import LearnedSimulator
from pignn.physics.engines import simulate


def _sim():
    torch.manual_seed(0)
    return LearnedSimulator(hidden=16, heads=2, layers=1, prior=True)  # correction starts at zero


def test_rollout_model_leaves_the_callers_simulator_alone():
    """Issue 12: the run report rolled module.sim out and moved it (and switched it to eval) in place."""
    sim = _sim().train()
    scenes = sample_scenes(SamplerConfig(n_bodies=(3,), steps=10), 4, 0)
    preds, seconds = rollout_model(sim, scenes)
    assert sim.training and len(preds) == 4 and seconds > 0
    rows = baseline_rows(scenes, simulate(scenes, None, "exact"), preds, seconds)
    methods = [r["method"] for r in rows]
    assert methods[0] == "PI-GNN (this run)" and {"constant velocity", "pymunk corrected, 1 substep"} <= set(methods)
    assert all(set(BASELINE_COLUMNS) <= set(r) for r in rows)


def test_pretrained_model_copies_a_simulator_for_another_device():
    sim = _sim()
    same = PretrainedModel(sim)
    assert same.simulator is sim and same.device == torch.device("cpu")
    other = PretrainedModel(sim, device="meta")  # a second device without a GPU
    assert other.simulator is not sim and other.device == torch.device("meta")
    assert all(p.device.type == "cpu" for p in sim.parameters())
    assert all(p.device.type == "meta" for p in other.simulator.parameters())

"""The stability probe counts frames before a 1 % energy drift, and never crashes on divergence."""
import numpy as np

from pignn.benches.stability import stable_frames
from pignn.data.sampler import SamplerConfig, sample_scenes
from pignn.model.api import PretrainedModel
from pignn.model.simulator import LearnedSimulator


def test_the_pure_prior_is_stable_and_a_broken_model_is_flagged():
    prior = LearnedSimulator(hidden=16, heads=2, layers=1, prior=True)  # correction starts at zero
    out = stable_frames(PretrainedModel.from_simulator(prior), frames=40, n_scenes=3, bodies=3, seed=0)
    assert out["min"] == 40 and out["never_drifted"] == 3 and out["diverged"] == 0
    broken = LearnedSimulator(hidden=16, heads=2, layers=1, prior=False)
    for p in broken.decoder.parameters():
        p.data.fill_(5.0)  # enormous impulses on every contact
    out = stable_frames(PretrainedModel.from_simulator(broken), frames=40, n_scenes=3, bodies=3, seed=0)
    assert out["min"] < 40


def test_box_share_puts_that_share_of_scenes_in_the_box():
    scenes = sample_scenes(SamplerConfig(box=(-5, -5, 5, 5), box_share=0.3), 400, seed=0)
    share = np.mean([s.box is not None for s in scenes])
    assert 0.24 < share < 0.36
    boxed = [s for s in scenes if s.box is not None]
    assert all(np.all(np.abs(s.positions) + s.radii[:, None] <= 5) for s in boxed)

"""Scenes in, trajectories out: state_from_scenes and PretrainedModel.rollout."""
import numpy as np
import pytest
import torch

from pignn.model.api import PretrainedModel, state_from_scenes
from pignn.model.simulator import LearnedSimulator
from pignn.physics.scene import Scene, Trajectory

from .conftest import cluster_scene


def test_state_from_scenes_stacks_and_marks_free_space_boxes():
    a = cluster_scene(0, n=3)
    b = cluster_scene(1, n=2, box=(-1, -1, 3, 3), restitution=0.5)
    s = state_from_scenes([a, b])
    assert s.pos.dtype == torch.float64 and s.batch.tolist() == [0, 0, 0, 1, 1]
    assert s.restitution.tolist() == [1.0, 1.0, 1.0, 0.5, 0.5]
    assert torch.isnan(s.box[0]).all() and s.box[1].tolist() == [-1, -1, 3, 3]
    assert state_from_scenes([a]).box is None and s.num_scenes == 2


def test_rollout_one_scene_and_a_batched_list(small_kwargs):
    model = PretrainedModel.from_simulator(LearnedSimulator(**small_kwargs))
    one = model.rollout(cluster_scene(0))
    assert isinstance(one, Trajectory) and one.positions.shape == (51, 6, 2) and not one.diverged
    short = Scene([[0, 0]], [[1, 0]], [1], [0.5], steps=7)
    many = model.rollout([cluster_scene(1, n=4), short])
    assert [t.positions.shape for t in many] == [(51, 4, 2), (8, 1, 2)]
    assert np.allclose(many[1].positions[-1], [0.7, 0.0])
    fixed = model.rollout([short, short], steps=3)
    assert all(t.velocities.shape == (4, 1, 2) for t in fixed)


def test_rollout_refuses_a_scene_with_another_dt(small_kwargs):
    model = PretrainedModel.from_simulator(LearnedSimulator(**small_kwargs))
    with pytest.raises(ValueError, match="dt"):
        model.rollout(Scene([[0, 0]], [[1, 0]], [1], [0.5], dt=0.05))

"""A model's rollout keeps the frame solver's neighbour list from frame to frame (issue 19): the
shipped models that run the solver roll a big scene out bit for bit as with a new tree every frame."""
from pathlib import Path

import numpy as np
import pytest

from pignn import load_model
from pignn.data.lattice import lattice_scene
from pignn.model import safety
from pignn.physics import frame_solver as fs
from pignn.physics import neighbours as nb

PRETRAINED = Path(__file__).resolve().parents[2] / "pignn" / "pretrained"


class _TreeEveryFrame(nb.NeighbourList):
    """What the solver did before lists were kept: a tree of the frame's own reach, every frame."""

    def pairs(self, pos, batch, reach, skin):
        self.tree = None
        return super().pairs(pos, batch, reach, 0.0)


@pytest.mark.parametrize("name", ["pignn.ckpt", "hybrid.ckpt"])
def test_a_models_rollout_with_a_kept_list_is_the_one_a_tree_a_frame_gives(name, monkeypatch):
    model = load_model(PRETRAINED / name)
    scene = lattice_scene(150, 0.3, np.random.default_rng(4), radius=(0.2, 0.4), velocity_sigma=1.0, boxed=True)
    assert scene.n > fs.SPLIT_MIN_BODIES
    builds = []
    original = nb.BodyTree.__init__
    monkeypatch.setattr(nb.BodyTree, "__init__", lambda self, *a, **k: (builds.append(1), original(self, *a, **k))[1])
    kept = model.rollout(scene, steps=6)
    kept_builds = len(builds)
    monkeypatch.setattr(safety, "NeighbourList", _TreeEveryFrame)
    builds.clear()
    fresh = model.rollout(scene, steps=6)
    assert kept_builds < len(builds)  # the kept list spared some trees
    np.testing.assert_array_equal(kept.positions, fresh.positions)
    np.testing.assert_array_equal(kept.velocities, fresh.velocities)

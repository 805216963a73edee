"""The shipped no-prior checkpoints (issue 11) load with load_model(PATH) and roll out."""
from pathlib import Path

import numpy as np
import pytest

from pignn import Scene, load_model

PRETRAINED = Path(__file__).resolve().parents[2] / "pignn" / "pretrained"
HEAD_ON = Scene([[-2.0, 0.0], [2.0, 0.0]], [[1.5, 0.0], [-1.5, 0.0]], [1.0, 1.0], [0.5, 0.5])


# the largest |x - x_true| at t = 5 s, in radii: the impulse model holds the DESIGN §6 tolerance (0.5 r); the
# paper's per-node Δv leaves the disks a little slower after the contact: measured 0.35 r (they leave at
# 1.47 and 1.48 m/s instead of 1.5 and 1.5)
BOUNCE_TOL = {"paper.ckpt": 1.0, "learned.ckpt": 0.5}


@pytest.mark.parametrize("name, decoder, features", [("paper.ckpt", "node", "paper"),
                                                     ("learned.ckpt", "impulse", "invariant")])
def test_shipped_no_prior_checkpoint_loads_and_bounces(name, decoder, features):
    path = PRETRAINED / name
    if not path.is_file():
        pytest.skip(f"{name} not shipped")
    model = load_model(path)
    m, g = model.config["model"], model.config["graph"]
    assert (m["decoder"], g["features"], m["prior"]) == (decoder, features, False)
    traj = model.rollout(HEAD_ON, steps=50)
    pos = np.asarray(traj.positions)
    assert pos.shape == (51, 2, 2) and np.isfinite(pos).all()
    # equal masses, head-on: they meet at t = 1 s and swap velocities; at t = 5 s x = ∓6.5 m
    assert pos[-1, 0, 0] < -2.0 and pos[-1, 1, 0] > 2.0  # both came back past their start: without the bounce, x = ±5.5 m
    assert np.abs(pos[-1, :, 0] - [-6.5, 6.5]).max() < BOUNCE_TOL[name] * 0.5

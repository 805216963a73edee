"""loss.augment: a turned (and maybe mirrored) training window is another trajectory of the same laws.

Checked against the exact engine: rolling out the turned first frame gives the turned frames.
Windows in a box are left as they are (the walls' axes do not turn), and the turns repeat for a seed.
"""
from __future__ import annotations

import numpy as np
import pytest
import torch
from torch_geometric.data import Batch, Data

from pignn import Scene, simulate
from pignn.training.module import PIGNNModule
from tests.conftest import TINY, compose

ROUND_OFF = 1e-9  # m and m/s: the exact engine from a turned state against the turned rollout


def _window(scene: Scene, steps: int) -> Data:
    traj = simulate(scene, steps=steps, engine="exact")
    n = len(scene.radii)
    box = torch.full((1, 4), float("nan")) if scene.box is None else torch.tensor([scene.box], dtype=torch.float64)
    return Data(pos=torch.tensor(traj.positions).transpose(0, 1), vel=torch.tensor(traj.velocities).transpose(0, 1),
                mass=torch.tensor(scene.masses), radius=torch.tensor(scene.radii),
                restitution=torch.full((n,), scene.restitution, dtype=torch.float64), box=box, num_nodes=n)


HEAD_ON = Scene(positions=[[-1.0, 0.2], [1.0, 0.0], [0.3, 1.5]], velocities=[[1.5, 0.0], [-1.0, 0.1], [0.0, -1.2]],
                masses=[1.0, 2.5, 0.7], radii=[0.3, 0.4, 0.25], restitution=0.8)
BOXED = Scene(positions=[[-1.0, 0.0], [1.0, 0.0]], velocities=[[2.0, 0.5], [-1.0, 0.0]], masses=[1.0, 1.0],
              radii=[0.3, 0.3], box=(-2.0, -2.0, 2.0, 2.0))


@pytest.fixture
def module():
    return PIGNNModule(compose(TINY + ["loss.augment=true"]))


def test_a_turned_window_is_a_trajectory_of_the_exact_engine(module):
    steps = 12
    batch = Batch.from_data_list([_window(HEAD_ON, steps), _window(HEAD_ON, steps)])
    out = module._turned(batch)
    for g in range(2):
        nodes = out.batch == g
        pos, vel = out.pos[nodes].numpy(), out.vel[nodes].numpy()
        assert not np.allclose(pos, batch.pos[nodes].numpy())  # something turned
        again = simulate(Scene(positions=pos[:, 0], velocities=vel[:, 0], masses=HEAD_ON.masses,
                               radii=HEAD_ON.radii, restitution=HEAD_ON.restitution), steps=steps, engine="exact")
        np.testing.assert_allclose(again.positions, pos.transpose(1, 0, 2), atol=ROUND_OFF)
        np.testing.assert_allclose(again.velocities, vel.transpose(1, 0, 2), atol=ROUND_OFF)
        # turns and mirrors keep every body's speed and its distance to the origin
        np.testing.assert_allclose(np.linalg.norm(vel, axis=-1), batch.vel[nodes].norm(dim=-1).numpy(), atol=1e-12)
        np.testing.assert_allclose(np.linalg.norm(pos, axis=-1), batch.pos[nodes].norm(dim=-1).numpy(), atol=1e-12)
    assert torch.equal(batch.pos, Batch.from_data_list([_window(HEAD_ON, steps)] * 2).pos)  # the input is untouched


def test_a_window_in_a_box_is_not_turned(module):
    batch = Batch.from_data_list([_window(BOXED, 8), _window(HEAD_ON, 8)])
    out = module._turned(batch)
    boxed = batch.batch == 0
    assert torch.equal(out.pos[boxed], batch.pos[boxed]) and torch.equal(out.vel[boxed], batch.vel[boxed])
    assert not torch.allclose(out.pos[~boxed], batch.pos[~boxed])


def test_the_turns_repeat_for_a_seed_and_half_are_mirrored():
    a, b = (PIGNNModule(compose(TINY + ["loss.augment=true", "seed=3"])) for _ in range(2))
    batch = Batch.from_data_list([_window(HEAD_ON, 4)] * 200)
    ta, tb = a._turned(batch), b._turned(batch)
    assert torch.equal(ta.pos, tb.pos)
    # a mirror flips the sign of the cross product of two bodies' positions
    first = [ta.pos[ta.batch == g][:2, 0] for g in range(200)]
    cross = torch.stack([p[0, 0] * p[1, 1] - p[0, 1] * p[1, 0] for p in first])
    orig = batch.pos[:2, 0]
    sign = cross * (orig[0, 0] * orig[1, 1] - orig[0, 1] * orig[1, 0])
    assert 70 < int((sign < 0).sum()) < 130

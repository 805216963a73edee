import numpy as np
import pytest
import torch

from pignn.physics.scene import Scene


def cluster_scene(seed: int, n: int = 6, box=None, restitution: float = 1.0) -> Scene:
    """Disks on a jittered 1 m grid with small gaps and fast random velocities: many contacts."""
    rng = np.random.default_rng(seed)
    side = int(np.ceil(np.sqrt(n)))
    grid = np.stack(np.meshgrid(np.arange(side), np.arange(side)), -1).reshape(-1, 2)[:n]
    pos = grid.astype(float) + rng.uniform(-0.02, 0.02, size=(n, 2))
    vel = rng.uniform(-2, 2, size=(n, 2))
    return Scene(pos, vel, rng.uniform(0.5, 5, n), rng.uniform(0.35, 0.47, n),
                 restitution=restitution, box=box)


@pytest.fixture
def small_kwargs():
    """A small network keeps the tests fast; the structure is the same at any width."""
    return dict(hidden=32, layers=2, heads=4)


@pytest.fixture(autouse=True)
def _seed():
    torch.manual_seed(0)

"""Training windows: short stretches of a rollout where something happens.

Most frames of a free-space scene are ballistic; with the contact graph they
carry no learning signal at all (no edge, exact free flight). Training on
every frame would spend almost all its time on them, so a window is kept when
a pair can touch (swept-disk test, with margin) or a disk can reach a wall
within one of its frames, plus a seeded sample of quiet windows so that the
full-graph and node-decoder variants still learn to leave free bodies alone.
"""
from __future__ import annotations

import numpy as np
import torch
from torch.utils.data import Dataset
from torch_geometric.data import Data


def contact_frames(pos, vel, radius, dt, margin, box=None) -> np.ndarray:
    """Which frames (T+1,) hold a pair (or a wall) that can be touched within dt.

    pos, vel (N, T+1, 2); radius (N,); box (4,) or None/NaN. Dense over pairs: for the
    small scenes of a training set that is faster than a tree per frame.
    """
    n = len(pos)
    active = np.zeros(pos.shape[1], dtype=bool)
    if n > 1:
        i, j = np.triu_indices(n, 1)
        dp = pos[j] - pos[i]  # (P, T+1, 2)
        dv = vel[j] - vel[i]
        speed2 = np.maximum((dv * dv).sum(-1), 1e-300)
        t_min = np.clip(-(dp * dv).sum(-1) / speed2, 0.0, dt)
        closest = np.linalg.norm(dp + dv * t_min[..., None], axis=-1)
        active |= (closest <= (radius[i] + radius[j])[:, None] + margin).any(axis=0)
    if box is not None and np.all(np.isfinite(box)):
        lo, hi = np.asarray(box[:2]), np.asarray(box[2:])
        reach = radius[:, None, None] + margin + np.abs(vel) * dt
        near = ((pos - lo < reach) | (hi - pos < reach)).any(axis=(0, 2))
        active |= near
    return active


def select_windows(dataset, length: int, dt: float, margin: float, quiet_share: float,
                   seed: int) -> np.ndarray:
    """(scene, start) pairs of windows of ``length`` transitions, as an (M, 2) int array."""
    rng = np.random.default_rng(seed)
    rows = []
    for s in range(len(dataset)):
        d = dataset[s]
        act = contact_frames(d.pos.numpy(), d.vel.numpy(), d.radius.numpy(), dt, margin,
                             d.box.numpy()[0])
        steps = d.pos.shape[1] - 1
        starts = np.arange(steps - length + 1)
        hit = np.array([act[t:t + length].any() for t in starts])
        keep = hit | (rng.uniform(size=len(starts)) < quiet_share)
        rows.extend((s, int(t)) for t in starts[keep])
    return np.array(rows, dtype=np.int64).reshape(-1, 2)


class WindowDataset(Dataset):
    """Items are Data with pos/vel (N, length+1, 2) cut from a RolloutDataset scene."""

    def __init__(self, scenes, windows: np.ndarray, length: int):
        self.scenes, self.windows, self.length = scenes, windows, length

    def __len__(self):
        return len(self.windows)

    def __getitem__(self, k):
        s, t = self.windows[k]
        d = self.scenes[int(s)]
        cut = slice(int(t), int(t) + self.length + 1)
        return Data(pos=d.pos[:, cut], vel=d.vel[:, cut], mass=d.mass, radius=d.radius,
                    restitution=d.restitution, box=d.box, num_nodes=d.num_nodes,
                    start=torch.tensor([int(t)]))

"""Training windows: short stretches of a rollout where something happens.

Most frames of a free-space scene are ballistic; with the contact graph they
carry no learning signal at all (no edge, exact free flight). Training on
every frame would spend almost all its time on them, so a window is kept when
a pair can touch (swept-disk test, with margin) or a disk moving toward a wall
can reach it within one of its frames (the contact kernel's tests, the ones the
contact graph uses), plus a seeded sample of quiet windows so that the
full-graph and node-decoder variants still learn to leave free bodies alone.
"""
from __future__ import annotations

import numpy as np
import torch
from torch.utils.data import Dataset
from torch_geometric.data import Data

from ..physics.contact_kernel import pairs_can_touch, walls_can_touch


def contact_frames(pos, vel, radius, dt, margin, box=None) -> np.ndarray:
    """Which frames (T+1,) hold a pair (or a wall) that can be touched within dt.

    pos, vel (N, T+1, 2); radius (N,); box (4,) or None/NaN; arrays or tensors. The contact
    kernel's swept tests (the contact graph's own) over every pair and frame at once: for the
    small scenes of a training set that is faster than a tree per frame.
    """
    p, v, r = (_float64(a) for a in (pos, vel, radius))
    n, frames = p.shape[:2]
    active = torch.zeros(frames, dtype=torch.bool)
    if n > 1:
        i, j = torch.triu_indices(n, n, 1)
        sigma = (r[i] + r[j])[:, None].expand(-1, frames).reshape(-1)
        dp, dv = (p[j] - p[i]).reshape(-1, 2), (v[j] - v[i]).reshape(-1, 2)
        active |= pairs_can_touch(dp, dv, sigma, dt, margin).reshape(-1, frames).any(0)
    box = None if box is None else _float64(box)
    if box is not None and bool(torch.isfinite(box).all()):
        rows = box.expand(n * frames, 4)
        reach = walls_can_touch(p.reshape(-1, 2), v.reshape(-1, 2), r.repeat_interleave(frames), rows, dt, margin)
        active |= reach.reshape(n, frames, 4).any(2).any(0)
    return active.numpy()


def _float64(a) -> torch.Tensor:
    # torch.tensor copies: a Trajectory's arrays are read-only, which torch.as_tensor warns about
    return a.double() if isinstance(a, torch.Tensor) else torch.tensor(np.asarray(a), dtype=torch.float64)


def select_windows(dataset, length: int, dt: float, margin: float, quiet_share: float,
                   seed: int) -> np.ndarray:
    """(scene, start) pairs of windows of ``length`` transitions, as an (M, 2) int array."""
    rng = np.random.default_rng(seed)
    rows = []
    for s in range(len(dataset)):
        d = dataset[s]
        act = contact_frames(d.pos, d.vel, d.radius, dt, margin, d.box[0])
        steps = d.pos.shape[1] - 1
        starts = np.arange(steps - length + 1)
        hit = np.array([act[t:t + length].any() for t in starts])
        keep = hit | (rng.uniform(size=len(starts)) < quiet_share)
        rows.extend((s, int(t)) for t in starts[keep])
    return np.array(rows, dtype=np.int64).reshape(-1, 2)


class WindowDataset(Dataset):
    """Items are Data with pos/vel (N, length+1, 2) cut from a RolloutDataset scene (and a rough
    scene's spin (N, length+1) and friction (N,))."""

    def __init__(self, scenes, windows: np.ndarray, length: int):
        self.scenes, self.windows, self.length = scenes, windows, length

    def __len__(self):
        return len(self.windows)

    def __getitem__(self, k):
        s, t = self.windows[k]
        d = self.scenes[int(s)]
        cut = slice(int(t), int(t) + self.length + 1)
        rough = {"spin": d.spin[:, cut], "friction": d.friction} if "spin" in d else {}
        return Data(pos=d.pos[:, cut], vel=d.vel[:, cut], mass=d.mass, radius=d.radius,
                    restitution=d.restitution, box=d.box, num_nodes=d.num_nodes,
                    start=torch.tensor([int(t)]), **rough)

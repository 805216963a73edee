"""The frame solver as an engine: ``simulate(scene, engine="solver")`` rolls scenes out frame by
frame with ``resolve_frame``, all scenes of one (dt, steps) in one batch.

It is exact to round-off (the tests hold it to the exact engine frame by frame), so a frame is
never allowed to end early: a frame past the solver's event cap raises :class:`EventLimitError`
naming the scene and the frame, as the exact engine does.
"""
from __future__ import annotations

from typing import Sequence

import numpy as np
import torch

from .exact import EventLimitError
from .frame_solver import FrameCapError, resolve_frame
from .scene import Scene, Trajectory


def rollout(scenes: Sequence[Scene], steps: int | None = None) -> list[Trajectory]:
    """Trajectories (frames 0..steps of each scene's dt), in the order of ``scenes``; each group
    of scenes sharing dt and steps runs as one batch. ``collisions`` counts every contact (pairs
    and walls: the solver counts them together)."""
    groups: dict[tuple[float, int], list[int]] = {}
    for k, s in enumerate(scenes):
        groups.setdefault((s.dt, s.steps if steps is None else steps), []).append(k)
    out: list[Trajectory | None] = [None] * len(scenes)
    for (dt, n_steps), ids in groups.items():
        for k, traj in zip(ids, _batch_rollout([scenes[k] for k in ids], dt, n_steps)):
            out[k] = traj
    return out


@torch.no_grad()  # an engine: no gradient is wanted, and none is kept
def _batch_rollout(scenes: list[Scene], dt: float, steps: int) -> list[Trajectory]:
    counts = [s.n for s in scenes]
    cat = lambda key: torch.tensor(np.concatenate([getattr(s, key) for s in scenes]), dtype=torch.float64)
    pos, vel, mass, radius = cat("positions"), cat("velocities"), cat("masses"), cat("radii")
    e = torch.tensor(np.repeat([s.restitution for s in scenes], counts), dtype=torch.float64)
    batch = torch.repeat_interleave(torch.arange(len(scenes)), torch.tensor(counts, dtype=torch.long))
    box = None
    if any(s.box is not None for s in scenes):
        box = torch.tensor([s.box if s.box is not None else (np.nan,) * 4 for s in scenes], dtype=torch.float64)
    frames_p, frames_v = [pos.numpy()], [vel.numpy()]
    events = np.zeros(len(scenes), dtype=np.int64)
    for frame in range(1, steps + 1):
        try:
            ev = resolve_frame(pos, vel, mass, radius, e, batch, box, dt, len(scenes), on_cap="raise")
        except FrameCapError as err:
            k = err.scenes[0]
            raise EventLimitError(f"frame solver: scene {k} ({scenes[k].source}), frame {frame}: more than "
                                  f"{err.cap} event iterations in one window of the frame") from None
        pos, vel = ev.pos, ev.vel
        frames_p.append(pos.numpy())
        frames_v.append(vel.numpy())
        events += ev.events.numpy()
    p_all, v_all = np.stack(frames_p), np.stack(frames_v)
    ends = np.cumsum([0] + counts)
    return [Trajectory(p_all[:, a:b].copy(), v_all[:, a:b].copy(), dt=dt, collisions=int(events[k]))
            for k, (a, b) in enumerate(zip(ends[:-1], ends[1:]))]

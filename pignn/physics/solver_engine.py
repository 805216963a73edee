"""The frame solver as an engine: ``simulate(scenes, engine="solver")``.

Every scene of the list is rolled out in one batch, frame by frame, with
:func:`frame_solver.resolve_frame` (paper eq. 4 at every contact, chains in time order): the
exact engine's answer to round-off, in torch, for many scenes at once. No network is involved.
A batch with a rough scene (friction or spin) is solved rough: eq. 4 and Coulomb friction at every
contact, and each rough scene's trajectory gains its angular velocities and angles.
A frame is never allowed to end early: past the solver's event cap it raises
:class:`~pignn.physics.exact.EventLimitError` naming the scene and the frame, as the exact engine does.
"""
from __future__ import annotations

from typing import Sequence

import numpy as np
import torch

from .exact import EventLimitError
from .frame_solver import FrameCapError, resolve_frame
from .neighbours import NeighbourList
from .scene import Scene, Trajectory, stack_boxes, stack_scenes, stack_spins

CHUNK = 4096  # scenes per batch: bounds memory for long .jsonl inputs


def rollout(scenes: Sequence[Scene], steps: Sequence[int]) -> list[Trajectory]:
    """One trajectory per scene, ``steps[k]`` frames for scene k; all scenes share one dt each chunk.
    ``collisions`` counts every contact (pairs and walls: the solver counts them together)."""
    out: list[Trajectory] = []
    for lo in range(0, len(scenes), CHUNK):
        out.extend(_chunk(list(scenes[lo:lo + CHUNK]), list(steps[lo:lo + CHUNK]), lo))
    return out


@torch.inference_mode()  # no gradient leaves an engine; ~20 % less per-op overhead than no_grad
def _chunk(scenes: list[Scene], steps: list[int], first: int) -> list[Trajectory]:
    dts = {s.dt for s in scenes}
    if len(dts) > 1:  # one batch advances one clock: split by dt
        return [t for dt in sorted(dts) for t in rollout([s for s in scenes if s.dt == dt],
                                                         [k for s, k in zip(scenes, steps) if s.dt == dt])]
    pos, vel, mass, radius, batch = (torch.as_tensor(a) for a in stack_scenes(scenes))
    e = mass.new_tensor(np.array([s.restitution for s in scenes]))[batch]
    boxes = stack_boxes(scenes)
    box = None if boxes is None else torch.as_tensor(boxes)
    rough = stack_spins(scenes)
    spin, friction = (None, None) if rough is None else (torch.as_tensor(a) for a in rough)
    ps, vs, events = [pos], [vel], torch.zeros(len(scenes), dtype=torch.long)
    spins, angles = [spin], [None if spin is None else torch.zeros_like(spin)]
    neighbours = NeighbourList()  # a big scene's candidate pairs, kept from frame to frame
    for frame in range(1, max(steps) + 1):
        try:
            ev = resolve_frame(ps[-1], vs[-1], mass, radius, e, batch, box, scenes[0].dt, len(scenes),
                               on_cap="raise", neighbours=neighbours, spin=spins[-1], friction=friction)
        except FrameCapError as err:
            k = err.scenes[0]
            raise EventLimitError(f"frame solver: scene {first + k} ({scenes[k].source}), frame {frame}: more "
                                  f"than {err.cap} event iterations in one window of the frame") from None
        ps.append(ev.pos)
        vs.append(ev.vel)
        if spin is not None:
            spins.append(ev.spin)
            angles.append(angles[-1] + ev.turn)
        events += ev.events * (frame <= torch.tensor(steps))
    p, v = torch.stack(ps).numpy(), torch.stack(vs).numpy()
    w, th = (None, None) if spin is None else (torch.stack(spins).numpy(), torch.stack(angles).numpy())
    bounds = np.concatenate([[0], np.cumsum([s.n for s in scenes])])
    return [Trajectory(p[: k + 1, a:b].copy(), v[: k + 1, a:b].copy(), dt=s.dt, collisions=int(c),
                       angular_velocities=w[: k + 1, a:b].copy() if s.is_rough else None,
                       angles=th[: k + 1, a:b].copy() if s.is_rough else None)
            for s, k, a, b, c in zip(scenes, steps, bounds[:-1], bounds[1:], events.tolist())]

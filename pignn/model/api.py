"""The user-facing side of the learned simulator: scenes in, trajectories out.

    model = PretrainedModel.from_simulator(sim)
    traj = model.rollout(scene)                 # Trajectory
    trajs = model.rollout(scenes, steps=50)     # list of Trajectory, one batched rollout
"""
from __future__ import annotations

import copy
from typing import Sequence

import numpy as np
import torch

from ..physics.scene import Scene, Trajectory, stack_boxes, stack_scenes, stack_spins
from .simulator import LearnedSimulator, State

ROLLOUT_CHUNK = 4096  # scenes per batched rollout; bounds memory for long .jsonl inputs


def state_from_scenes(scenes: Sequence[Scene], device="cpu", rough: bool = False) -> State:
    """Stack scenes into one batched :class:`State` (float64; box rows NaN for free space); with spin
    and friction when a scene is rough, or for every batch with ``rough`` (a disk-turning model)."""
    scenes = list(scenes)
    if not scenes:
        raise ValueError("state_from_scenes: no scenes given")
    pos, vel, mass, radius, batch = (torch.as_tensor(a, device=device) for a in stack_scenes(scenes))
    pos, vel, mass, radius = (t.to(torch.float64) for t in (pos, vel, mass, radius))
    restitution = torch.tensor([s.restitution for s in scenes], dtype=torch.float64, device=device)[batch]
    boxes = stack_boxes(scenes)
    box = None if boxes is None else torch.as_tensor(boxes, device=device)
    spins = stack_spins(scenes)
    if spins is None and rough:
        spins = (np.zeros(len(pos)), np.zeros(len(pos)))
    spin, friction = (None, None) if spins is None else (torch.as_tensor(a, device=device) for a in spins)
    return State(pos=pos, vel=vel, mass=mass, radius=radius, restitution=restitution, batch=batch.long(), box=box,
                 spin=spin, friction=friction)


def device_of(module: torch.nn.Module) -> torch.device:
    """Where a module's weights live (CPU for a module without any)."""
    for tensor in (*module.parameters(), *module.buffers()):
        return tensor.device
    return torch.device("cpu")


class PretrainedModel:
    """A trained :class:`LearnedSimulator` behind the Python API of DESIGN §7.

    The caller's simulator is never changed: on ``device`` (default: where its weights already
    are) it is used as it is; for another device a copy is moved there. Rollouts run without
    gradients, so the simulator's train/eval mode does not matter here.
    """

    def __init__(self, simulator: LearnedSimulator, device=None):
        here = device_of(simulator)
        want = here if device is None else torch.device(device)
        if want.type != here.type or want.index not in (None, here.index):  # "cuda" matches cuda:0
            simulator, here = copy.deepcopy(simulator).to(want).eval(), want
        self.simulator, self.device = simulator, here

    @classmethod
    def from_simulator(cls, simulator: LearnedSimulator, device=None) -> "PretrainedModel":
        return cls(simulator, device)

    @property
    def dt(self) -> float:
        return self.simulator.dt

    def rollout(self, scene: Scene | Sequence[Scene], steps: int | None = None, *, all_spins: bool = False
                ) -> Trajectory | list[Trajectory]:
        """Roll one scene (→ Trajectory) or a list (→ list, batched) for ``steps`` frames
        (default: each scene's own ``steps``). ``Trajectory.diverged`` marks scenes the model
        stopped trusting. Raises ValueError for a scene whose dt differs from the model's.

        Spins (``angular_velocities``, ``angles``) come for rough scenes; ``all_spins=True`` gives a
        disk-turning model's spins for smooth scenes too: its learned response is frictionless only as
        nearly as training made it, so a smooth disk may turn a little, and the energy with ½ I ω² is
        the one that cannot rise."""
        if isinstance(scene, Scene):
            return self.rollout([scene], steps, all_spins=all_spins)[0]
        scenes = list(scene)
        if steps is not None and (isinstance(steps, bool) or not isinstance(steps, int) or steps <= 0):
            raise ValueError(f"steps must be a positive integer, got {steps!r}")
        for s in scenes:
            if abs(s.dt - self.dt) > 1e-12:
                raise ValueError(f"{s.source}: field 'dt' is {s.dt:g} s but the model was trained "
                                 f"with dt = {self.dt:g} s")
        out: list[Trajectory] = []
        for k in range(0, len(scenes), ROLLOUT_CHUNK):
            out.extend(self._rollout_chunk(scenes[k:k + ROLLOUT_CHUNK], steps, all_spins))
        return out

    @torch.inference_mode()  # the trajectories leave as NumPy: no autograd bookkeeping at all
    def _rollout_chunk(self, scenes: list[Scene], steps: int | None, all_spins: bool = False) -> list[Trajectory]:
        want = [s.steps if steps is None else steps for s in scenes]
        state = state_from_scenes(scenes, self.device, self.simulator.turns_disks)
        frames = self.simulator.rollout_frames(state, max(want))
        pos, vel = frames.pos.cpu().numpy(), frames.vel.cpu().numpy()
        spin = None if frames.spin is None else frames.spin.cpu().numpy()
        angle = None if frames.angle is None else frames.angle.cpu().numpy()
        bounds = np.concatenate([[0], np.cumsum([s.n for s in scenes])])
        spins = lambda x, s, t, a, b: x[: t + 1, a:b].copy() if x is not None and (s.is_rough or all_spins) else None
        return [Trajectory(pos[: t + 1, a:b].copy(), vel[: t + 1, a:b].copy(), dt=self.dt, diverged=bool(d),
                           angular_velocities=spins(spin, s, t, a, b), angles=spins(angle, s, t, a, b))
                for s, t, a, b, d in zip(scenes, want, bounds[:-1], bounds[1:], frames.diverged.tolist())]

"""The frame solver as an engine: ``simulate(scenes, engine="solver")``.

Every scene of the list is rolled out in one batch, frame by frame, with
:func:`frame_solver.resolve_frame` (paper eq. 4 at every contact, chains in time order): the
exact engine's answer to round-off, in torch, for many scenes at once. No network is involved.
A batch with a rough scene (friction or spin) is solved rough: eq. 4 and Coulomb friction at every
contact, and each rough scene's trajectory gains its angular velocities and angles.
A frame is never allowed to end early: past the solver's event cap it raises
:class:`~pignn.physics.exact.EventLimitError` naming the scene and the frame, as the exact engine does.

The engine runs the compiled path (``compiled_loop.py``, numba) when numba is installed: the same
frames to round-off (``tests/physics/test_compiled_loop.py``), one call per batch of small scenes and
one per frame of a big one. ``rollout(..., compiled=False)`` (or ``COMPILED = False``) asks for the
torch frame solver, the path gradients go through; without numba that is the path, with no error.
"""
from __future__ import annotations

from typing import Sequence

import numpy as np
import torch

from . import frame_solver
from .event_loop import TANGENT_ROUND_OFF
from .exact import APPROACH_TOL, EventLimitError
from .frame_solver import SPLIT_MIN_BODIES, FrameCapError, resolve_frame
from .neighbours import NeighbourList
from .scene import Scene, Trajectory, stack_boxes, stack_scenes, stack_spins

try:
    from . import compiled_loop
except ImportError:  # numba missing: the torch path, with no error
    compiled_loop = None

CHUNK = 4096  # scenes per batch: bounds memory for long .jsonl inputs
COMPILED = compiled_loop is not None  # the default path; False: always the torch frame solver


def rollout(scenes: Sequence[Scene], steps: Sequence[int], compiled: bool = True) -> list[Trajectory]:
    """One trajectory per scene, ``steps[k]`` frames for scene k; all scenes share one dt each chunk.
    ``collisions`` counts every contact (pairs and walls: the solver counts them together).
    ``compiled``: the compiled path where numba is there and ``COMPILED`` holds; False: the torch one."""
    chunk = _compiled_chunk if compiled and COMPILED else _chunk
    out: list[Trajectory] = []
    for lo in range(0, len(scenes), CHUNK):
        out.extend(chunk(list(scenes[lo:lo + CHUNK]), list(steps[lo:lo + CHUNK]), lo))
    return out


@torch.inference_mode()  # no gradient leaves an engine; ~20 % less per-op overhead than no_grad
def _chunk(scenes: list[Scene], steps: list[int], first: int) -> list[Trajectory]:
    if len({s.dt for s in scenes}) > 1:  # one batch advances one clock: split by dt
        return _by_dt(scenes, steps, first, compiled=False)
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


def _by_dt(scenes: list[Scene], steps: list[int], first: int, compiled: bool) -> list[Trajectory]:
    """A chunk whose scenes ask for several dt, as one rollout per dt, back in the chunk's order."""
    out: list[Trajectory | None] = [None] * len(scenes)
    for dt in sorted({s.dt for s in scenes}):
        mine = [k for k, s in enumerate(scenes) if s.dt == dt]
        for k, traj in zip(mine, rollout([scenes[k] for k in mine], [steps[k] for k in mine], compiled)):
            out[k] = traj
    return out


def _compiled_chunk(scenes: list[Scene], steps: list[int], first: int) -> list[Trajectory]:
    """The compiled path: every small scene in one call, each big one a call per frame."""
    if len({s.dt for s in scenes}) > 1:
        return _by_dt(scenes, steps, first, compiled=True)
    out: list[Trajectory | None] = [None] * len(scenes)
    over: list[tuple[int, int, str]] = []  # (frame, scene, what) of each scene past its cap
    cap = frame_solver.MAX_EVENTS_PER_FRAME  # read here: the torch path's cap, wherever it is set
    sizes = [len(s.positions) for s in scenes]
    small = [k for k, n in enumerate(sizes) if n <= SPLIT_MIN_BODIES]
    if small:
        trajs, capped = _small_batch([scenes[k] for k in small], [steps[k] for k in small], cap)
        out = _placed(out, small, trajs)
        # a small scene's frame is one window, one contact an iteration: the torch path's words hold
        over += [(f, small[k], f"{cap} event iterations in one window of the frame")
                 for k, f in enumerate(capped) if f >= 0]
    for k, (s, n) in enumerate(zip(scenes, sizes)):
        if n > SPLIT_MIN_BODIES:
            out[k], frame, big_cap = _big_scene(s, steps[k], cap)
            if frame >= 0:
                over.append((frame, k, f"{big_cap} contacts in the frame"))
    if over:  # the first frame any scene overran, as the torch path stops there
        frame, k, what = min(over)
        raise EventLimitError(f"frame solver: scene {first + k} ({scenes[k].source}), frame {frame}: more than {what}")
    return out


def _placed(out: list, where: list[int], items: list) -> list:
    for k, item in zip(where, items):
        out[k] = item
    return out


def _small_batch(scenes: list[Scene], steps: list[int], cap: int) -> tuple[list[Trajectory], np.ndarray]:
    """Small scenes, all frames in one compiled call; and per scene the frame it overran its cap (−1: none).
    Each trajectory's arrays are views of one block per scene (no copies: the batch's marshalling is
    most of its cost at 5 disks a scene)."""
    pos, vel, mass, radius, _ = stack_scenes(scenes)
    counts = np.array([s.n for s in scenes])
    starts = np.concatenate([[0], np.cumsum(counts)])
    k = np.array(steps, np.int64)
    rows = np.concatenate([[0], np.cumsum((k + 1) * counts)])
    e = np.repeat([s.restitution for s in scenes], counts).astype(np.float64)
    boxes = stack_boxes(scenes)
    box = np.full((len(scenes), 4), np.nan) if boxes is None else boxes
    spin = np.concatenate([s.angular_velocities for s in scenes]).astype(np.float64)
    friction = np.array([s.friction for s in scenes], np.float64)
    # Scene.is_rough for the whole batch at once (friction, or any spin)
    rough = (friction > 0) | (np.maximum.reduceat(np.abs(spin), starts[:-1]) > 0 if len(spin) else False)
    p, v, w, a, events, capped = compiled_loop.small_rollout(
        pos, vel, spin, mass, radius, e, np.repeat(friction, counts), box, starts, k, rows, scenes[0].dt,
        bool(rough.any()), cap, APPROACH_TOL, TANGENT_ROUND_OFF)
    trajs = []
    for s, n, f, lo, hi, c, r in zip(scenes, counts.tolist(), steps, rows[:-1].tolist(), rows[1:].tolist(),
                                     events.tolist(), rough.tolist()):
        trajs.append(Trajectory(p[lo:hi].reshape(f + 1, n, 2), v[lo:hi].reshape(f + 1, n, 2), dt=s.dt, collisions=c,
                                angular_velocities=w[lo:hi].reshape(f + 1, n) if r else None,
                                angles=a[lo:hi].reshape(f + 1, n) if r else None))
    return trajs, capped


def _big_scene(s: Scene, steps: int, cap: int) -> tuple[Trajectory, int, int]:
    """One big scene, a compiled call per frame (its event schedule and neighbour list kept between them);
    the frame it overran its cap (−1: none) and that cap: ``cap`` per SPLIT_MIN_BODIES bodies (the torch
    path caps each of a big scene's clusters, of at most that many bodies, at ``cap``)."""
    cap = cap * -(-s.n // SPLIT_MIN_BODIES)
    n, rough = s.n, s.is_rough
    p, v = np.empty((steps + 1, n, 2)), np.empty((steps + 1, n, 2))
    w, a = np.empty((steps + 1, n)), np.zeros((steps + 1, n))
    p[0], v[0], w[0] = s.positions, s.velocities, s.angular_velocities
    state = compiled_loop.BigState(p[0], v[0], w[0], np.ascontiguousarray(s.masses, np.float64),
                                   np.ascontiguousarray(s.radii, np.float64), s.restitution, s.friction,
                                   np.full(4, np.nan) if s.box is None else np.array(s.box, np.float64), rough)
    events = 0
    for f in range(1, steps + 1):
        count = state.frame(s.dt, cap, APPROACH_TOL, TANGENT_ROUND_OFF, p[f], v[f], w[f], a[f])
        events += count
        if count >= cap:
            return Trajectory(p, v, dt=s.dt), f, cap
    return Trajectory(p, v, dt=s.dt, collisions=events, angular_velocities=w if rough else None,
                      angles=a if rough else None), -1, cap

"""Reference predictors that every learned model must beat, and the table that sets a model beside them."""
from __future__ import annotations

import time
from typing import Sequence

import numpy as np

from ..metrics.scores import aggregate
from ..model.api import PretrainedModel
from ..physics.engines import simulate
from ..physics.scene import Scene, Trajectory, stack_scenes

BASELINE_COLUMNS = ("method", "accuracy", "compliance", "energy_rate", "momentum_error", "ms_per_scene")


def _ballistic(pos: np.ndarray, vel: np.ndarray, steps: int, dt: float):
    """positions p0 + v t and constant velocities, both (steps+1, N, 2)."""
    t = dt * np.arange(steps + 1)[:, None, None]
    return pos[None] + t * vel[None], np.repeat(vel[None], steps + 1, axis=0)


def constant_velocity(scene: Scene | Sequence[Scene], steps: int | None = None):
    """Ballistic rollout p(t) = p(0) + v(0) t that ignores every contact and wall.

    Returns a :class:`Trajectory` with positions, velocities (steps+1, N, 2), or a list of
    them for a list of scenes. ``steps`` defaults to ``scene.steps``.
    """
    if not isinstance(scene, Scene):
        return constant_velocity_batch(scene, steps)
    steps = scene.steps if steps is None else int(steps)
    pos, vel = _ballistic(scene.positions, scene.velocities, steps, scene.dt)
    return Trajectory(pos, vel, scene.dt, collisions=0)


def constant_velocity_batch(scenes: Sequence[Scene], steps: int | None = None) -> list[Trajectory]:
    """:func:`constant_velocity` for many scenes in one vectorised pass (scenes sharing steps and dt)."""
    scenes = list(scenes)
    if not scenes:
        return []
    steps_of = {s.steps if steps is None else int(steps) for s in scenes}
    dts = {s.dt for s in scenes}
    if len(steps_of) > 1 or len(dts) > 1:  # mixed horizons: one pass per scene
        return [constant_velocity(s, steps) for s in scenes]
    pos, vel, _, _, index = stack_scenes(scenes)
    P, V = _ballistic(pos, vel, steps_of.pop(), dts.pop())
    bounds = np.cumsum([0] + [s.n for s in scenes])
    return [Trajectory(P[:, a:b].copy(), V[:, a:b].copy(), s.dt, collisions=0)
            for s, a, b in zip(scenes, bounds[:-1], bounds[1:])]


def rollout_model(simulator, scenes):
    """Trajectories of a LearnedSimulator for a list of Scenes (batched, where its weights are), and
    seconds taken. The simulator is not moved or changed (it may be a training run's ``module.sim``)."""
    t0 = time.perf_counter()
    preds = PretrainedModel.from_simulator(simulator).rollout(scenes)
    return preds, time.perf_counter() - t0


def baseline_rows(scenes, truths, model_preds, model_seconds, simulator=None) -> list[dict]:
    """The model beside constant velocity, the 1-substep pymunk engine, the frame solver and the exact engine on the
    same scenes; with ``simulator`` (one with a prior and a correction) also its prior alone, so that
    every report says what the learned correction adds on this truth."""
    rows = []

    def add(name, preds, seconds):
        m = aggregate(scenes, truths, preds)
        rows.append({"method": name, **{k: m.get(k) for k in BASELINE_COLUMNS[1:-1]},
                     "ms_per_scene": 1e3 * seconds / len(scenes)})

    add("PI-GNN (this run)", model_preds, model_seconds)
    if simulator is not None and getattr(simulator, "prior", False) and getattr(simulator, "correction", False):
        preds, seconds = rollout_model(simulator.without_correction(), scenes)
        add("its prior alone (frame solver, no network)", preds, seconds)
    t0 = time.perf_counter()
    add("constant velocity", constant_velocity_batch(scenes), time.perf_counter() - t0)
    t0 = time.perf_counter()
    add("pymunk corrected, 1 substep", simulate(scenes, None, "pymunk", substeps=1), time.perf_counter() - t0)
    t0 = time.perf_counter()
    add("frame solver (engine, batched)", simulate(scenes, None, "solver"), time.perf_counter() - t0)
    t0 = time.perf_counter()
    add("exact engine (hard disks)", simulate(scenes, None, "exact"), time.perf_counter() - t0)
    return rows

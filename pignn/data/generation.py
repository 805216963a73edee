"""Roll seeded scenes out with a ground-truth engine, in parallel worker processes.

The output of one split is a dict of flat NumPy arrays (bodies of all scenes
concatenated, ``ptr`` marking where each scene starts), so it can be written
to one ``.npz`` and loaded without pickles:

    pos (B, T+1, 2), vel (B, T+1, 2), mass (B,), radius (B,)     B = bodies in all scenes
    ptr (S+1,), restitution (S,), box (S, 4) (NaN rows: free space), collisions (S,)
    spin (B, T+1), angle (B, T+1), friction (S,)    only when a scene of the split is rough (zeros for its
                                                    smooth ones)
"""
from __future__ import annotations

import multiprocessing as mp
from dataclasses import dataclass

import numpy as np
from tqdm.auto import tqdm

from ..physics.engines import simulate
from .sampler import STREAMS, SamplerConfig, sample_scenes

CHUNK = 50  # scenes per worker task: large enough to amortise process hand-off


@dataclass(frozen=True)
class SplitSpec:
    sampler: SamplerConfig
    count: int
    seed: int
    split: str
    engine: str
    substeps: int


def _engine_options(spec: SplitSpec) -> dict:
    return {"substeps": spec.substeps} if spec.engine.startswith("pymunk") else {}


def _roll_chunk(args):
    spec, start, count = args
    scenes = sample_scenes(spec.sampler, count, [spec.seed, STREAMS[spec.split]], start=start)
    trajs = simulate(scenes, spec.sampler.steps, spec.engine, **_engine_options(spec))
    return scenes, trajs


def generate_split(spec: SplitSpec, workers: int = 1, progress: bool = True) -> dict:
    """Sample ``spec.count`` scenes and roll them out; deterministic whatever ``workers`` is."""
    tasks = [(spec, s, min(CHUNK, spec.count - s)) for s in range(0, spec.count, CHUNK)]
    bar = tqdm(total=spec.count, desc=f"generate {spec.split} ({spec.engine})", unit="scene",
               disable=not progress, leave=False)
    parts = []
    if workers > 1 and len(tasks) > 1:
        with mp.get_context("fork").Pool(workers) as pool:
            for part in pool.imap(_roll_chunk, tasks):  # imap keeps the order: bit-identical output
                parts.append(part)
                bar.update(len(part[0]))
    else:
        for task in tasks:
            parts.append(_roll_chunk(task))
            bar.update(len(parts[-1][0]))
    bar.close()
    scenes = [s for part in parts for s in part[0]]
    trajs = [t for part in parts for t in part[1]]
    return pack(scenes, trajs)


def pack(scenes, trajs) -> dict:
    counts = np.array([s.n for s in scenes])
    nan_box = np.full(4, np.nan)
    rough = {}
    if any(s.is_rough for s in scenes):  # a smooth split keeps today's arrays, and its cache stays valid
        frames = lambda x: np.concatenate([np.zeros((s.n, t.steps + 1)) if getattr(t, x) is None else getattr(t, x).T
                                           for s, t in zip(scenes, trajs)])
        rough = {"spin": frames("angular_velocities"), "angle": frames("angles"),
                 "friction": np.array([s.friction for s in scenes])}
    return {
        "pos": np.concatenate([t.positions.transpose(1, 0, 2) for t in trajs]),
        "vel": np.concatenate([t.velocities.transpose(1, 0, 2) for t in trajs]),
        "mass": np.concatenate([s.masses for s in scenes]),
        "radius": np.concatenate([s.radii for s in scenes]),
        "ptr": np.concatenate([[0], np.cumsum(counts)]),
        "restitution": np.array([s.restitution for s in scenes]),
        "box": np.stack([nan_box if s.box is None else np.array(s.box) for s in scenes]),
        "collisions": np.array([-1 if t.collisions is None else t.collisions for t in trajs]),
        **rough,
    }

"""How long a learned rollout stays physical: frames before the energy of an elastic scene drifts.

    python -m pignn.stability [checkpoint=PATH] [frames=2000] [scenes=32] [bodies=5] [correction=false]

Elastic box scenes are the hard case: in free space bodies fly apart and stop
colliding, so any model looks stable. Each scene is rolled out for ``frames``
frames (40× the training horizon by default) and scored by the first frame at
which |E(k) − E(0)| / E(0) exceeds ``ENERGY_DRIFT_TOL``.
"""
from __future__ import annotations

import time

import numpy as np

from ..data.sampler import STREAMS, SamplerConfig, sample_scenes
from ..physics.quantities import kinetic_energy

ENERGY_DRIFT_TOL = 0.01  # the "drifts more than 1 %"
BOX = (-5.0, -5.0, 5.0, 5.0)  # m


def stable_frames(model, frames: int, n_scenes: int, bodies: int, seed: int) -> dict:
    """Per-scene frames before a 1 % energy drift (``frames`` if never), and a summary, for ``n_scenes``
    scenes of ``bodies`` disks drawn from ``seed`` (the defaults: ``conf/cli/stability.yaml``)."""
    cfg = SamplerConfig(n_bodies=(bodies,), box=BOX, steps=frames)
    scenes = sample_scenes(cfg, n_scenes, [seed, STREAMS["stability"]])
    t0 = time.perf_counter()
    preds = model.rollout(scenes, steps=frames)
    seconds = time.perf_counter() - t0
    firsts = []
    for s, p in zip(scenes, preds):
        e = kinetic_energy(p.velocities, s.masses)
        drift = np.abs(e - e[0]) / e[0]
        bad = np.flatnonzero(~(drift <= ENERGY_DRIFT_TOL))  # NaN counts as drifted
        first = int(bad[0]) if bad.size else frames
        if p.diverged:  # held at its last good state from the frame it diverged: that ends it too
            held = np.flatnonzero((p.positions[1:] == p.positions[:-1]).all(axis=(1, 2)))
            first = min(first, int(held[0]) + 1 if held.size else frames)
        firsts.append(first)
    firsts = np.array(firsts)
    return {"frames": frames, "scenes": n_scenes, "bodies": bodies, "min": int(firsts.min()),
            "median": float(np.median(firsts)), "never_drifted": int((firsts == frames).sum()),
            "diverged": int(sum(p.diverged for p in preds)), "seconds": round(seconds, 1)}


"""How long a learned rollout stays physical: frames before the energy of an elastic scene drifts.

    python -m pignn.stability [checkpoint=PATH] [frames=2000] [scenes=32] [bodies=5] [correction=false]

Elastic box scenes are the hard case: in free space bodies fly apart and stop
colliding, so any model looks stable. Each scene is rolled out for ``frames``
frames (40× the training horizon by default) and scored by the first frame at
which |E(k) − E(0)| / E(0) exceeds ``ENERGY_DRIFT_TOL``, and by the direction of
that drift: ``"up"`` (energy gained), ``"down"`` (energy lost), ``"diverged"``
(the rollout was held after diverging before any drift, or its energy is NaN) or
None (never drifted). E is translational ½ Σ m |v|², plus rotational ½ Σ I ω²
where the model turns disks (``rollout(..., all_spins=True)``: a learned response that is frictionless
only nearly turns smooth disks a little, and the energy that cannot rise counts that spin).
"""
from __future__ import annotations

import time

import numpy as np

from ..data.sampler import STREAMS, SamplerConfig, sample_scenes
from ..physics.quantities import kinetic_energy

ENERGY_DRIFT_TOL = 0.01  # relative: a scene "drifts" once |E(k) − E(0)| / E(0) passes this
RISE_TOL = 1e-9  # relative to E(0): a frame whose energy passes the frame before's by more has risen
BOX = (-5.0, -5.0, 5.0, 5.0)  # m
LAYOUTS = ("box", "aimed")  # 5 disks in the 10 m box (elastic: the hard case), or aimed in free space
UP, DOWN, DIVERGED = "up", "down", "diverged"  # the per-scene directions; None: never drifted


def rollout_energy(scene, traj) -> np.ndarray:
    """E(k) (T+1,) J: ½ Σ m |v|², plus ½ Σ I ω² (I = ``scene.inertia``) when ``traj.angular_velocities``
    (T+1, N) is not None."""
    e = kinetic_energy(traj.velocities, scene.masses)
    if traj.angular_velocities is not None:
        spin = np.asarray(traj.angular_velocities, dtype=np.float64)
        e = e + 0.5 * np.einsum("n,...n->...", scene.inertia, spin * spin)
    return e


def first_drift(scene, traj, frames: int) -> tuple[int, str | None, np.ndarray]:
    """The frame a scene's rollout stops being physical (``frames`` if never), its direction, and the
    relative energy change (E(k) − E(0)) / E(0) (T+1,)."""
    e = rollout_energy(scene, traj)
    with np.errstate(invalid="ignore", over="ignore"):
        change = (e - e[0]) / e[0]
    bad = np.flatnonzero(~(np.abs(change) <= ENERGY_DRIFT_TOL))  # NaN counts as drifted
    first = int(bad[0]) if bad.size else frames
    direction = None if not bad.size else UP if change[first] > 0 else DOWN if change[first] < 0 else DIVERGED
    if traj.diverged:  # held at its last good state from the frame it diverged: that ends it too
        held = np.flatnonzero((traj.positions[1:] == traj.positions[:-1]).all(axis=(1, 2)))
        if held.size and int(held[0]) + 1 < first:
            first, direction = int(held[0]) + 1, DIVERGED
    return first, direction, change


def stable_frames(model, frames: int, n_scenes: int, bodies: int, seed: int, restitution: float = 1.0,
                  layout: str = "box") -> dict:
    """Per-scene frames before a 1 % energy drift (``frames`` if never) and its direction, and a summary,
    for ``n_scenes`` scenes of ``bodies`` disks drawn from ``seed`` (the defaults: ``conf/cli/stability.yaml``).

    Per scene, in scene order: ``first_drift`` (frames) and ``direction`` (``"up"``, ``"down"``,
    ``"diverged"`` or None). Summary: ``drifted_up``, ``drifted_down`` and ``never_drifted`` count scenes
    by direction (a drift on the last frame has ``first_drift == frames`` but is not "never");
    ``max_gain`` and ``max_loss`` are the largest (E(k) − E(0)) / E(0) and (E(0) − E(k)) / E(0) over
    every frame of every scene (≥ 0, frame 0 included; NaN frames skipped); ``frame_rises`` counts the
    scenes where some frame's energy passed the frame before's by more than ``RISE_TOL`` E(0).
    ``restitution`` is every scene's e; ``layout`` one of ``LAYOUTS``.
    """
    if layout not in LAYOUTS:
        raise ValueError(f"stability: layout must be one of {', '.join(LAYOUTS)}, got {layout!r}")
    where = {"box": BOX} if layout == "box" else {"layout": "aimed"}
    cfg = SamplerConfig(n_bodies=(bodies,), steps=frames, restitution=(restitution, restitution), **where)
    scenes = sample_scenes(cfg, n_scenes, [seed, STREAMS["stability"]])
    t0 = time.perf_counter()
    preds = model.rollout(scenes, steps=frames, all_spins=True)  # the model's own ω: its energy includes ½ I ω²
    seconds = time.perf_counter() - t0
    firsts, directions, changes = zip(*(first_drift(s, p, frames) for s, p in zip(scenes, preds)))
    rises = sum(bool((np.diff(c) > RISE_TOL).any()) for c in changes)
    firsts, change = np.array(firsts), np.concatenate(changes)
    return {"frames": frames, "scenes": n_scenes, "bodies": bodies, "min": int(firsts.min()),
            "median": float(np.median(firsts)), "never_drifted": directions.count(None),
            "drifted_up": directions.count(UP), "drifted_down": directions.count(DOWN),
            "max_gain": float(np.nanmax(change, initial=0.0)), "max_loss": float(np.nanmax(-change, initial=0.0)),
            "frame_rises": rises, "restitution": restitution, "layout": layout,
            "diverged": int(sum(p.diverged for p in preds)), "seconds": round(seconds, 1),
            "first_drift": firsts.tolist(), "direction": list(directions)}


def summary_line(out: dict) -> str:
    """The result as one readable line: the summary keys (not the per-scene lists), gain and loss in %."""
    short = {k: v for k, v in out.items() if not isinstance(v, list)}
    for key in ("max_gain", "max_loss"):
        short[key] = f"{100 * out[key]:.3g} %"
    return str(short)

"""How the physics metrics depend on the horizon: rollout frames in bins, and one step from the truth.

DESIGN §6 scores a rollout: every frame k is predicted from the model's own frame k − 1, so
per-frame errors in energy and momentum add up. A paper that reports conservation rates without
saying how may have scored one step from the true state (teacher forcing) instead; this module
reports both on the same scenes (``python -m pignn.evaluate horizon=true``), so the two readings
can be told apart.
"""
from __future__ import annotations

import numpy as np

from .scores import errors_from_arrays, scene_errors

BIN = 10  # rollout frames per bin
RATES = {"compliance": "compliant", "energy_rate": "energy_ok", "momentum_rate": "momentum_ok"}


def horizon_metrics(model, scenes, truths, preds) -> dict[str, float]:
    """``rollout_K-L/RATE`` for each bin of :data:`BIN` frames, and ``one_step/RATE`` over every frame
    predicted from the true state before it (the same scenes and frames, one step each)."""
    steps = len(truths[0].positions) - 1
    rolled = [scene_errors(s, t, p) for s, t, p in zip(scenes, truths, preds)]
    out = {}
    for start in range(0, steps, BIN):
        frames = slice(start, min(start + BIN, steps))
        for name, key in RATES.items():
            out[f"rollout_{start + 1}-{frames.stop}/{name}"] = float(np.mean([r[key][frames] for r in rolled]))
    one = _one_step_errors(model, scenes, truths, steps)
    for name, key in RATES.items():
        out[f"one_step/{name}"] = float(np.mean([o[key][0] for o in one]))
    return out


def one_step_predictions(model, scenes, truths, steps: int):
    """(k, the model's one-step rollouts of every scene from its true state at frame k), for k < ``steps``."""
    for k in range(steps):
        starts = [s.with_state_unchecked(t.positions[k], t.velocities[k]) for s, t in zip(scenes, truths)]
        yield k, model.rollout(starts, 1)


def _one_step_errors(model, scenes, truths, steps: int) -> list[dict]:
    """Per (scene, frame k): the errors of one step from the true state at k, scored against the
    truth at k + 1 with the scene's frame 0 as the reference (ε_E and ε_P divide by it)."""
    out = []
    for k, preds in one_step_predictions(model, scenes, truths, steps):
        for s, t, p in zip(scenes, truths, preds):
            pair = lambda a, b: np.stack([a[0], b])
            out.append(errors_from_arrays(pair(t.positions, t.positions[k + 1]), pair(t.velocities, t.velocities[k + 1]),
                                          pair(t.positions, p.positions[1]), pair(t.velocities, p.velocities[1]),
                                          s.masses, s.radii, s.box))
    return out


def horizon_section(metrics: dict[str, float]) -> str:
    """A markdown table: one row per bin and one for one step, a column per rate."""
    rows = sorted({key.split("/")[0] for key in metrics if key.startswith(("rollout_", "one_step"))},
                  key=lambda r: (r == "one_step", int(r.split("_")[1].split("-")[0]) if r != "one_step" else 0))
    lines = ["| frames | " + " | ".join(RATES) + " |", "|---|" + "---|" * len(RATES)]
    for row in rows:
        label = "one step from the truth" if row == "one_step" else f"rollout, frames {row.split('_')[1]}"
        lines.append(f"| {label} | " + " | ".join(f"{metrics[f'{row}/{name}']:.3f}" for name in RATES) + " |")
    return "\n".join(lines) + "\n"

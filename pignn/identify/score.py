"""Scores of the observed suite (DESIGN §6 "observed"), per case; :func:`summarise` pools them.

- forecast accuracy: the share of body-frames of the forecast frames 1..steps with
  err ≤ HEADLINE_TAU · r (the §6 accuracy, pooled over body-frames as ``pignn.metrics.scores`` does);
- e error: |ê − e|, over the cases where the method gave an e;
- pairs within 5 %: over the pairs that truly collided in the window, the share with
  |log(m̂_i / m̂_j) − log(m_i / m_j)| ≤ log MASS_RATIO_TOL; a pair with a null mass fails.
"""
from __future__ import annotations

import math

import numpy as np

from pignn.metrics.scores import HEADLINE_TAU

from .estimate import Estimate
from .events import colliding_pairs
from .suite import ObservedCase

MASS_RATIO_TOL = 1.05  # a mass ratio within 5 % counts as identified


def score(case: ObservedCase, est: Estimate, steps: int) -> dict:
    """Sufficient statistics of one case: hits, body_frames, e_error (None if no ê), pairs_ok, pairs,
    and ratios, the (true, estimated) log mass ratio of each colliding pair, for the figures."""
    h, radii = case.window, case.scene.radii
    truth = case.truth.positions[h:h + steps + 1]
    err = np.linalg.norm(est.positions[1:steps + 1] - truth[1:], axis=-1)  # (steps, N)
    hits = int(np.sum(err <= HEADLINE_TAU * radii))
    e_error = None if est.restitution is None else abs(est.restitution - case.scene.restitution)
    pairs = colliding_pairs(case.contacts)
    m, m_hat = case.scene.masses, est.masses
    ratios = [(math.log(m[i] / m[j]), math.log(m_hat[i] / m_hat[j]) if np.isfinite(m_hat[[i, j]]).all() else math.nan)
              for i, j in pairs]  # (true, estimated) log mass ratio of each colliding pair; NaN: not identified
    ok = sum(abs(est - true) <= math.log(MASS_RATIO_TOL) for true, est in ratios)
    return {"hits": hits, "body_frames": err.size, "e_error": e_error, "pairs_ok": int(ok), "pairs": len(pairs),
            "ratios": ratios}


def summarise(rows: list[dict]) -> dict:
    """accuracy, e_error (mean over the cases that gave one; NaN if none), pairs_within_5pct."""
    e_errors = [r["e_error"] for r in rows if r["e_error"] is not None]
    return {"accuracy": sum(r["hits"] for r in rows) / max(sum(r["body_frames"] for r in rows), 1),
            "e_error": float(np.mean(e_errors)) if e_errors else math.nan,
            "pairs_within_5pct": sum(r["pairs_ok"] for r in rows) / max(sum(r["pairs"] for r in rows), 1)}

"""A linearised Cramér–Rao reference: what an efficient estimator would score (the last row of the observed-scene table).

At the true θ (state at frame H, log m, e) the window's Jacobian J (``solver_model``) gives the
Fisher information JᵀJ / σ² of positions seen with Gaussian noise σ. An efficient unbiased
estimator has covariance σ² (JᵀJ)⁺ (the pseudo-inverse leaves each group's unidentifiable mass
scale alone); :func:`bound_estimate` draws one such estimate per scene, seeded, and forecasts
from it, so the suite's scores of these draws estimate the scores such an estimator would get.
It is a reference, not a method: it reads the truth.
"""
from __future__ import annotations

import numpy as np

from .estimate import Estimate, from_fit
from .fit import FitResult
from .observation import Observation
from .solver_model import pack, window_jacobian
from .suite import ObservedCase


def bound_estimate(obs: Observation, case: ObservedCase, steps: int, seed: int, index: int) -> Estimate:
    """One draw θ̂ ~ N(θ_true, σ² (JᵀJ)⁺), as an estimate; σ is the observation's noise."""
    h, s = case.window, case.scene
    theta = pack(case.truth.positions[h], case.truth.velocities[h], np.log(s.masses), s.restitution)
    _, jac = window_jacobian(theta, s.radii, s.box, s.dt, h)
    sigma = obs.noise or 0.0
    cov = sigma**2 * np.linalg.pinv(jac.T @ jac, rcond=1e-10, hermitian=True)
    vals, vecs = np.linalg.eigh(cov)
    rng = np.random.default_rng([seed, index, int(round(sigma * 1e6)), 1])
    draw = theta + vecs @ (np.sqrt(np.clip(vals, 0.0, None)) * rng.standard_normal(len(theta)))
    draw[-1] = min(draw[-1], 1.0)  # e ≤ 1: a draw past it would gain energy at every contact
    result = FitResult(draw, sigma**2 * jac.shape[0], case.contacts, jac, [])
    return from_fit(obs, result, steps)

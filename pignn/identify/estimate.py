"""What identify returns (DESIGN §7): masses per group, e, and a forecast from frame H.

Masses are identifiable only up to one scale per group (bodies linked by contacts in the window),
and only for bodies that touched another: the rest get ``NaN`` here and ``null`` in JSON. Each
group's scale is fixed by DENSITY_GAUGE: the geometric mean of m / r² over the group is 1 kg/m².
The forecast needs a mass for every body (a body may meet another group after the window), so it
uses the same gauge for all: m = r² kg/m² for a body that touched nothing.
"""
from __future__ import annotations

import json
from dataclasses import dataclass

import numpy as np

from pignn.physics.scene import atomic_write_text

from .events import Contact, contact_groups, run_logged
from .fit import FitResult
from .solver_model import unpack
from .observation import Observation

DENSITY_GAUGE = 1.0  # kg/m²: the geometric mean of m / r² in each group


@dataclass
class Estimate:
    """masses (N,) kg, NaN where not identified; restitution e or None (nothing collided); group (N,)
    ints; identified (N,) bools; positions, velocities (steps+1, N, 2) from frame H. Where the method
    gives them: mass_log_std (N,) the standard error of log m within its group, restitution_std."""

    masses: np.ndarray
    restitution: float | None
    group: np.ndarray
    identified: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    mass_log_std: np.ndarray | None = None
    restitution_std: float | None = None

    def to_dict(self) -> dict:
        d = {"masses": [None if np.isnan(m) else float(m) for m in self.masses],
             "restitution": self.restitution, "group": [int(g) for g in self.group],
             "identified": [bool(b) for b in self.identified],
             "positions": self.positions.tolist(), "velocities": self.velocities.tolist()}
        if self.mass_log_std is not None:
            d["mass_log_std"] = [None if np.isnan(s) else float(s) for s in self.mass_log_std]
        if self.restitution_std is not None:
            d["restitution_std"] = self.restitution_std
        return d


def write_estimates(path, estimates: list[Estimate]) -> None:
    """``.json`` for one estimate, ``.jsonl`` for many, written atomically (no partial file)."""
    text = "".join(json.dumps(e.to_dict()) + "\n" for e in estimates)
    atomic_write_text(path, text)


def gauged_masses(masses: np.ndarray, radii: np.ndarray, group: np.ndarray) -> np.ndarray:
    """Masses rescaled per group so that the geometric mean of m / r² is DENSITY_GAUGE."""
    out = np.array(masses, dtype=float)
    for g in np.unique(group):
        members = group == g
        out[members] *= DENSITY_GAUGE / np.exp(np.mean(np.log(out[members] / radii[members] ** 2)))
    return out


def forecast(obs: Observation, pos, vel, masses, e: float, steps: int, start: int) -> tuple:
    """Exact frames from the state (pos, vel) at frame ``start`` of the window to frame H + steps;
    returns positions, velocities (steps+1, N, 2) from frame H."""
    skip = obs.window - start
    p, v, _ = run_logged(pos, vel, masses, obs.radii, 1.0 if e is None else e, obs.box, obs.dt, skip + steps)
    return p[skip:], v[skip:]


def from_fit(obs: Observation, result: FitResult, steps: int) -> Estimate:
    """The estimate a fit gives: groups from its contact sequence, uncertainties from its Jacobian."""
    log_std, e_std = _standard_errors(result, obs.n)
    return from_theta(obs, result.theta, result.contacts, steps, log_std, e_std)


def from_theta(obs: Observation, theta: np.ndarray, contacts: list[Contact], steps: int,
               log_std: np.ndarray | None = None, e_std: float | None = None) -> Estimate:
    """The estimate of θ (state at frame H, log m, e) whose backward run fired ``contacts``: groups from
    those contacts, masses gauged per group, the exact forecast from frame H."""
    pos, vel, log_m, e = unpack(theta, obs.n)
    group, identified = contact_groups(obs.n, contacts)
    masses = gauged_masses(np.where(identified, np.exp(log_m), obs.radii**2), obs.radii, group)
    collided = bool(contacts)
    p, v = forecast(obs, pos, vel, masses, float(e), steps, start=obs.window)
    return Estimate(np.where(identified, masses, np.nan), float(e) if collided else None, group, identified,
                    p, v, None if log_std is None else np.where(identified, log_std, np.nan),
                    e_std if collided else None)


def _standard_errors(result: FitResult, n: int) -> tuple[np.ndarray, float]:
    """Linearised standard errors: σ̂² (JᵀJ)⁺ with σ̂² = cost / (M − P); the pseudo-inverse drops the
    gauge directions (a group's common scale), so a log-mass error is relative to its group."""
    jac = result.jacobian
    m, p = jac.shape
    cov = result.cost / max(m - p, 1) * np.linalg.pinv(jac.T @ jac, rcond=1e-10)
    std = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    return std[4 * n:5 * n], float(std[5 * n])


def with_parameters(obs: Observation, pos, vel, masses, e: float, steps: int, contacts: list[Contact] | None
                    ) -> Estimate:
    """An estimate from a state at frame H and given parameters (the baselines): groups from ``contacts``,
    or one group of identified bodies when ``contacts`` is None (masses handed over, not inferred)."""
    if contacts is None:
        group, identified = np.zeros(obs.n, dtype=int), np.ones(obs.n, dtype=bool)
    else:
        group, identified = contact_groups(obs.n, contacts)
    p, v = forecast(obs, pos, vel, masses, e, steps, start=obs.window)
    return Estimate(np.where(identified, masses, np.nan), e, group, identified, p, v)

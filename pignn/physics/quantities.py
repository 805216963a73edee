"""Conserved quantities and contact violations, in one place.

Shared by the engine tests, the audit and the metrics of DESIGN §6, in NumPy; the
training losses use the torch statements of the contact kernel
(``physics/contact_kernel.py``), and ``tests/physics/test_kernel_vs_exact.py`` holds the two together. Arrays may
carry leading frame axes: positions/velocities (..., N, 2), masses/radii (N,).
"""
from __future__ import annotations

import numpy as np


def kinetic_energy(velocities: np.ndarray, masses: np.ndarray) -> np.ndarray:
    """E = ½ Σ m |v|², shape (...)."""
    return 0.5 * np.einsum("...n,...n->...", masses, np.einsum("...nk,...nk->...n", velocities, velocities))


def momentum(velocities: np.ndarray, masses: np.ndarray) -> np.ndarray:
    """P = Σ m v, shape (..., 2)."""
    return np.einsum("n,...nk->...k", masses, velocities)


def momentum_scale(velocities0: np.ndarray, masses: np.ndarray) -> float:
    """Σ m_i |v_i(0)|: the denominator of the momentum error (DESIGN §6)."""
    return float(np.sum(masses * np.linalg.norm(velocities0, axis=-1)))


def penetration(positions: np.ndarray, radii: np.ndarray) -> np.ndarray:
    """δ = max over pairs of (r_i + r_j − d_ij) / min(r_i, r_j), clipped at 0; shape (...).

    Uses a k-d tree per frame for large N and dense distances for small N.
    """
    pos = np.asarray(positions, dtype=np.float64)
    lead = pos.shape[:-2]
    flat = pos.reshape(-1, *pos.shape[-2:])
    n = flat.shape[1]
    out = np.zeros(len(flat))
    if n < 2:
        return out.reshape(lead)
    if n <= 64:
        iu, ju = np.triu_indices(n, 1)
        d = np.linalg.norm(flat[:, iu] - flat[:, ju], axis=-1)
        depth = (radii[iu] + radii[ju] - d) / np.minimum(radii[iu], radii[ju])
        out = np.maximum(depth.max(axis=-1), 0.0)
        return out.reshape(lead)
    from scipy.spatial import cKDTree

    for k, frame in enumerate(flat):
        pairs = cKDTree(frame).query_pairs(2.0 * radii.max(), output_type="ndarray")
        if len(pairs):
            i, j = pairs.T
            d = np.linalg.norm(frame[i] - frame[j], axis=-1)
            out[k] = max(0.0, float(((radii[i] + radii[j] - d) / np.minimum(radii[i], radii[j])).max()))
    return out.reshape(lead)


def wall_penetration(positions: np.ndarray, radii: np.ndarray, box) -> np.ndarray:
    """Deepest excursion of a disk past a wall, divided by its radius; shape (...). 0 without a box."""
    if box is None:
        return np.zeros(np.shape(positions)[:-2])
    xmin, ymin, xmax, ymax = box
    r = radii[:, None]
    lo = np.array([xmin, ymin]) + r - positions
    hi = positions - (np.array([xmax, ymax]) - r)
    depth = np.maximum(lo, hi).max(axis=-1) / radii
    return np.maximum(depth.max(axis=-1), 0.0)

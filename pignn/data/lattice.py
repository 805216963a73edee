"""Scenes of many disks at a fixed packing fraction, on a jittered square lattice (the scale benches).

Fast and overlap-free for 100,000 disks, where placing disks at random one by one (``sampler``) is
not: the packing fraction φ = Σ π r² / area sets the cell side a, and each disk moves inside its
cell by up to a/2 − r − gap/2, so neighbours come close but never overlap.
"""
from __future__ import annotations

import math

import numpy as np

from ..physics.scene import Scene
from .sampler import SamplerConfig

LATTICE_GAP = 0.01  # m; the least gap the jittered lattice leaves between neighbours


def lattice_scene(n: int, packing: float, rng: np.random.Generator, radius: tuple, mass=SamplerConfig.mass,
                  speed=SamplerConfig.speed, velocity_sigma: float | None = None, boxed: bool = False) -> Scene:
    """``n`` disks at area fraction ``packing`` on a jittered lattice, radii U(``radius``); a Scene.

    Velocities: random headings at speeds U(``speed``), or N(0, ``velocity_sigma``²) per axis when
    given (the scale bench's scenes). ``boxed``: in the box that just encloses the lattice, else free space.
    """
    r = rng.uniform(*radius, size=n)
    kx = math.ceil(math.sqrt(n))
    ky = math.ceil(n / kx)
    a = math.sqrt(np.pi * float((r * r).sum()) / (packing * kx * ky))  # cell side, m
    if a < 2 * r.max() + LATTICE_GAP:
        raise ValueError(f"lattice: packing {packing:g} is too dense for a lattice of disks up to "
                         f"r = {r.max():.2f} m (cell {a:.2f} m); lower it or narrow scale.radius")
    cells = np.stack(np.meshgrid(np.arange(kx), np.arange(ky)), -1).reshape(-1, 2)[:n]
    jitter = (a / 2 - r - LATTICE_GAP / 2)[:, None]
    pos = (cells + 0.5) * a + rng.uniform(-1.0, 1.0, size=(n, 2)) * jitter
    if velocity_sigma is None:
        angle = rng.uniform(0, 2 * np.pi, size=n)
        vel = rng.uniform(*speed, size=n)[:, None] * np.stack([np.cos(angle), np.sin(angle)], 1)
    else:
        vel = rng.normal(0.0, velocity_sigma, size=(n, 2))
    return Scene(pos, vel, rng.uniform(*mass, size=n), r, box=(0.0, 0.0, kx * a, ky * a) if boxed else None,
                 source=f"lattice N={n} packing={packing:g}{' boxed' if boxed else ''}")

"""The observed suite (DESIGN §6 "observed"): seeded scenes where every disk collides in the window.

Each case holds the truth (the exact engine from frame 0 to H + steps) and the contacts of the
window; :func:`observe` adds Gaussian noise σ to the window's positions. The scenes do not depend
on σ, and the noise of scene k at σ does not depend on the other scenes: each draws from its own
child stream of ``SeedSequence(seed)``.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pignn.physics.exact import EventLimitError
from pignn.physics.scene import Scene, Trajectory

from .config import SuiteConfig
from .events import Contact, run_logged
from .observation import Observation

MASS = (0.5, 5.0)  # kg, drawn independently of r (DESIGN §6 observed)
RADIUS = (0.2, 1.0)  # m (DESIGN §1)
SPEED = (0.5, 3.0)  # m/s
RESTITUTION = (0.5, 1.0)  # one e per scene
GAP = 0.05  # m between disks at frame 0
SIDE, SIDE_PER_ROOT_N = 3.0, 2.2  # m: the aimed square of DESIGN §6, side 3 + 2.2·√N
AIM_SPREAD = 0.15  # common aim point ~ N(0, (0.15·side)²) per axis
AIM_NOISE = 0.25  # rad, angular noise on each velocity's aim
MAX_TRIES = 5000  # scenes drawn before giving up on one case
PLACE_TRIES = 200  # positions tried per disk before the scene is redrawn


@dataclass(frozen=True)
class ObservedCase:
    """scene: the true state at frame 0 with the true m and e; truth: exact frames 0..H+steps;
    contacts: the window's contacts (frames 1..H); window: H."""

    scene: Scene
    truth: Trajectory
    contacts: list
    window: int


def observed_suite(cfg: SuiteConfig, seed: int | None = None) -> list[ObservedCase]:
    """``cfg.scenes_per_count`` cases per body count, in order of ``cfg.n_bodies``."""
    counts = [n for n in cfg.n_bodies for _ in range(cfg.scenes_per_count)]
    streams = np.random.SeedSequence(cfg.seed if seed is None else seed).spawn(len(counts))
    return [draw_case(n, cfg.window, cfg.steps, np.random.default_rng(s)) for n, s in zip(counts, streams)]


def observe(case: ObservedCase, sigma: float, seed: int, index: int) -> Observation:
    """The window of ``case`` seen with noise σ (m); the stream is (seed, index, σ in µm)."""
    rng = np.random.default_rng([seed, index, int(round(sigma * 1e6))])
    frames = case.truth.positions[:case.window + 1]
    noisy = frames + rng.normal(0.0, sigma, frames.shape) if sigma > 0 else frames
    return Observation.trusted(case.scene.radii, noisy, case.scene.dt, case.scene.box, sigma,
                               source=f"observed[{index}]")


def draw_case(n: int, window: int, steps: int, rng: np.random.Generator,
              restitution: tuple = RESTITUTION) -> ObservedCase:
    """One case of ``n`` disks where every disk collides by frame ``window``, e ~ U(restitution);
    the learned identifier's training scenes come from here too (other seeds, a wider e range)."""
    for _ in range(MAX_TRIES):
        scene = _candidate(n, rng, restitution)
        if scene is None:
            continue
        try:
            p, v, contacts = run_logged(scene.positions, scene.velocities, scene.masses, scene.radii,
                                        scene.restitution, None, scene.dt, window + steps)
        except EventLimitError:
            continue
        seen = [c for c in contacts if c.frame <= window]
        if _all_collide(n, seen):
            truth = Trajectory(p, v, dt=scene.dt, collisions=len(contacts))
            return ObservedCase(scene, truth, seen, window)
    raise RuntimeError(f"observed suite: no {n}-disk scene where every disk collides in {MAX_TRIES} tries")


def _all_collide(n: int, contacts: list[Contact]) -> bool:
    touched = {c.body for c in contacts if c.partner >= 0} | {c.partner for c in contacts if c.partner >= 0}
    return len(touched) == n


def _candidate(n: int, rng: np.random.Generator, restitution: tuple) -> Scene | None:
    side = SIDE + SIDE_PER_ROOT_N * np.sqrt(n)
    radii = rng.uniform(*RADIUS, n)
    pos = _place(radii, side, rng)
    if pos is None:
        return None
    target = rng.normal(0.0, AIM_SPREAD * side, 2)
    angle = np.arctan2(*(target - pos).T[::-1]) + rng.normal(0.0, AIM_NOISE, n)
    vel = rng.uniform(*SPEED, n)[:, None] * np.stack([np.cos(angle), np.sin(angle)], axis=1)
    return Scene(pos, vel, rng.uniform(*MASS, n), radii, float(rng.uniform(*restitution)), steps=1)


def _place(radii: np.ndarray, side: float, rng: np.random.Generator) -> np.ndarray | None:
    """Disk centres inside the square without overlap, or None when a disk finds no room."""
    pos = np.empty((len(radii), 2))
    for i, r in enumerate(radii):
        for _ in range(PLACE_TRIES):
            p = rng.uniform(-side / 2 + r, side / 2 - r, 2)
            if all(np.hypot(*(p - pos[j])) >= r + radii[j] + GAP for j in range(i)):
                pos[i] = p
                break
        else:
            return None
    return pos

"""pymunk rollouts of a :class:`Scene`, with the settings that make pymunk agree with the physics.

pymunk (Chipmunk2D) is the design card's generator, but its defaults simulate a
different world than DESIGN §1: elasticities multiply, friction spins disks,
contacts are found only after overlap, slop lets disks sink in. Every knob is a
named field of :class:`PymunkSettings`; ``PRESETS["naive"]`` is what a newcomer
writes, ``PRESETS["corrected"]`` is what the dataset uses. ``python -m pignn.audit``
measures what each difference costs.

A rough scene (``scene.is_rough``: μ > 0 or some ω ≠ 0, DESIGN §1) carries its own physics:
its μ goes to every shape by ``friction_rule``, its disks get I = ½ m r² and their ω, and the
rollout records ω and the angle turned per frame. A smooth scene takes the other path,
unchanged: ``friction`` and ``rotation`` are what the settings give it.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, fields, replace

import numpy as np
import pymunk

from .scene import Scene, Trajectory

DEFAULT_SUBSTEPS = 100  # pymunk steps per frame, for the datasets and every API default
DISK, WALL = 1, 2  # pymunk collision types; a disk-disk begin() counts one pair contact


@dataclass(frozen=True)
class PymunkSettings:
    """How a scene is turned into a pymunk Space. Each field says why it has its corrected value."""

    # Steps of dt/substeps per frame. pymunk finds a contact only once the shapes
    # overlap, so a step is late by up to v*dt and fast small disks pass through
    # each other at 1 step per 0.1 s frame; the error shrinks about linearly with substeps.
    # 100 is what the datasets use: on 2–5 disks, accuracy 0.9925 against the exact engine,
    # against 0.946 at 10. One default everywhere; pass substeps= to trade accuracy for speed.
    substeps: int = DEFAULT_SUBSTEPS
    # "sqrt": each shape gets sqrt(e), because pymunk multiplies the two shapes'
    # elasticities (e on both gives e^2). Walls get sqrt(e) too, so disk-wall is e as well.
    # "raw": e on every shape (the newcomer's choice: e = 0.5 behaves as 0.25).
    elasticity: str = "sqrt"
    # Coulomb friction of every shape of a smooth scene (combined by product too). Any
    # friction > 0 turns tangential velocity into spin (or, with infinite moment, into heat):
    # the smooth disks of DESIGN §1 are frictionless. A rough scene ignores it (friction_rule).
    friction: float = 0.0
    # How a rough scene's μ reaches pymunk, which multiplies the two shapes' frictions as it
    # does their elasticities. "sqrt": each shape, walls too, gets sqrt(μ), so pairs and walls
    # get μ. "raw": μ on every shape (the newcomer's choice: a pair gets μ², 0.16 for μ = 0.4).
    # The audit row "frictions multiply" measures both.
    friction_rule: str = "sqrt"
    # Overlap (m) pymunk tolerates before pushing shapes apart. The default 0.1 m is half a
    # small disk; ~0 keeps the contact where the physics puts it.
    collision_slop: float = 1e-9
    # Fraction of an overlap left after 1 s of position correction. None keeps pymunk's
    # default (0.9^60); the correction moves positions through bias velocities, not energy.
    collision_bias: float | None = None
    # Solver iterations per step. With the default 10, two contacts in one step (a disk
    # squeezed between two others, or a disk and a wall) do not converge and an elastic hit
    # can lose half its energy; 100 converge to round-off for the scenes of DESIGN §1.
    iterations: int = 100
    # "box": four thick static boxes outside the scene's box, so a disk that moved past the
    # wall within a step is still found and pushed back. "segment": radius-0 segments along
    # the walls, which a disk can cross in one step and then leak out of.
    walls: str = "box"
    # Thickness (m) of each wall box; larger than any one-step excursion of a disk.
    wall_thickness: float = 10.0
    # For a smooth scene. False: infinite moment of inertia, the disks never spin (DESIGN §1:
    # smooth disks do not rotate). True: pymunk.moment_for_circle, so friction can store energy
    # in spin. A rough scene's disks always get moment_for_circle (I = ½ m r², DESIGN §1).
    rotation: bool = False

    def __post_init__(self):
        if isinstance(self.substeps, bool) or not isinstance(self.substeps, (int, np.integer)) or self.substeps < 1:
            raise ValueError(f"pymunk: 'substeps' must be a positive integer, got {self.substeps!r}")
        if self.elasticity not in ("sqrt", "raw"):
            raise ValueError(f"pymunk: 'elasticity' must be 'sqrt' or 'raw', got {self.elasticity!r}")
        if self.friction_rule not in ("sqrt", "raw"):
            raise ValueError(f"pymunk: 'friction_rule' must be 'sqrt' or 'raw', got {self.friction_rule!r}")
        if self.walls not in ("box", "segment"):
            raise ValueError(f"pymunk: 'walls' must be 'box' or 'segment', got {self.walls!r}")
        if self.iterations < 1 or self.friction < 0 or self.collision_slop < 0 or self.wall_thickness <= 0:
            raise ValueError("pymunk: iterations >= 1, friction >= 0, collision_slop >= 0, wall_thickness > 0")
        object.__setattr__(self, "substeps", int(self.substeps))


PRESETS = {
    # What a newcomer copies from the pymunk examples.
    "naive": PymunkSettings(substeps=1, elasticity="raw", friction=0.7, friction_rule="raw",
                            collision_slop=0.1, iterations=10, walls="segment", rotation=True),
    # What the dataset uses (DESIGN §2).
    "corrected": PymunkSettings(),
}


def settings_for(preset: str | PymunkSettings = "corrected", substeps: int | None = None,
                 **overrides) -> PymunkSettings:
    """A preset (by name or as settings), with ``substeps`` and any field overridden."""
    if isinstance(preset, PymunkSettings):
        base = preset
    elif preset in PRESETS:
        base = PRESETS[preset]
    else:
        raise ValueError(f"pymunk: preset must be one of {', '.join(PRESETS)}, got {preset!r}")
    names = {f.name for f in fields(PymunkSettings)}
    unknown = sorted(set(overrides) - names)
    if unknown:
        raise ValueError(f"pymunk: unknown setting '{unknown[0]}' (known: {', '.join(sorted(names))})")
    if substeps is not None:
        overrides["substeps"] = substeps
    return replace(base, **overrides) if overrides else base


def build_space(scene: Scene, settings: PymunkSettings) -> tuple[pymunk.Space, list[pymunk.Body], list]:
    """A Space holding the scene's disks (and walls); returns (space, bodies, [pair, wall] contact counts)."""
    space = pymunk.Space()
    space.gravity = (0.0, 0.0)
    space.damping = 1.0  # 1 = no velocity damping
    space.iterations = int(settings.iterations)
    space.collision_slop = float(settings.collision_slop)
    if settings.collision_bias is not None:
        space.collision_bias = float(settings.collision_bias)
    e = scene.restitution
    shape_e = math.sqrt(e) if settings.elasticity == "sqrt" else e
    rough = scene.is_rough
    shape_mu = _shape_friction(scene.friction, settings) if rough else settings.friction
    bodies = []
    for p, v, m, r, w in zip(scene.positions, scene.velocities, scene.masses, scene.radii,
                             scene.angular_velocities):
        # a rough scene's disks are uniform, I = ½ m r² (DESIGN §1), whatever `rotation` says
        spins = rough or settings.rotation
        moment = pymunk.moment_for_circle(float(m), 0.0, float(r), (0.0, 0.0)) if spins else math.inf
        body = pymunk.Body(float(m), moment)
        body.position = (float(p[0]), float(p[1]))
        body.velocity = (float(v[0]), float(v[1]))
        if rough:
            body.angular_velocity = float(w)
        shape = pymunk.Circle(body, float(r))
        shape.elasticity, shape.friction, shape.collision_type = shape_e, shape_mu, DISK
        space.add(body, shape)
        bodies.append(body)
    if scene.box is not None:
        for wall in _walls(space.static_body, scene.box, settings):
            wall.elasticity, wall.friction, wall.collision_type = shape_e, shape_mu, WALL
            space.add(wall)
    contacts = [0, 0]  # disk-disk, disk-wall contacts that began

    def _count(arbiter, space, index):
        contacts[index] += 1

    space.on_collision(DISK, DISK, begin=_count, data=0)
    space.on_collision(DISK, WALL, begin=_count, data=1)
    return space, bodies, contacts


def _shape_friction(mu: float, settings: PymunkSettings) -> float:
    """The friction of every shape (disks and walls) of a rough scene of friction μ: pymunk
    gives a contact the product of its two shapes' frictions, so "sqrt" gives pairs and walls μ."""
    return math.sqrt(mu) if settings.friction_rule == "sqrt" else mu


def _walls(static: pymunk.Body, box, settings: PymunkSettings) -> list:
    xmin, ymin, xmax, ymax = box
    if settings.walls == "segment":
        corners = [(xmin, ymin), (xmax, ymin), (xmax, ymax), (xmin, ymax)]
        return [pymunk.Segment(static, corners[k], corners[(k + 1) % 4], 0.0) for k in range(4)]
    w = settings.wall_thickness
    bbs = [pymunk.BB(xmin - w, ymin - w, xmin, ymax + w), pymunk.BB(xmax, ymin - w, xmax + w, ymax + w),
           pymunk.BB(xmin - w, ymin - w, xmax + w, ymin), pymunk.BB(xmin - w, ymax, xmax + w, ymax + w)]
    return [pymunk.Poly.create_box_bb(static, bb) for bb in bbs]


def rollout(scene: Scene, steps: int | None = None, preset: str | PymunkSettings = "corrected",
            substeps: int | None = None, **overrides) -> Trajectory:
    """Roll ``scene`` out for ``steps`` frames of ``scene.dt`` with pymunk.

    ``preset``: "corrected" (default) or "naive" or a :class:`PymunkSettings`;
    ``substeps`` and ``overrides`` (any settings field) change it. Returns a
    Trajectory with positions/velocities (steps+1, N, 2) float64, ``collisions`` (disk-disk
    contacts that began), and, like the exact engine's, ``wall_collisions``; ``us_per_frame``
    is the wall time of the stepping loop per frame (µs). A rough scene's Trajectory also holds
    ``angular_velocities`` and ``angles`` (steps+1, N) float64, the angle in rad turned since frame 0.
    """
    settings = settings_for(preset, substeps, **overrides)
    steps = scene.steps if steps is None else int(steps)
    space, bodies, contacts = build_space(scene, settings)
    rough = scene.is_rough  # only a rough scene's disks turn: its ω and angles are read each frame too
    h = scene.dt / settings.substeps
    pos = np.empty((steps + 1, scene.n, 2))
    vel = np.empty((steps + 1, scene.n, 2))
    spin = np.empty((steps + 1, scene.n)) if rough else None
    angle = np.empty((steps + 1, scene.n)) if rough else None
    pos[0], vel[0] = scene.positions, scene.velocities
    if rough:
        spin[0], angle[0] = scene.angular_velocities, [b.angle for b in bodies]
    start = time.perf_counter()
    for k in range(1, steps + 1):
        for _ in range(settings.substeps):
            space.step(h)
        pos[k] = [tuple(b.position) for b in bodies]
        vel[k] = [tuple(b.velocity) for b in bodies]
        if rough:
            spin[k] = [b.angular_velocity for b in bodies]
            angle[k] = [b.angle for b in bodies]
    elapsed = time.perf_counter() - start
    if rough:
        angle -= angle[0]  # the angle turned since frame 0
    return Trajectory(pos, vel, dt=scene.dt, collisions=contacts[0], wall_collisions=contacts[1],
                      us_per_frame=elapsed / steps * 1e6, angular_velocities=spin, angles=angle)

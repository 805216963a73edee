"""The hard scenes of the stability issue, as functions returning :class:`Scene` objects.

Only tests use them (``tests/physics/test_hard_cases.py`` on the engines,
``tests/model/test_hard_cases_model.py`` on the learned simulator), and the README's known limits
cite those tests::

    from tests.hard_cases import HARD_CASES
    scene = HARD_CASES["mass_ratio_1e4"]()
    traj = simulate(scene, engine="exact")        # scene.steps frames

Each function's docstring says what any engine (or model) must give on it, on top of
what every case must give: finite values, no body leaving the box, total momentum
conserved to round-off in free space (no walls), no energy gain in an elastic scene
(e = 1), no overlap and no pass-through. :data:`EXPECTED` holds the numbers a case is
known to give (the exact engine's collision counts, final velocities).
"""
from __future__ import annotations

from typing import Callable

import numpy as np

from pignn.data.sampler import SamplerConfig, sample_scenes
from pignn.physics.scene import Scene

GRAZE = 1e-4  # m; a grazing hit / near miss passes this far inside / outside the radii sum (≤ 1e-3)
LONG_STEPS = 500  # frames; 10× the training horizon of DESIGN §1
GALPERIN_BOX = (0.0, -5.0, 1000.0, 5.0)  # m; one wall at x = 0, the others far away


def _line(xs, vs, masses, radii=0.5, restitution=1.0, box=None, steps=50) -> Scene:
    """Disks centred on the x axis, moving along it."""
    n = len(xs)
    pos = np.stack([np.asarray(xs, float), np.zeros(n)], axis=1)
    vel = np.stack([np.asarray(vs, float), np.zeros(n)], axis=1)
    return Scene(pos, vel, np.asarray(masses, float), np.broadcast_to(np.asarray(radii, float), (n,)).copy(),
                 restitution=restitution, box=box, steps=steps)


def head_on_equal() -> Scene:
    """Two equal disks head-on (1 and −0.5 m/s): they swap velocities in one contact."""
    return _line([0.0, 3.0], [1.0, -0.5], [2.0, 2.0])


def head_on_unequal() -> Scene:
    """Masses 1 and 3 head-on: one contact, the 1-D elastic formulas (see EXPECTED)."""
    return _line([0.0, 3.0], [1.5, -0.7], [1.0, 3.0])


def _galperin(ratio: float, steps: int) -> Scene:
    """Light disk (1 kg) at rest between the wall x = 0 and a heavy disk moving at it at 1 m/s."""
    return _line([2.0, 5.0], [0.0, -1.0], [1.0, ratio], box=GALPERIN_BOX, steps=steps)


def mass_ratio_1e3() -> Scene:
    """Mass ratio 1:1,000, light disk trapped between a heavy disk and a wall: exactly
    floor(π √1000) = 99 contacts (pair + wall), the last at frame 75, then both move off, the
    light one slower; the light disk never passes the heavy one or the wall."""
    return _galperin(1e3, 100)


def mass_ratio_1e4() -> Scene:
    """Mass ratio 1:10,000: exactly 314 contacts (pair + wall), the last at frame 124; the light
    disk reaches 100 m/s, 1 m per 0.01 s substep."""
    return _galperin(1e4, 150)


def grazing_hit() -> Scene:
    """A moving disk passes GRAZE inside the radii sum of one at rest: it must collide, and
    the target takes the normal component (v·n) n of the incoming velocity."""
    return Scene([[0.0, 0.0], [3.0, 1.0 - GRAZE]], [[1.0, 0.0], [0.0, 0.0]], [1.0, 1.0], [0.5, 0.5])


def near_miss() -> Scene:
    """A moving disk passes GRAZE outside the radii sum: no impulse at all, velocities unchanged."""
    return Scene([[0.0, 0.0], [3.0, 1.0 + GRAZE]], [[1.0, 0.0], [0.0, 0.0]], [1.0, 1.0], [0.5, 0.5])


def fast_small_disks() -> Scene:
    """Two 0.05 m disks head-on at ±15 m/s: 3 m of relative travel per 0.1 s frame, 30× their
    diameter, so one step per frame tunnels. They must bounce: the left one stays left."""
    return _line([-1.0, 1.0], [15.0, -15.0], [1.0, 1.0], radii=0.05, steps=20)


def fast_small_in_box() -> Scene:
    """A 0.05 m disk at 20 m/s in a 2 m box: 2 m per frame, past a thin wall in one step.
    It must stay inside the box (and keep its speed: e = 1)."""
    return Scene([[0.0, 0.0]], [[20.0, 7.0]], [1.0], [0.05], box=(-1.0, -1.0, 1.0, 1.0), steps=20)


def squeezed_simultaneous() -> Scene:
    """A light disk (0.01 kg) hit from both sides at the same instant by 1 kg disks at ±1 m/s:
    momentum stays 0, energy is kept, both heavy disks bounce back. Contacts taken one at a
    time (the hard-disk limit) are not mirror-symmetric: the outcome is the limit of the left
    contact coming first, which squeezed_near_simultaneous approaches continuously."""
    return _line([-2.0, 0.0, 2.0], [1.0, 0.0, -1.0], [1.0, 0.01, 1.0])


def squeezed_near_simultaneous() -> Scene:
    """As squeezed_simultaneous, but the right-hand disk arrives 1e-6 s later."""
    return _line([-2.0, 0.0, 2.0 + 1e-6], [1.0, 0.0, -1.0], [1.0, 0.01, 1.0])


def newtons_cradle() -> Scene:
    """Five equal disks, four touching at rest, the first arriving at 1 m/s: in the hard-disk
    limit (contacts one at a time) the momentum passes through and only the last one moves."""
    return _line([-3.0, 0.0, 1.0, 2.0, 3.0], [1.0, 0.0, 0.0, 0.0, 0.0], np.ones(5))


def touching_at_rest() -> Scene:
    """Three disks touching each other at rest and a fourth touching a wall at rest, in a box:
    nothing moves, no impulse (no spurious contact force from a zero gap)."""
    return Scene([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [-2.5, 0.0]], np.zeros((4, 2)),
                 [1.0, 2.0, 3.0, 1.0], [0.5, 0.5, 0.5, 0.5], box=(-3.0, -3.0, 3.0, 3.0), steps=20)


def touching_comoving() -> Scene:
    """Two disks touching at the start and moving together (same velocity): no impulse."""
    return Scene([[0.0, 0.0], [1.0, 0.0]], [[0.7, 0.3], [0.7, 0.3]], [1.0, 4.0], [0.5, 0.5])


def tiny_and_huge() -> Scene:
    """Radii 0.01 m and 2 m in one scene: two tiny fast disks hit the huge one (one head-on,
    one obliquely) and a tiny one hits a 0.5 m disk. No tiny disk ends inside another disk."""
    pos = [[0.0, 0.0], [-4.0, 0.0], [0.0, -4.0], [5.0, 3.0], [5.0, 1.0]]
    vel = [[0.0, 0.0], [3.0, 0.0], [0.5, 2.5], [0.0, 0.0], [0.0, 2.0]]
    return Scene(pos, vel, [50.0, 0.01, 0.01, 1.0, 0.01], [2.0, 0.01, 0.01, 0.5, 0.01])


def far_apart() -> Scene:
    """Three disks tens of metres apart, moving apart: no contact can happen, so no impulse;
    every disk moves ballistically."""
    return Scene([[-20.0, 0.0], [20.0, 0.0], [0.0, 25.0]], [[-1.0, 0.5], [1.0, 0.2], [0.3, 2.0]],
                 [1.0, 2.0, 3.0], [0.5, 0.7, 0.3])


def lone_disk() -> Scene:
    """One disk in free space: p(t) = p0 + v0 t exactly, v constant."""
    return Scene([[1.0, -2.0]], [[0.3, 0.7]], [1.0], [0.4])


def lone_disk_box() -> Scene:
    """One disk bouncing in a box (e = 1): stays inside, keeps its speed."""
    return Scene([[0.0, 0.0]], [[2.3, -1.7]], [1.0], [0.4], box=(-2.0, -2.0, 2.0, 2.0))


def inelastic_chain() -> Scene:
    """e = 0 in free space: three disks in a line, the first moving, the last one moving away
    slowly; perfectly inelastic hits end with all three at the common velocity
    Σmv / Σm, touching, without an endless chain of ever-smaller impulses."""
    return _line([0.0, 1.5, 3.0], [2.0, 0.0, 0.1], [1.0, 1.0, 1.0], restitution=0.0, steps=30)


def inelastic_pinned() -> Scene:
    """e = 0, a light disk between a wall and a heavy disk pushing at it (mass ratio 1:100):
    inelastic collapse against the wall; the engine must finish, energy only falls."""
    return _line([2.0, 5.0], [0.0, -1.0], [1.0, 100.0], restitution=0.0,
                 box=(0.0, -5.0, 50.0, 5.0), steps=50)


def inelastic_box() -> Scene:
    """e = 0, 30 equal disks crowded in an 8 m box: finite time (seconds), energy only
    falls, no overlap, all inside."""
    cfg = SamplerConfig(n_bodies=(30,), mass=(1.0, 1.0), radius=(0.4, 0.5), box=(0.0, 0.0, 8.0, 8.0),
                        restitution=(0.0, 0.0), steps=20)
    return sample_scenes(cfg, 1, seed=4)[0]


def dense_box() -> Scene:
    """36 disks in a 10 m box, e = 1: energy to round-off (exact), no overlap, all inside."""
    cfg = SamplerConfig(n_bodies=(36,), radius=(0.3, 0.5), box=(0.0, 0.0, 10.0, 10.0), steps=50)
    return sample_scenes(cfg, 1, seed=8)[0]


def long_rollout() -> Scene:
    """5 disks in a 10 m box, e = 1, for LONG_STEPS = 500 frames (10× the horizon): finite,
    inside, energy kept; the learned model must not blow up (or must say it diverged)."""
    cfg = SamplerConfig(n_bodies=(5,), box=(-5.0, -5.0, 5.0, 5.0), steps=LONG_STEPS)
    return sample_scenes(cfg, 1, seed=21)[0]


def long_rollout_free() -> Scene:
    """5 disks in free space for 500 frames: momentum to round-off, energy kept."""
    cfg = SamplerConfig(n_bodies=(5,), steps=LONG_STEPS)
    return sample_scenes(cfg, 1, seed=22)[0]


HARD_CASES: dict[str, Callable[[], Scene]] = {f.__name__: f for f in (
    head_on_equal, head_on_unequal, mass_ratio_1e3, mass_ratio_1e4, grazing_hit, near_miss,
    fast_small_disks, fast_small_in_box, squeezed_simultaneous, squeezed_near_simultaneous,
    newtons_cradle, touching_at_rest, touching_comoving, tiny_and_huge, far_apart, lone_disk, lone_disk_box,
    inelastic_chain, inelastic_pinned, inelastic_box, dense_box, long_rollout, long_rollout_free)}


def _elastic_1d(m1, m2, v1, v2):
    return ((m1 - m2) * v1 + 2 * m2 * v2) / (m1 + m2), ((m2 - m1) * v2 + 2 * m1 * v1) / (m1 + m2)


# What each case is known to give (exact engine, or any engine where stated).
# collisions: pair + wall contacts over the case's own steps; final_vx: x velocities at the end.
EXPECTED: dict[str, dict] = {
    "head_on_equal": {"collisions": 1, "final_vx": [-0.5, 1.0]},
    "head_on_unequal": {"collisions": 1, "final_vx": list(_elastic_1d(1.0, 3.0, 1.5, -0.7))},
    "mass_ratio_1e3": {"collisions": 99},  # floor(π √1e3)
    "mass_ratio_1e4": {"collisions": 314},  # floor(π √1e4)
    "grazing_hit": {"collisions": 1},
    "near_miss": {"collisions": 0},
    "fast_small_disks": {"collisions": 1, "final_vx": [-15.0, 15.0]},
    "newtons_cradle": {"final_vx": [0.0, 0.0, 0.0, 0.0, 1.0]},
    "touching_at_rest": {"collisions": 0},
    "touching_comoving": {"collisions": 0},
    "far_apart": {"collisions": 0},
    "lone_disk": {"collisions": 0},
    "inelastic_chain": {"final_vx": [0.7, 0.7, 0.7]},  # (2 + 0 + 0.1) / 3
}

"""The hard cases of ``tests.hard_cases`` on both ground-truth engines.

Every case × engine must give: finite values, no body leaving the box, momentum to
round-off in free space, no energy gain (elastic: energy kept), no overlap and no
pass-through, no impulse where no contact can happen, and the known outcome where one
is known (collision counts, final velocities). pymunk runs the corrected preset at the
dataset's substeps (conf/data/default.yaml: 100); its known limits are marked case by case.
"""
from __future__ import annotations

import functools
import time

import numpy as np
import pytest

from pignn.physics import quantities as q
from pignn.physics.engines import simulate
from pignn.physics.exact import APPROACH_TOL
from tests.hard_cases import EXPECTED, GRAZE, HARD_CASES, LONG_STEPS
from pignn.physics.pymunk_engine import PymunkSettings

PYMUNK_SUBSTEPS = 100  # the dataset's setting (conf/data/default.yaml)
ENGINES = ("exact", "pymunk")

# Tolerances, per engine. Energies and momenta are relative (to E(0) and Σ m|v(0)|);
# overlaps are relative to the smaller radius, as quantities.penetration reports them.
MOMENTUM_TOL = {"exact": 1e-12, "pymunk": 1e-12}
ENERGY_TOL = {"exact": 1e-12, "pymunk": 1e-9}
OVERLAP_TOL = {"exact": 1e-9, "pymunk": 0.15}  # pymunk finds contacts after overlap (1:10,000: 0.13)
WALL_TOL = {"exact": 1e-9, "pymunk": 0.25}  # same, at walls (a 0.05 m disk at 20 m/s: 0.2)
VELOCITY_TOL = {"exact": 1e-12, "pymunk": 1e-9}  # m/s, known final velocities
# m/s; e = 0 chains stop once the normal approach is below exact.APPROACH_TOL, so a
# residual of that order is left (and lets touching disks sink ~1e-10 m per s into each other)
INELASTIC_VELOCITY_TOL = 10 * APPROACH_TOL
STILL_TOL = 1e-12  # m/s; "no impulse" means the velocities do not change beyond this
TIME_LIMIT = 30.0  # s; the slowest case (e = 0, 30 disks, exact) takes ~3 s here

# pymunk (corrected, 100 substeps) is not the hard-disk limit in these cases. Share of the
# kinetic energy pymunk loses (measured 0.4736 in both): pymunk solves both contacts of one
# substep together and with 100 iterations does not converge for a 1:100 mass ratio (1,000
# iterations keep the energy, see test_pymunk_iterations_fix_the_squeeze); 1e-6 s apart is the
# same substep for pymunk, so the near-simultaneous squeeze is the simultaneous one.
PYMUNK_ENERGY_LOST = {"squeezed_simultaneous": 0.4736, "squeezed_near_simultaneous": 0.4736}
LOST_TOL = 0.01  # share of E(0); a pymunk that kept the energy (or lost more) fails the test
# pymunk counts a zero-gap touch as a contact begin without an impulse (pair + wall begins,
# measured): touching_at_rest begins once, for the disk touching the wall (the pairs sit at
# exactly r_i + r_j and do not begin); the comoving pair drifts to a round-off overlap and begins once.
PYMUNK_TOUCH_BEGINS = {"touching_at_rest": 1, "touching_comoving": 1}
# Bodies in each case, as its docstring (or its sampler's n_bodies) says.
BODIES = {"head_on_equal": 2, "head_on_unequal": 2, "mass_ratio_1e3": 2, "mass_ratio_1e4": 2, "grazing_hit": 2,
          "near_miss": 2, "fast_small_disks": 2, "fast_small_in_box": 1, "squeezed_simultaneous": 3,
          "squeezed_near_simultaneous": 3, "newtons_cradle": 5, "touching_at_rest": 4, "touching_comoving": 2,
          "tiny_and_huge": 5, "far_apart": 3, "lone_disk": 1, "lone_disk_box": 1, "inelastic_chain": 3,
          "inelastic_pinned": 2, "inelastic_box": 30, "dense_box": 36, "long_rollout": 5,
          "long_rollout_free": 5}


@functools.lru_cache(maxsize=None)
def _run(case: str, engine: str):
    scene = HARD_CASES[case]()
    options = {"substeps": PYMUNK_SUBSTEPS} if engine == "pymunk" else {}
    start = time.perf_counter()
    traj = simulate(scene, engine=engine, **options)
    return scene, traj, time.perf_counter() - start


def _is_line(scene) -> bool:
    return bool(np.all(scene.positions[:, 1] == 0) and np.all(scene.velocities[:, 1] == 0))


CASES = sorted(HARD_CASES)
grid = pytest.mark.parametrize("engine", ENGINES)
cases = pytest.mark.parametrize("case", CASES)


def test_the_library_holds_every_case_of_the_issue():
    assert len(HARD_CASES) >= 20 and set(HARD_CASES) == set(BODIES)
    for case, make in HARD_CASES.items():
        assert make.__doc__, f"{case} says what must hold"
        a, b = make(), make()
        assert a.n == BODIES[case], case
        for field in ("positions", "velocities", "masses", "radii"):  # seeded: the same scene, bit for bit
            np.testing.assert_array_equal(getattr(a, field), getattr(b, field), err_msg=f"{case}.{field}")
    assert HARD_CASES["long_rollout"]().steps == LONG_STEPS == 500
    assert HARD_CASES["dense_box"]().n >= 30
    radii = HARD_CASES["tiny_and_huge"]().radii
    assert radii.min() == 0.01 and radii.max() == 2.0


@grid
@cases
def test_finite_and_inside_the_box(case, engine):
    scene, traj, seconds = _run(case, engine)
    assert seconds < TIME_LIMIT
    assert traj.positions.shape == (scene.steps + 1, scene.n, 2)
    assert np.isfinite(traj.positions).all() and np.isfinite(traj.velocities).all()
    if scene.box is not None:
        depth = q.wall_penetration(traj.positions, scene.radii, scene.box).max()
        assert depth <= WALL_TOL[engine], f"a disk sinks {depth:.3g} r into a wall"
        r = scene.radii[None, :, None]
        assert np.all(traj.positions > np.array(scene.box[:2]) - r)  # no centre past a wall
        assert np.all(traj.positions < np.array(scene.box[2:]) + r)


@grid
@cases
def test_momentum_conserved_in_free_space(case, engine):
    scene, traj, _ = _run(case, engine)
    if scene.box is not None:
        pytest.skip("walls take momentum")
    mom = q.momentum(traj.velocities, scene.masses)
    drift = np.abs(mom - mom[0]).max() / q.momentum_scale(scene.velocities, scene.masses)
    assert drift <= MOMENTUM_TOL[engine]


@grid
@cases
def test_no_energy_gain(case, engine):
    scene, traj, _ = _run(case, engine)
    energy = q.kinetic_energy(traj.velocities, scene.masses)
    if energy[0] == 0:
        assert np.all(energy == 0)  # nothing moving stays still
        return
    tol = ENERGY_TOL[engine] * energy[0]
    assert energy.max() <= energy[0] + tol
    if scene.restitution < 1:
        assert np.all(np.diff(energy) <= tol)  # inelastic: energy only ever falls


@grid
@cases
def test_elastic_energy_kept(case, engine):
    scene, traj, _ = _run(case, engine)
    if scene.restitution < 1:
        pytest.skip("inelastic (e < 1): energy falls")
    energy = q.kinetic_energy(traj.velocities, scene.masses)
    if energy[0] == 0:  # touching_at_rest: nothing to conserve, so nothing may move
        assert np.all(traj.velocities == 0)
        np.testing.assert_array_equal(traj.positions, np.broadcast_to(scene.positions, traj.positions.shape))
    elif engine == "pymunk" and case in PYMUNK_ENERGY_LOST:
        assert 1 - energy[-1] / energy[0] == pytest.approx(PYMUNK_ENERGY_LOST[case], abs=LOST_TOL)
    else:
        assert np.abs(energy / energy[0] - 1).max() <= ENERGY_TOL[engine]


@grid
@cases
def test_no_overlap_and_no_pass_through(case, engine):
    scene, traj, _ = _run(case, engine)
    assert q.penetration(traj.positions, scene.radii).max() <= OVERLAP_TOL[engine]
    if _is_line(scene):  # disks on a line keep their order: nobody passes through anybody
        x = traj.positions[:, :, 0]
        order = np.argsort(scene.positions[:, 0])
        assert np.all(np.diff(x[:, order], axis=1) > 0)
        assert np.all(traj.positions[:, :, 1] == 0)


@grid
@pytest.mark.parametrize("case", sorted(EXPECTED))
def test_known_outcome(case, engine):
    scene, traj, _ = _run(case, engine)
    want = EXPECTED[case]
    if "collisions" in want:
        count = PYMUNK_TOUCH_BEGINS.get(case, want["collisions"]) if engine == "pymunk" else want["collisions"]
        assert traj.collisions + traj.wall_collisions == count
    if case in PYMUNK_TOUCH_BEGINS:  # touching, not approaching: no impulse, on either engine
        np.testing.assert_allclose(traj.velocities[-1], scene.velocities, rtol=0, atol=STILL_TOL)
    if "final_vx" in want:
        tol = VELOCITY_TOL[engine] if scene.restitution > 0 else INELASTIC_VELOCITY_TOL
        np.testing.assert_allclose(traj.velocities[-1, :, 0], want["final_vx"], rtol=0, atol=tol)
    if case.startswith("mass_ratio"):  # both move off, the light one slower: no more contacts
        vx = traj.velocities[-1, :, 0]
        assert 0.0 <= vx[0] <= vx[1]


@grid
@pytest.mark.parametrize("case", ["near_miss", "touching_at_rest", "touching_comoving", "far_apart",
                                  "lone_disk"])
def test_no_spurious_impulse(case, engine):
    """No contact can happen (or the disks touch without approaching): no velocity changes and
    every disk moves ballistically."""
    scene, traj, _ = _run(case, engine)
    np.testing.assert_allclose(traj.velocities, np.broadcast_to(scene.velocities, traj.velocities.shape),
                               rtol=0, atol=STILL_TOL)
    t = np.arange(scene.steps + 1)[:, None, None] * scene.dt
    np.testing.assert_allclose(traj.positions, scene.positions + t * scene.velocities, rtol=0, atol=1e-9)


@grid
def test_grazing_hit_gives_the_normal_impulse(engine):
    scene, traj, _ = _run("grazing_hit", engine)
    sigma = scene.radii.sum()
    offset = scene.positions[1, 1]
    n = np.array([np.sqrt(1.0 - (offset / sigma) ** 2), offset / sigma])  # contact normal, 0 → 1
    want = n[0] * n  # equal masses, elastic: the target takes (v . n) n
    # pymunk finds the contact after overlap: its normal is ~2 % off at 100 substeps (~30 % at 10)
    np.testing.assert_allclose(traj.velocities[-1, 1], want, rtol=1e-9 if engine == "exact" else 0.05)
    assert sigma - offset == pytest.approx(GRAZE)


def test_simultaneous_squeeze_is_the_limit_of_near_simultaneous():
    """Exact engine: one contact at a time, so a simultaneous squeeze resolves as 'left first';
    moving the right disk 1e-6 s later changes the outcome continuously (by ~1e-6)."""
    _, sim, _ = _run("squeezed_simultaneous", "exact")
    _, near, _ = _run("squeezed_near_simultaneous", "exact")
    np.testing.assert_allclose(sim.velocities[-1], near.velocities[-1], atol=1e-5)
    vx = sim.velocities[-1, :, 0]
    assert vx[0] < 0 < vx[2] and vx[0] <= vx[1] <= vx[2]  # both heavy ones bounce, all separate


def test_inelastic_collapse_ends():
    """e = 0: the exact engine's contact chains end (APPROACH_TOL) and the bodies come to rest
    together against the wall, or move at the common velocity in free space."""
    _, pinned, seconds = _run("inelastic_pinned", "exact")
    assert seconds < TIME_LIMIT
    np.testing.assert_allclose(pinned.velocities[-1], 0.0, atol=1e-9)
    _, chain, _ = _run("inelastic_chain", "exact")
    gaps = np.diff(chain.positions[-1, :, 0]) - 1.0
    np.testing.assert_allclose(gaps, 0.0, atol=1e-9)  # touching, not overlapping, not apart


def test_pymunk_iterations_fix_the_squeeze():
    """The knob behind PYMUNK_ENERGY_LOST: with 1,000 solver iterations the squeeze is elastic."""
    scene = HARD_CASES["squeezed_simultaneous"]()
    traj = simulate(scene, engine="pymunk", substeps=PYMUNK_SUBSTEPS, iterations=1000)
    energy = q.kinetic_energy(traj.velocities, scene.masses)
    assert abs(energy[-1] / energy[0] - 1) < 1e-6


def test_pymunk_default_substeps_do_not_tunnel():
    """The default (100 substeps, as the datasets use) keeps two 0.05 m disks closing at 30 m/s
    apart; at 10 substeps they move 0.3 m per substep, 3× their radii sum, and pass through."""
    scene = HARD_CASES["fast_small_disks"]()
    assert PymunkSettings().substeps == PYMUNK_SUBSTEPS
    traj = simulate(scene, engine="pymunk")
    assert traj.positions[-1, 0, 0] < traj.positions[-1, 1, 0]
    coarse = simulate(scene, engine="pymunk", substeps=10)
    assert coarse.positions[-1, 0, 0] > coarse.positions[-1, 1, 0]

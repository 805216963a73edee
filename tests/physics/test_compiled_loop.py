"""The solver engine's compiled path (``compiled_loop.py``) against the torch frame solver and the exact engine.

Frame by frame (each frame started from the torch path's own state) the two paths end on the same
state to round-off, 1e-12 m, m/s and rad/s, on chains, pile-ups, a crowded box, walls, rough disks and
e = 0.5; a batch of small scenes agrees over whole rollouts too (the same arithmetic in the same order).
Whole rollouts also match the exact engine to 1e-9. The compile is cached (numba ``cache=True``).
"""
import numpy as np
import pytest

pytest.importorskip("numba")

from pignn import Scene, simulate  # noqa: E402
from pignn.data.lattice import lattice_scene  # noqa: E402
from pignn.data.sampler import SamplerConfig, sample_scenes  # noqa: E402
from pignn.physics import frame_solver, solver_engine  # noqa: E402
from pignn.physics.exact import EventLimitError  # noqa: E402

SAME = 1e-12  # m, m/s, rad/s: the compiled and torch paths after one frame from the same state
ROLLOUT = 1e-12  # the same over whole rollouts of small scenes (one frame's arithmetic, in one order)
EXACT = 1e-9  # m, m/s, rad/s, rad: either path against the exact engine over a whole rollout


def _rough(scenes, seed, mu=(0.05, 0.8), spin=2.0):
    rng = np.random.default_rng(seed)
    return [Scene(s.positions, s.velocities, s.masses, s.radii, s.restitution, s.box, s.steps, s.dt,
                  friction=float(rng.uniform(*mu)), angular_velocities=rng.normal(0.0, spin, s.n)) for s in scenes]


def _sampled(n, count, seed, **cfg):
    return sample_scenes(SamplerConfig(n_bodies=[n], **cfg), count, seed)


def _chains():
    three = Scene([[0.0, 0.0], [1.05, 0.0], [2.1, 0.0]], [[4.0, 0.0], [0.0, 0.0], [0.0, 0.0]], [1.0] * 3, [0.5] * 3)
    wall = Scene([[0.0, 0.0], [1.05, 0.0]], [[5.0, 0.0], [0.0, 0.0]], [1.0, 1.0], [0.5, 0.5], box=(-2.0, -2.0, 1.65, 2.0))
    cradle = Scene([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [3.0, 0.0]], [[2.0, 0.0], [0.0, 0.0], [0.0, 0.0], [-1.0, 0.0]],
                   [1.0, 2.0, 1.0, 3.0], [0.5] * 4, restitution=0.5)  # touching at t = 0: simultaneous contacts
    return [three, wall, cradle]


def _crowded(seed=1, n=300):
    return lattice_scene(n, 0.3, np.random.default_rng(seed), (0.2, 0.4), boxed=True)


CASES = {
    "chains": lambda: _chains(),
    "aimed": lambda: _sampled(5, 30, 11, layout="aimed"),
    "pile-ups": lambda: _sampled(8, 4, 12, layout="pileup") + _sampled(20, 4, 13, layout="pileup"),
    "walls": lambda: _sampled(5, 12, 14, box=(0.0, 0.0, 10.0, 10.0)),
    "inelastic": lambda: _sampled(5, 12, 15, layout="aimed", restitution=(0.5, 0.5)),
    "rough": lambda: _rough(_sampled(5, 12, 16, layout="aimed", restitution=(0.5, 1.0))
                            + _sampled(5, 6, 17, box=(0.0, 0.0, 10.0, 10.0)) + _sampled(10, 4, 18, layout="pileup"), 19),
    "crowded box": lambda: [_crowded()],
    "rough crowded box": lambda: _rough([_crowded(2)], 20, mu=(0.3, 0.3)),
    "sparse, free": lambda: [lattice_scene(400, 0.05, np.random.default_rng(3), (0.2, 0.4), velocity_sigma=1.0)],
}


def _same(a, b, tol):
    worst = max(np.abs(a.positions - b.positions).max(), np.abs(a.velocities - b.velocities).max())
    assert (a.angular_velocities is None) == (b.angular_velocities is None)
    if a.angular_velocities is not None:
        worst = max(worst, np.abs(a.angular_velocities - b.angular_velocities).max(), np.abs(a.angles - b.angles).max())
    assert worst <= tol, worst
    return worst


@pytest.mark.parametrize("case", list(CASES))
def test_the_compiled_path_ends_each_frame_where_the_torch_path_does(case):
    scenes, steps = CASES[case](), 10
    torch_path = solver_engine.rollout(scenes, [steps] * len(scenes), compiled=False)
    for k in range(steps):
        starts = [s.with_state_unchecked(t.positions[k], t.velocities[k],
                                         None if t.angular_velocities is None else t.angular_velocities[k])
                  for s, t in zip(scenes, torch_path)]
        for one, t in zip(solver_engine.rollout(starts, [1] * len(starts)), torch_path):
            np.testing.assert_allclose(one.positions[1], t.positions[k + 1], atol=SAME, rtol=0)
            np.testing.assert_allclose(one.velocities[1], t.velocities[k + 1], atol=SAME, rtol=0)
            if t.angular_velocities is not None:
                np.testing.assert_allclose(one.angular_velocities[1], t.angular_velocities[k + 1], atol=SAME, rtol=0)
                np.testing.assert_allclose(one.angles[1], t.angles[k + 1] - t.angles[k], atol=SAME, rtol=0)
    compiled = solver_engine.rollout(scenes, [steps] * len(scenes))
    assert [c.collisions for c in compiled] == [t.collisions for t in torch_path]


@pytest.mark.parametrize("case", ["chains", "aimed", "pile-ups", "walls", "inelastic", "rough"])
def test_a_batch_of_small_scenes_rolls_out_as_the_torch_path_does(case):
    scenes = CASES[case]()
    compiled = simulate(scenes, steps=30, engine="solver")
    for a, b in zip(compiled, solver_engine.rollout(scenes, [30] * len(scenes), compiled=False)):
        _same(a, b, ROLLOUT)
        assert a.collisions == b.collisions


@pytest.mark.parametrize("case", list(CASES))
def test_the_compiled_path_is_the_exact_engine(case):
    scenes = CASES[case]()
    compiled = simulate(scenes, steps=10, engine="solver")
    exact = simulate(scenes, steps=10, engine="exact")
    assert sum(t.collisions for t in exact) >= 1
    for a, b in zip(compiled, exact):
        _same(a, b, EXACT)
        assert a.collisions == b.collisions + (b.wall_collisions or 0)


def test_the_same_batch_gives_the_same_frames_bit_for_bit():
    scenes = CASES["rough"]() + [_crowded(4, 120)]
    first, again = (simulate(scenes, steps=8, engine="solver") for _ in range(2))
    for a, b in zip(first, again):
        assert np.array_equal(a.positions, b.positions) and np.array_equal(a.velocities, b.velocities)
        assert a.collisions == b.collisions


def test_a_mixed_batch_keeps_its_order_steps_and_fields():
    """Small and big scenes, smooth and rough, two dt and their own step counts: each trajectory is its
    scene's, with ω and angles exactly for the rough ones."""
    small, rough = CASES["walls"]()[:2], CASES["rough"]()[:2]
    slow = Scene(small[0].positions, small[0].velocities, small[0].masses, small[0].radii, box=small[0].box, dt=0.05)
    scenes = [small[0], _crowded(5, 100), rough[0], slow, small[1], rough[1]]
    steps = [3, 5, 4, 6, 2, 7]
    out = solver_engine.rollout(scenes, steps)
    for s, k, t in zip(scenes, steps, out):
        alone = solver_engine.rollout([s], [k], compiled=False)[0]
        assert t.positions.shape == (k + 1, s.n, 2) and t.dt == s.dt
        assert (t.angular_velocities is not None) == s.is_rough == (t.angles is not None)
        _same(t, alone, 1e-9)


def test_past_the_cap_the_engine_names_the_scene_and_the_frame(monkeypatch):
    chain = Scene([[0.0, 0.0], [1.05, 0.0], [2.1, 0.0]], [[4.0, 0.0], [0.0, 0.0], [0.0, 0.0]],
                  [1.0, 1.0, 1.0], [0.5, 0.5, 0.5], source="chain.json")
    free = Scene([[0.0, 0.0]], [[1.0, 0.0]], [1.0], [0.5])
    monkeypatch.setattr(frame_solver, "MAX_EVENTS_PER_FRAME", 1)
    with pytest.raises(EventLimitError, match=r"scene 1 \(chain.json\), frame 1: more than 1 event iterations"):
        simulate([free, chain], steps=3, engine="solver")
    big = _crowded(6, 100)
    with pytest.raises(EventLimitError, match=r"scene 1 \(lattice N=100 .*\), frame 1: more than 2 contacts in the frame"):
        simulate([free, big], steps=3, engine="solver")


def test_without_the_compiled_path_the_torch_solver_runs(monkeypatch):
    calls = []
    original = solver_engine.resolve_frame

    def spy(*args, **kwargs):
        calls.append(1)
        return original(*args, **kwargs)

    monkeypatch.setattr(solver_engine, "resolve_frame", spy)
    scenes = CASES["chains"]()
    compiled = simulate(scenes, steps=2, engine="solver")
    assert not calls
    monkeypatch.setattr(solver_engine, "COMPILED", False)  # what a machine without numba gets
    for a, b in zip(simulate(scenes, steps=2, engine="solver"), compiled):
        _same(a, b, ROLLOUT)
    assert len(calls) == 2

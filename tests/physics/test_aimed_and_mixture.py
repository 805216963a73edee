"""The aimed layout (DESIGN §6), scene mixtures, and the solver as an engine."""
import numpy as np
import pytest

from pignn.data.sampler import AIMED_POINT_SPREAD, SamplerConfig, pileup_half_side, sample_scenes
from pignn.physics.engines import simulate
from pignn.physics.exact import rollout


def test_aimed_scenes_collide_sit_in_their_square_and_repeat_for_a_seed():
    cfg = SamplerConfig(layout="aimed")
    scenes = sample_scenes(cfg, 30, 4)
    for s in scenes:
        half = pileup_half_side(s.n)
        assert np.all(np.abs(s.positions) + s.radii[:, None] <= half + 1e-12)
        assert rollout(s, s.steps).collisions > 0  # a scene with no contact is redrawn
    again = sample_scenes(cfg, 30, 4)
    assert all(np.array_equal(a.velocities, b.velocities) for a, b in zip(scenes, again))


def test_aimed_velocities_point_near_one_common_point():
    # with 20 bodies, the lines of motion pass close to a shared point: the spread of their
    # closest approaches to the median point is a fraction of the square's side
    for s in sample_scenes(SamplerConfig(layout="aimed", n_bodies=(20,)), 5, 1):
        u = s.velocities / np.linalg.norm(s.velocities, axis=1, keepdims=True)
        normal = np.stack([-u[:, 1], u[:, 0]], 1)
        # least-squares point nearest every line p_i + t u_i
        a = np.einsum("ni,nj->ij", normal, normal)
        point = np.linalg.solve(a, np.einsum("ni,nj,nj->i", normal, normal, s.positions))
        miss = np.abs(np.einsum("ni,ni->n", s.positions - point, normal))
        assert np.median(miss) < 0.5 * 2 * pileup_half_side(20)
        assert np.linalg.norm(point) < 4 * AIMED_POINT_SPREAD * 2 * pileup_half_side(20)


def test_a_mixture_draws_each_component_in_its_share():
    cfg = SamplerConfig(mixture=((3, {"box": [-5.0, -5.0, 5.0, 5.0], "n_bodies": [5]}), (1, {"layout": "aimed"})))
    scenes = sample_scenes(cfg, 200, 0)
    boxed = sum(s.box is not None for s in scenes)
    assert 120 < boxed < 180 and all(s.n == 5 for s in scenes if s.box is not None)
    assert all(s.source == "sampler:aimed" for s in scenes if s.box is None)


@pytest.mark.parametrize("component, message", [
    ({"mixture": ()}, "cannot hold a mixture"), ({"colour": 1}, "unknown mixture field"),
])
def test_a_bad_mixture_is_refused_naming_what(component, message):
    with pytest.raises(ValueError, match=message):
        SamplerConfig(mixture=((1, component),))


def test_the_solver_engine_is_the_exact_engine_on_a_crowded_box():
    cfg = SamplerConfig(n_bodies=(20,), radius=(0.2, 0.45), box=(-3.5, -3.5, 3.5, 3.5), restitution=(0.8, 1.0), aim=0.0)
    scenes = sample_scenes(cfg, 4, 3)
    fast, truth = simulate(scenes, 10, "solver"), simulate(scenes, 10, "exact")
    for a, b in zip(fast, truth):
        assert a.positions.shape == b.positions.shape == (11, 20, 2)
        assert np.abs(a.positions - b.positions).max() < 1e-9 and np.abs(a.velocities - b.velocities).max() < 1e-9


def test_the_solver_engine_takes_no_options():
    scene = sample_scenes(SamplerConfig(), 1, 0)[0]
    with pytest.raises(ValueError, match="engine 'solver' takes no options, got substeps"):
        simulate(scene, 5, "solver", substeps=10)

"""The learned simulator on every hard case of ``tests.hard_cases``.

The model is ``pignn.load_model()`` (the shipped checkpoint) when that works; otherwise
a LearnedSimulator with random weights and a normaliser fitted on sampler scenes (no
training). The structural guarantees hold for any weights and are asserted for both:
finite output or a ``diverged`` flag with a warning (never NaN), no body leaving the box,
momentum to round-off in free space (impulse decoder), exact ballistic motion where no
contact can happen, a finite 500-frame rollout. Energy and contact-quality assertions
need a trained model and are skipped (with the reason) for random weights.
"""
from __future__ import annotations

import functools
import warnings
from dataclasses import dataclass

import numpy as np
import pytest
import torch

from pignn.model.api import PretrainedModel, state_from_scenes
from pignn.model.decoders import ImpulseDecoder
from pignn.model.simulator import LearnedSimulator
from pignn.physics import quantities as q
from tests.hard_cases import HARD_CASES, LONG_STEPS
from pignn.data.sampler import SamplerConfig, sample_scenes

MOMENTUM_TOL = 1e-6  # relative to Σ m|v(0)|, free space, impulse decoder
BALLISTIC_TOL = 1e-9  # m; a body with no possible contact moves as p0 + v0 t
WALL_TOL = 1e-9  # relative to the radius; keep_in_box clamps every body inside
# relative; the shipped model's response cannot create energy (model/response.py), so no elastic hard case
# may end a frame above its initial energy beyond round-off: a disk squeezed between two at once included
# (the earlier, unbounded response gained 4.5 % there)
ENERGY_GAIN_TOL = 1e-12
NOT_TRAINED = "random weights (no shipped checkpoint): energy and contact quality need training"


@dataclass
class Model:
    model: PretrainedModel
    trained: bool
    source: str


@pytest.fixture(scope="module")
def model() -> Model:
    """The shipped learned model (trained weights); random weights, marked trained=False, only when no
    checkpoint ships. A checkpoint that ships but fails to load fails here."""
    from pignn.model.checkpoint import SHIPPED, load_model

    if SHIPPED.is_file():
        return Model(load_model(), True, "load_model()")
    torch.manual_seed(0)
    sim = LearnedSimulator(hidden=32, layers=2, heads=4)
    scenes = sample_scenes(SamplerConfig(steps=2), 64, seed=0)
    sim.fit_normaliser([state_from_scenes(scenes[k:k + 16]) for k in range(0, 64, 16)])
    return Model(PretrainedModel.from_simulator(sim), False, "random weights (no shipped checkpoint)")


@functools.lru_cache(maxsize=None)
def _rollout_cached(case: str, model_id: int, model: PretrainedModel):
    scene = HARD_CASES[case]()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        traj = model.rollout(scene)
    warned = any("diverged" in str(w.message) for w in caught if issubclass(w.category, RuntimeWarning))
    return scene, traj, warned


def _rollout(model: Model, case: str):
    return _rollout_cached(case, id(model.model), model.model)


CASES = sorted(HARD_CASES)
FREE = [c for c in CASES if HARD_CASES[c]().box is None]
BOXED = [c for c in CASES if HARD_CASES[c]().box is not None]
ELASTIC = [c for c in CASES if HARD_CASES[c]().restitution == 1.0]


@pytest.mark.parametrize("case", CASES)
def test_finite_or_flagged_never_nan(model, case, record_property):
    record_property("model", model.source)
    scene, traj, warned = _rollout(model, case)
    assert traj.positions.shape == traj.velocities.shape == (scene.steps + 1, scene.n, 2)
    assert np.isfinite(traj.positions).all() and np.isfinite(traj.velocities).all()
    assert traj.diverged == warned  # a diverged rollout says so, and only then
    if traj.diverged:
        assert traj.to_dict()["diverged"] is True  # the flag reaches the output file


@pytest.mark.parametrize("case", BOXED)
def test_no_body_leaves_the_box(model, case):
    scene, traj, _ = _rollout(model, case)
    assert q.wall_penetration(traj.positions, scene.radii, scene.box).max() <= WALL_TOL


@pytest.mark.parametrize("case", FREE)
def test_momentum_conserved_in_free_space(model, case):
    if not isinstance(model.model.simulator.decoder, ImpulseDecoder):
        pytest.skip("node decoder: momentum is learned, not built in")
    scene, traj, _ = _rollout(model, case)
    mom = q.momentum(traj.velocities, scene.masses)
    scale = q.momentum_scale(scene.velocities, scene.masses)
    if scale == 0:
        assert np.abs(mom).max() <= MOMENTUM_TOL
    else:
        assert np.abs(mom - mom[0]).max() / scale <= MOMENTUM_TOL


@pytest.mark.parametrize("case", ["lone_disk", "far_apart"])
def test_no_contact_possible_moves_ballistically(model, case):
    """A lone disk, and disks far apart: no edge, no network, no impulse, exact free flight."""
    scene, traj, _ = _rollout(model, case)
    assert not traj.diverged
    t = np.arange(scene.steps + 1)[:, None, None] * scene.dt
    np.testing.assert_allclose(traj.positions, scene.positions + t * scene.velocities, rtol=0,
                               atol=BALLISTIC_TOL)
    np.testing.assert_array_equal(traj.velocities, np.broadcast_to(scene.velocities, traj.velocities.shape))


@pytest.mark.parametrize("case", ["long_rollout", "long_rollout_free"])
def test_500_frame_rollout_is_finite(model, case):
    scene, traj, warned = _rollout(model, case)
    assert scene.steps == LONG_STEPS and traj.steps == LONG_STEPS
    assert np.isfinite(traj.positions).all() and np.isfinite(traj.velocities).all()
    assert traj.diverged == warned


def test_divergence_is_a_flag_and_a_warning_not_nan(model):
    """Force a blow-up (a huge decoder bias) on a copy of the model: flagged, warned, finite. The
    shipped response cannot blow up (its outputs are bounded: a huge bias makes every contact exactly
    elastic), so the blow-up is forced on the same model with the unbounded response."""
    import copy
    from dataclasses import replace

    from pignn.model.event_simulator import EventSimulator

    sim = copy.deepcopy(model.model.simulator)
    if getattr(sim, "turns_disks", False):
        free = EventSimulator(replace(sim.spec, response="free"))
        free.normaliser.load_state_dict(sim.normaliser.state_dict())
        sim = free
    with torch.no_grad():
        last = [m for m in sim.decoder.modules() if isinstance(m, torch.nn.Linear)][-1]
        last.bias.fill_(1e12)
    scene = HARD_CASES["dense_box"]()
    with pytest.warns(RuntimeWarning, match="diverged"):
        traj = PretrainedModel.from_simulator(sim).rollout(scene, steps=20)
    assert traj.diverged
    assert np.isfinite(traj.positions).all() and np.isfinite(traj.velocities).all()


def test_a_huge_bias_leaves_the_bounded_response_exactly_elastic(model):
    """The same blow-up on the shipped response: its rebound and slip sit at their bounds, so an elastic
    box of disks keeps its energy exactly (no flag, no warning)."""
    import copy

    sim = copy.deepcopy(model.model.simulator)
    if not getattr(sim, "turns_disks", False):
        pytest.skip("the shipped response is not the bounded one")
    with torch.no_grad():
        last = [m for m in sim.decoder.modules() if isinstance(m, torch.nn.Linear)][-1]
        last.bias.fill_(1e12)
    scene = HARD_CASES["dense_box"]()
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        traj = PretrainedModel.from_simulator(sim).rollout(scene, steps=20)
    energy = q.kinetic_energy(traj.velocities, scene.masses)
    assert not traj.diverged and np.abs(energy / energy[0] - 1).max() < 1e-12


@pytest.mark.parametrize("case", ELASTIC)
def test_no_energy_gain_trained(model, case):
    if not model.trained:
        pytest.skip(NOT_TRAINED)
    scene, traj, _ = _rollout(model, case)
    assert not traj.diverged
    energy = q.kinetic_energy(traj.velocities, scene.masses)  # ω starts at 0: spin can only hold energy lost here
    assert energy.max() <= energy[0] * (1 + ENERGY_GAIN_TOL)


@pytest.mark.parametrize("case", ["near_miss", "touching_at_rest", "touching_comoving"])
def test_no_contact_means_no_edge_and_no_impulse(model, case):
    """A near miss and touching disks that do not approach: the frame solver sees no contact, so
    no impulse fires and Δv is exactly 0, whatever the weights. This binds the solver's contact
    test (approach tolerance, touching pairs), not the network: a solver that fired on touching
    disks at rest, or on a 1e-3 m miss, fails here."""
    scene, traj, _ = _rollout(model, case)
    state = state_from_scenes([scene])
    assert model.model.simulator(state).pairs.shape[1] == 0
    np.testing.assert_array_equal(traj.velocities, np.broadcast_to(scene.velocities, traj.velocities.shape))

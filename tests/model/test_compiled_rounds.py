"""The learned model's compiled rounds (``physics/compiled_rounds.py``) against its torch loop.

Without a gradient, a batch of small scenes runs each frame's rounds compiled: one numba call per round
between two calls of the learned response. Frame by frame, each frame started from the torch path's
own state, the two paths give the same StepOutput to 1e-12 (m, m/s, rad/s, N s). They do so on chains,
pile-ups, a crowded box of 20 disks, walls, rough disks (μ, ω) and e = 0.5, with random weights. The
torch loop's bookkeeping that decides which contacts share a response call is kept too: a body that
outruns its speed bound makes its scene solve again, alone. And past the event cap both fly the rest.
"""
import copy
import hashlib
import inspect
from dataclasses import replace

import numpy as np
import pytest
import torch

pytest.importorskip("numba")

from pignn.data.sampler import SamplerConfig, sample_scenes  # noqa: E402
from pignn.model import event_simulator  # noqa: E402
from pignn.model.api import PretrainedModel, state_from_scenes  # noqa: E402
from pignn.model.event_simulator import EventSimulator  # noqa: E402
from pignn.model.response import ContactResponse  # noqa: E402
from pignn.physics import compiled_loop, compiled_rounds, frame_solver  # noqa: E402
from pignn.physics.contact_kernel import eq4_response  # noqa: E402
from pignn.physics.scene import Scene  # noqa: E402

from .test_simulator import shake_weights  # noqa: E402

SAME = 1e-12  # m, m/s, rad/s, N s: one frame of the two paths from the same state
FIELDS = ("pos", "vel", "dv", "pos_raw", "impulse", "wall_impulse", "spin", "turn")  # StepOutput's floats
INDICES = ("edge_index", "pairs", "wall_body", "wall_side")


def _sim(response: str, seed: int = 0) -> EventSimulator:
    torch.manual_seed(seed)
    return shake_weights(EventSimulator(hidden=16, layers=1, heads=2, response=response), std=0.2, seed=seed).eval()


def _sampled(n, count, seed, **cfg):
    return sample_scenes(SamplerConfig(n_bodies=[n], **cfg), count, seed)


def _rough(scenes, seed):
    rng = np.random.default_rng(seed)
    return [Scene(s.positions, s.velocities, s.masses, s.radii, s.restitution, s.box, s.steps, s.dt,
                  friction=float(rng.uniform(0.05, 0.8)), angular_velocities=rng.normal(0.0, 2.0, s.n)) for s in scenes]


def _chains():
    three = Scene([[0.0, 0.0], [1.05, 0.0], [2.1, 0.0]], [[4.0, 0.0], [0.0, 0.0], [0.0, 0.0]], [1.0] * 3, [0.5] * 3)
    wall = Scene([[0.0, 0.0], [1.05, 0.0]], [[5.0, 0.0], [0.0, 0.0]], [1.0, 1.0], [0.5, 0.5],
                 box=(-2.0, -2.0, 1.65, 2.0))
    cradle = Scene([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [3.0, 0.0]], [[2.0, 0.0], [0.0, 0.0], [0.0, 0.0], [-1.0, 0.0]],
                   [1.0, 2.0, 1.0, 3.0], [0.5] * 4, restitution=0.5)  # touching at t = 0: simultaneous contacts
    return [three, wall, cradle]


def _outrunning():
    """A heavy disk into ever lighter ones: the lightest outruns its speed bound and reaches a disk that
    was no candidate of its bound (the torch loop solves this scene again). One frame only: with random
    weights its next frames collapse into thousands of contacts, on either path."""
    x = [0.0, 0.25, 0.5, 0.75, 2.65]
    return Scene([[v, 0.0] for v in x], [[4.0, 0.0]] + [[0.0, 0.0]] * 4, [5.0, 0.5, 0.05, 0.005, 1.0], [0.1] * 5)


CASES = {
    "chains": _chains,
    "pile-ups": lambda: _sampled(8, 3, 12, layout="pileup") + _sampled(20, 3, 13, layout="pileup"),
    "crowded box of 20": lambda: _sampled(20, 3, 21, box=(-3.5, -3.5, 3.5, 3.5), radius=(0.2, 0.45),
                                          restitution=(0.8, 1.0), aim=0.0),
    "walls": lambda: _sampled(5, 8, 14, box=(0.0, 0.0, 10.0, 10.0)),
    "e = 0.5": lambda: _sampled(5, 8, 15, layout="aimed", restitution=(0.5, 0.5)),
    "rough": lambda: _rough(_sampled(5, 6, 16, layout="aimed", restitution=(0.5, 1.0))
                            + _sampled(5, 4, 17, box=(0.0, 0.0, 10.0, 10.0))
                            + _sampled(10, 2, 18, layout="pileup"), 19),
    "mixed batch": lambda: (_sampled(5, 4, 22, layout="aimed") + _sampled(20, 2, 23, layout="pileup")
                            + _sampled(5, 3, 24, box=(0.0, 0.0, 10.0, 10.0))),
}


def _torch_twin(sim: EventSimulator) -> EventSimulator:
    twin = copy.deepcopy(sim)
    twin.compiled = False
    return twin


def _counting(monkeypatch) -> list:
    calls = []
    solve = compiled_rounds.resolve_frame
    monkeypatch.setattr(compiled_rounds, "resolve_frame", lambda *a, **k: calls.append(1) or solve(*a, **k))
    return calls


def _worst(a, b) -> float:
    """Largest difference of two StepOutputs' floats; their indices must be equal."""
    for name in INDICES:
        assert torch.equal(getattr(a, name), getattr(b, name)), name
    worst = 0.0
    for name in FIELDS:
        x, y = getattr(a, name), getattr(b, name)
        assert (x is None) == (y is None), name
        if x is not None:
            assert x.shape == y.shape, name
            worst = max(worst, float((x - y).abs().max()) if x.numel() else 0.0)
    return worst


@pytest.mark.parametrize("form", ["bounded", "free"])
@pytest.mark.parametrize("case", list(CASES))
def test_each_compiled_frame_ends_where_the_torch_loops_does(case, form, monkeypatch):
    sim = _sim(form)
    twin, calls = _torch_twin(sim), _counting(monkeypatch)
    state = state_from_scenes(CASES[case](), rough=sim.turns_disks)
    contacts = 0
    with torch.inference_mode():
        for _ in range(6):
            ours, theirs = sim(state), twin(state)
            assert _worst(ours, theirs) <= SAME
            contacts += theirs.pairs.shape[1] + len(theirs.wall_body)
            spin = state.spin if theirs.spin is None else theirs.spin
            state = replace(state, pos=theirs.pos, vel=theirs.vel, spin=spin)
    assert len(calls) == 6 and contacts > 0


def test_a_body_that_outruns_its_bound_solves_its_scene_again_as_the_torch_loop_does():
    torch.manual_seed(3)
    head = ContactResponse(8, 8, "bounded").eval()
    scenes = _sampled(5, 3, 25, layout="aimed") + [_outrunning()] + _sampled(20, 1, 26, layout="pileup")
    s = state_from_scenes(scenes, rough=True)
    args = (s.pos, s.vel, s.mass, s.radius, s.restitution, s.batch, s.box, 0.1, s.num_scenes)
    for response in (eq4_response, lambda c: head(c, None)):
        with torch.inference_mode():
            ours = compiled_rounds.resolve_frame(*args, response=response, spin=s.spin, friction=s.friction)
            theirs = frame_solver.resolve_frame(*args, response=response, spin=s.spin, friction=s.friction)
        assert bool(theirs.re_solved[3]) and torch.equal(ours.re_solved, theirs.re_solved)
        for name in ("pairs", "wall_body", "wall_side", "events", "capped"):
            assert torch.equal(getattr(ours, name), getattr(theirs, name)), name
        for name in ("pos", "vel", "spin", "turn", "pair_impulse", "pair_shift", "pair_time"):
            assert float((getattr(ours, name) - getattr(theirs, name)).abs().max()) <= SAME, name


def test_past_the_event_cap_both_paths_fly_the_rest_of_the_frame_and_warn(monkeypatch):
    monkeypatch.setattr(frame_solver, "MAX_EVENTS_PER_FRAME", 2)
    sim = _sim("bounded")
    state = state_from_scenes(_chains() + _sampled(5, 3, 15, layout="aimed"), rough=True)  # the cradle: 3 contacts
    with torch.inference_mode():
        with pytest.warns(RuntimeWarning, match="MAX_EVENTS_PER_FRAME"):
            theirs = _torch_twin(sim)(state)
        with pytest.warns(RuntimeWarning, match="MAX_EVENTS_PER_FRAME"):
            ours = sim(state)
    assert _worst(ours, theirs) <= SAME


def test_a_rollout_runs_compiled_and_gives_the_torch_loops_frames(monkeypatch):
    sim, calls = _sim("bounded"), _counting(monkeypatch)
    scenes = _sampled(5, 12, 27, layout="aimed") + _sampled(5, 4, 28, box=(0.0, 0.0, 10.0, 10.0))
    ours, theirs = PretrainedModel(sim).rollout(scenes, 10), PretrainedModel(_torch_twin(sim)).rollout(scenes, 10)
    assert len(calls) == 10
    for a, b in zip(ours, theirs):
        for x, y in ((a.positions, b.positions), (a.velocities, b.velocities),
                     (a.angular_velocities, b.angular_velocities), (a.angles, b.angles)):
            assert (x is None) == (y is None) and (x is None or np.abs(x - y).max() <= SAME)


def test_the_torch_loop_runs_under_a_gradient_for_a_big_scene_and_when_switched_off(monkeypatch):
    sim, calls = _sim("bounded"), _counting(monkeypatch)
    small = state_from_scenes(_sampled(5, 2, 29, layout="aimed"), rough=True)
    sim(small)  # training: a gradient is asked
    with torch.inference_mode():
        sim(state_from_scenes(_sampled(frame_solver.SPLIT_MIN_BODIES + 1, 1, 30), rough=True))  # a big scene
        _torch_twin(sim)(small)
        monkeypatch.setattr(event_simulator, "COMPILED", False)
        sim(small)
    assert not calls
    with torch.no_grad():
        monkeypatch.setattr(event_simulator, "COMPILED", True)
        sim(small)
    assert len(calls) == 1


def test_the_kernels_compile_cache_goes_stale_when_compiled_loop_changes():
    # numba stamps a cache with the kernel's own file only; the rounds call compiled_loop's functions
    with open(inspect.getfile(compiled_loop), "rb") as f:
        theirs = hashlib.sha256(f.read()).digest()
    assert compiled_rounds._round._cache._cache_file._source_stamp[1] == theirs

"""Under ``torch.inference_mode`` the contact kernel leaves out the guards a gradient needs
(``contact_time``, ``wall_time``, ``safe_norm``). These tests hold the unguarded paths to the
guarded ones bit for bit, on the cases the guards exist for, and a crowded frame of the solver to
the same frame solved with gradients possible. The engine's eq. 4, which the event loop applies
without building Contacts, is held to eq. 4 handed over as a response.
"""
import numpy as np
import pytest
import torch

from pignn.data.lattice import lattice_scene
from pignn.physics import contact_kernel as kernel
from pignn.physics import frame_solver as fs
from pignn.physics.neighbours import safe_norm

from .test_frame_solver import _batch
from .test_kernel_vs_exact import _grazing_pairs, _touching_pairs

RNG = np.random.default_rng(11)


def _both(fn, *args):
    """fn(*args) with gradients possible (the guarded path) and under inference mode (the fast one)."""
    guarded = fn(*(torch.tensor(a) for a in args))
    with torch.inference_mode():
        fast = fn(*(torch.tensor(a) for a in args))
    return guarded, fast


def _pair_cases() -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    random = (RNG.normal(size=(2000, 2)) * 2, RNG.normal(size=(2000, 2)) * 3, RNG.uniform(0.2, 2.0, 2000))
    at_rest = (RNG.normal(size=(50, 2)), np.zeros((50, 2)), RNG.uniform(0.2, 2.0, 50))  # a = 0: 0/0 guarded
    head_on = np.array([[1.0, 0.0], [0.5, 0.0]]), np.array([[-1.0, 0.0], [-2.0, 0.0]]), np.array([0.5, 0.5])
    return [random, _grazing_pairs(2000, RNG), _touching_pairs(2000, RNG), at_rest, head_on]


@pytest.mark.parametrize("case", range(5))
def test_contact_time_is_the_same_bit_for_bit_without_the_guards(case):
    guarded, fast = _both(kernel.contact_time, *_pair_cases()[case])
    assert torch.equal(guarded, fast)
    assert torch.isfinite(guarded).any() or case == 3
    assert not torch.isnan(fast).any()


def test_wall_time_is_the_same_bit_for_bit_without_the_guards():
    n = 3000
    pos = RNG.uniform(-4.0, 4.0, (n, 2))
    vel = RNG.normal(size=(n, 2))
    vel[:300] = 0.0  # no motion at a wall: a 1/0 the guarded path keeps out
    vel[300:600, 0] = kernel.APPROACH_TOL / 2  # slower than the tolerance: no approach
    box = np.tile([-5.0, -5.0, 5.0, 5.0], (n, 1))
    box[600:900] = np.nan  # free space
    guarded, fast = _both(kernel.wall_time, pos, vel, RNG.uniform(0.2, 0.5, n), box)
    assert torch.equal(guarded, fast)
    assert torch.isinf(fast[600:900]).all() and torch.isinf(fast[:300]).all()


def test_safe_norm_is_the_same_bit_for_bit_without_the_guard():
    x = RNG.normal(size=(500, 2))
    x[:20] = 0.0
    guarded, fast = _both(safe_norm, x)
    assert torch.equal(guarded, fast)


def test_a_crowded_frame_is_the_same_with_and_without_the_guards(monkeypatch):
    """The whole solver path (windows, clusters, walls, re-solves): inference mode changes no bit. A
    tight skin on the speed bounds, so that some bodies outrun them and a cluster is solved again."""
    monkeypatch.setattr(fs, "SPLIT_SKIN_RMS", 0.5)
    scene = lattice_scene(300, 0.3, np.random.default_rng(3), radius=(0.2, 0.4), velocity_sigma=1.0, boxed=True)
    args = _batch([scene], [(scene.positions, scene.velocities)])
    guarded = fs.resolve_frame(*args, 0.1, 1)
    with torch.inference_mode():
        fast = fs.resolve_frame(*args, 0.1, 1)
    assert int(guarded.events.sum()) > 20  # a crowded frame, walls included
    assert len(guarded.wall_body) > 0 and bool(guarded.re_solved.any())  # walls and a re-solve
    for name in ("pos", "vel", "pairs", "pair_impulse", "pair_shift", "pair_time", "wall_impulse"):
        assert torch.equal(getattr(guarded, name), getattr(fast, name)), name


@pytest.mark.parametrize("scenes", ["crowded box", "small boxes"])
def test_the_engines_eq4_without_contacts_is_eq4_through_the_response(scenes):
    """The event loop gives eq. 4 its per-contact −(1+e) m_r made once a window and builds no Contacts
    (an engine); any other response gets Contacts, pairs and walls in one call. Eq. 4 handed over as
    such a response gives the same frame, bit for bit: a crowded box (windows and clusters) and a
    batch of small boxed scenes (one unit a scene), both with walls."""
    rng = np.random.default_rng(6)
    if scenes == "crowded box":
        batch = [lattice_scene(300, 0.3, rng, radius=(0.2, 0.4), velocity_sigma=1.0, boxed=True)]
    else:
        batch = [lattice_scene(12, 0.3, rng, radius=(0.2, 0.4), velocity_sigma=2.0, boxed=True) for _ in range(8)]
    args = _batch(batch, [(s.positions, s.velocities) for s in batch])
    with torch.inference_mode():
        engine = fs.resolve_frame(*args, 0.1, len(batch))
        handed = fs.resolve_frame(*args, 0.1, len(batch), response=lambda c: kernel.eq4_response(c))
    assert len(engine.wall_body) > 0 and int(engine.events.sum()) > 10
    for name in ("pos", "vel", "pairs", "pair_impulse", "pair_shift", "pair_time", "wall_body", "wall_side",
                 "wall_impulse", "wall_shift", "events"):
        assert torch.equal(getattr(engine, name), getattr(handed, name)), name

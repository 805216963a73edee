"""The eq. 4 prior (model.prior=true, correction still zero) is the exact engine for one frame.

This checks the pair frame, the signs, the −t*·J position correction, the wall ghosts and
the sequential resolution of shared contacts together, through the real decoder."""
import numpy as np
import pytest

from pignn.model.api import state_from_scenes
from pignn.model.simulator import LearnedSimulator
from pignn.physics.engines import simulate
from pignn.physics.quantities import kinetic_energy, momentum
from pignn.physics.scene import Scene


def prior_only():
    return LearnedSimulator(hidden=16, layers=1, heads=2, prior=True)  # last decoder layer starts at 0


def one_step(scene):
    out = prior_only()(state_from_scenes([scene]))
    return out, simulate(scene, steps=1, engine="exact")


@pytest.mark.parametrize("e", [1.0, 0.6])
def test_prior_pair_step_matches_exact_engine(e):
    # an oblique hit at t ≈ 0.04 s, mid-frame, unequal masses; plus a free body
    scene = Scene([[0.0, 0.0], [1.15, 0.3], [9.0, 9.0]], [[2.0, 0.5], [-1.5, 0.0], [0.3, 0.1]],
                  [1.0, 3.0, 2.0], [0.5, 0.5, 0.4], restitution=e)
    out, truth = one_step(scene)
    assert out.num_edges == 2
    assert np.allclose(out.vel.detach().numpy(), truth.velocities[1], atol=1e-9)
    assert np.allclose(out.pos.detach().numpy(), truth.positions[1], atol=1e-9)


@pytest.mark.parametrize("e", [1.0, 0.8])
def test_prior_wall_step_matches_exact_engine(e):
    scene = Scene([[0.6, 1.0], [2.0, 2.0]], [[-1.5, 0.7], [0.2, 0.0]], [2.0, 1.0], [0.5, 0.5],
                  restitution=e, box=(0.0, 0.0, 10.0, 10.0))
    out, truth = one_step(scene)
    assert out.num_edges == 0 and out.num_wall_contacts == 1
    assert np.allclose(out.vel.detach().numpy(), truth.velocities[1], atol=1e-9)
    assert np.allclose(out.pos.detach().numpy(), truth.positions[1], atol=1e-9)


def test_prior_corner_hit_reflects_both_components():
    scene = Scene([[0.55, 0.55]], [[-1.0, -1.0]], [1.0], [0.5], box=(0.0, 0.0, 10.0, 10.0))
    out, truth = one_step(scene)
    assert out.num_wall_contacts == 2
    assert np.allclose(out.vel.detach().numpy(), truth.velocities[1], atol=1e-9)


def test_shared_contacts_are_resolved_in_order_and_keep_energy():
    # a light disk hit from both sides inside one frame (t* 0.02 s and 0.03 s)
    scene = Scene([[-1.1, 0.0], [0.0, 0.0], [1.15, 0.0]], [[5.0, 0.0], [0.0, 0.0], [-5.0, 0.0]],
                  [3.0, 0.5, 3.0], [0.5, 0.5, 0.5])
    out, _ = one_step(scene)
    v = out.vel.detach().numpy()
    assert kinetic_energy(v, scene.masses) == pytest.approx(kinetic_energy(scene.velocities, scene.masses),
                                                             rel=1e-12)
    assert np.allclose(momentum(v, scene.masses), momentum(scene.velocities, scene.masses), atol=1e-12)
    # no pair left approaching: the outer disks move apart from the middle one
    assert v[0, 0] <= v[1, 0] + 1e-12 and v[1, 0] <= v[2, 0] + 1e-12


def test_a_near_miss_gets_no_edge_and_no_impulse_whatever_the_weights():
    import torch

    # passes 1e-3 m wide of contact: the frame solver sees no contact, so the pair gets no edge
    scene = Scene([[0.0, 0.0], [0.2, 1.001]], [[2.0, 0.0], [-2.0, 0.0]], [1.0, 2.0], [0.5, 0.5])
    sim = prior_only()
    for p in sim.decoder.parameters():
        torch.nn.init.normal_(p, std=3.0)
    state = state_from_scenes([scene])
    out = sim(state)
    assert out.num_edges == 0
    assert torch.equal(out.vel, state.vel)


def test_a_chain_pair_gets_a_learned_impulse():
    """Issue 10: B → C, caused inside the frame by A → B, was gated to zero correction before."""
    import torch

    scene = Scene([[0.0, 0.0], [1.05, 0.0], [2.1, 0.0]], [[4.0, 0.0], [0.0, 0.0], [0.0, 0.0]],
                  [1.0, 1.0, 1.0], [0.5, 0.5, 0.5])
    sim = prior_only()
    state = state_from_scenes([scene])
    pure = sim(state)
    assert pure.num_edges == 4  # A–B and B–C: the chain pair is in the graph
    torch.nn.init.normal_(sim.decoder.mlp[-1].weight, std=1.0)
    torch.nn.init.normal_(sim.decoder.mlp[-1].bias, std=1.0)
    moved = sim(state)
    bc = (moved.pairs[0] == 1) & (moved.pairs[1] == 2)
    assert not torch.allclose(moved.impulse[bc], pure.impulse[bc])

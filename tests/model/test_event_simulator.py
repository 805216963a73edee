"""The learned model with exact kinematics (model/event_simulator.py, model/response.py).

What is structure holds for any weights: momentum to round-off, ballistic free bodies, no
network on a frame without edges, rotation symmetry, the order of the bodies. (Mirror symmetry
holds in the response's pair frame but not in the graph context, whose edge features carry the
signed tangential speed.)
What is learned is the response: random weights give a wrong bounce, and e reaches the
network only as an input.
"""
import math

import numpy as np
import pytest
import torch

from pignn.model.api import state_from_scenes
from pignn.model.event_simulator import EventSimulator, LazyContext
from pignn.model.response import ContactResponse, pair_frame_features, slip_frame_features
from pignn.physics.frame_solver import Contacts, eq4_response
from pignn.physics.scene import Scene

from .conftest import cluster_scene
from .test_simulator import shake_weights

TOL = 1e-12


def _sim(small_kwargs, seed=0):
    torch.manual_seed(seed)
    return shake_weights(EventSimulator(**small_kwargs), std=0.2, seed=seed).eval()


def _momentum(state, vel):
    return (state.mass[:, None] * vel).sum(0)


@pytest.mark.parametrize("seed", [0, 2, 4])
def test_momentum_is_conserved_to_round_off_for_random_weights(seed, small_kwargs):
    state = state_from_scenes([cluster_scene(seed, n=7)])
    out = _sim(small_kwargs, seed)(state)
    assert out.pairs.shape[1] > 0  # the frame holds contacts
    scale = float((state.mass * state.vel.norm(dim=1)).sum())
    assert float((_momentum(state, out.vel.detach()) - _momentum(state, state.vel)).norm()) < TOL * scale


def test_a_frame_without_contacts_is_ballistic_and_runs_no_network(small_kwargs, monkeypatch):
    scene = Scene([[0.0, 0.0], [10.0, 0.0]], [[1.0, 0.0], [-1.0, 0.0]], [1.0, 1.0], [0.5, 0.5])
    sim = _sim(small_kwargs)
    calls = []
    monkeypatch.setattr(sim.network, "forward", lambda *a: calls.append(a))
    state = state_from_scenes([scene])
    out = sim(state)
    assert not calls
    assert torch.allclose(out.pos, state.pos + 0.1 * state.vel, atol=1e-15) and torch.equal(out.vel, state.vel)


def _rotate(x, angle):
    c, s = math.cos(angle), math.sin(angle)
    return x @ torch.tensor([[c, s], [-s, c]], dtype=x.dtype)


def test_prediction_rotates_with_the_scene(small_kwargs):
    scene = cluster_scene(3, n=6)
    sim = _sim(small_kwargs)
    base = sim(state_from_scenes([scene]))
    assert base.pairs.shape[1] > 0
    for angle in (0.7, 2.1, -1.3):
        state = state_from_scenes([scene])
        state.pos, state.vel = _rotate(state.pos, angle), _rotate(state.vel, angle)
        out = sim(state)
        assert torch.allclose(out.vel, _rotate(base.vel, angle), atol=1e-5)  # float32 network inside


def test_the_order_of_the_bodies_does_not_matter(small_kwargs):
    scene = cluster_scene(4, n=6)
    perm = np.array([3, 0, 5, 1, 4, 2])
    permuted = Scene(scene.positions[perm], scene.velocities[perm], scene.masses[perm], scene.radii[perm])
    sim = _sim(small_kwargs)
    a, b = sim(state_from_scenes([scene])), sim(state_from_scenes([permuted]))
    assert torch.allclose(b.vel, a.vel[perm], atol=1e-5)


def _head_on(e):
    return Contacts(torch.tensor([[1.0, 0.0]], dtype=torch.float64), torch.tensor([[-2.0, 0.5]], dtype=torch.float64),
                    torch.tensor([1.0], dtype=torch.float64), torch.tensor([3.0], dtype=torch.float64),
                    torch.tensor([e], dtype=torch.float64), torch.tensor([0]), torch.tensor([1]), torch.tensor([0]))


def test_the_response_conserves_the_pairs_momentum_and_depends_on_e_only_as_input():
    torch.manual_seed(0)
    response = ContactResponse(hidden=16, context=0)
    with torch.no_grad():  # off the bounds g = β = 1 it starts at, where every e gives the same elastic contact
        response.head[-1].bias.fill_(0.5)
    for e in (0.3, 1.0):
        x, *_ = slip_frame_features(_head_on(e))
        assert float(x[0, 4]) == e  # e is a feature of the network's input
        assert float(pair_frame_features(_head_on(e))[0][0, 2]) == e  # and of the free form's
    j1, j2 = response(_head_on(0.3), None), response(_head_on(1.0), None)
    assert not torch.allclose(j1, j2)  # e reaches the output through the network
    # a network that learned eq. 4 (g = e, tau = 0) reproduces it; random weights do not
    assert not torch.allclose(j1, eq4_response(_head_on(0.3)), atol=1e-3)


def test_the_response_is_the_same_contact_seen_from_either_body():
    torch.manual_seed(1)
    response = ContactResponse(hidden=16, context=0)
    c = _head_on(0.8)
    swapped = Contacts(-c.normal, -c.rel_vel, c.m_second, c.m_first, c.restitution, c.second, c.first, c.scene)
    assert torch.allclose(response(swapped, None), -response(c, None), atol=1e-12)


def test_training_reaches_the_response_through_the_event_loop(small_kwargs):
    sim = _sim(small_kwargs).train()
    out = sim(state_from_scenes([cluster_scene(5, n=7)]))
    out.vel.pow(2).sum().backward()
    head = [p.grad for p in sim.decoder.head.parameters()]
    assert all(g is not None and torch.isfinite(g).all() and float(g.abs().sum()) > 0 for g in head)


def _eager(monkeypatch):
    """Make every frame compute all embeddings before the first contact (the reference)."""
    def covering(self, contacts):
        return self.of_nodes(torch.ones(len(self.g.active), dtype=torch.bool))
    monkeypatch.setattr(LazyContext, "covering", covering)


def test_embeddings_on_demand_give_the_frame_of_all_embeddings_at_once(small_kwargs, monkeypatch):
    scenes = [cluster_scene(s, n=7) for s in range(3)] + [cluster_scene(9, n=9, box=(-0.6, -0.6, 2.6, 2.6))]
    state = state_from_scenes(scenes)
    sim = _sim(small_kwargs).train()
    lazy = sim(state)
    lazy.vel.pow(2).sum().backward()
    lazy_grads = [p.grad.clone() for p in sim.decoder.head.parameters()]
    sim.zero_grad()
    _eager(monkeypatch)
    eager = sim(state)
    eager.vel.pow(2).sum().backward()
    assert torch.allclose(lazy.vel, eager.vel, rtol=0, atol=1e-12)
    assert torch.allclose(lazy.pos, eager.pos, rtol=0, atol=1e-12)
    for a, p in zip(lazy_grads, sim.decoder.head.parameters()):
        assert torch.allclose(a, p.grad, rtol=1e-5, atol=1e-9)


def test_a_component_where_nothing_fires_runs_no_message_passing(small_kwargs, monkeypatch):
    # bodies 0–1 collide in this frame; bodies 2–3 close 0.01 m of a 0.05 m gap: an edge of the
    # contact graph (within its margin), but no contact
    scene = Scene([[0.0, 0.0], [1.05, 0.0], [10.0, 0.0], [11.05, 0.0]],
                  [[1.0, 0.0], [-1.0, 0.0], [0.05, 0.0], [-0.05, 0.0]], [1.0, 2.0, 1.0, 2.0], [0.5] * 4)
    sim = _sim(small_kwargs)
    state = state_from_scenes([scene])
    graph = sim.preprocess(state)
    assert graph.pairs.shape[1] == 2  # both pairs are edges
    seen = []
    forward = sim.network.forward
    monkeypatch.setattr(sim.network, "forward", lambda x, *a: seen.append(len(x)) or forward(x, *a))
    out = sim(state)
    assert seen == [2]  # one network call, on bodies 0 and 1 alone
    assert out.pairs.tolist() == [[0], [1]]
    assert torch.allclose(out.vel[2:], state.vel[2:].double(), atol=1e-15)


def test_the_event_models_safety_net_clamps_positions_and_reads_no_e():
    from pignn.model.safety import clamp_to_box
    from pignn.model.state import State

    def state(e):
        return State(pos=torch.zeros(2, 2, dtype=torch.float64), vel=torch.zeros(2, 2, dtype=torch.float64),
                     mass=torch.ones(2, dtype=torch.float64), radius=torch.full((2,), 0.5, dtype=torch.float64),
                     restitution=torch.full((2,), e, dtype=torch.float64), batch=torch.tensor([0, 1]),
                     box=torch.tensor([[0, 0, 4, 4], [np.nan] * 4], dtype=torch.float64))
    pos = torch.tensor([[0.5 - 1e-13, 3.9], [-9.0, 9.0]], dtype=torch.float64)
    clamped = clamp_to_box(pos, state(0.5))
    assert torch.equal(clamped[0], torch.tensor([0.5, 3.5], dtype=torch.float64))
    assert torch.equal(clamped[1], pos[1])  # free space: untouched
    assert torch.equal(clamp_to_box(pos, state(1.0)), clamped)  # e plays no part


def test_attention_weights_cover_every_edge_of_the_frame(small_kwargs):
    sim = _sim(small_kwargs)
    state = state_from_scenes([cluster_scene(3, n=7), cluster_scene(4, n=7)])
    edges, alpha = sim.attention_weights(state)
    assert edges.shape[1] == 2 * sim.preprocess(state).pairs.shape[1] > 0
    assert len(alpha) == small_kwargs["layers"] and all(a.shape[0] == edges.shape[1] for a in alpha)

"""The learned simulator: symmetries, conservation by construction, ballistic free bodies,
divergence guard, variants, normaliser buffers."""
import math

import numpy as np
import pytest
import torch

from pignn.model.api import state_from_scenes
from pignn.model.network import EncodeProcess
from pignn.model.safety import keep_in_box
from pignn.model.simulator import LearnedSimulator, State
from pignn.physics.scene import Scene

from .conftest import cluster_scene


def shake_weights(sim, std=0.3, seed=0):
    """Random weights, larger than the default init, so outputs are far from zero."""
    g = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for p in sim.parameters():
            p.copy_(torch.randn(p.shape, generator=g) * std)
    return sim


@pytest.mark.parametrize("attention", [True, False])
def test_processor_is_permutation_equivariant(attention):
    g = torch.Generator().manual_seed(1)
    n, pairs = 7, torch.tensor([[0, 0, 1, 2, 3, 4, 5], [1, 2, 3, 3, 6, 5, 6]])
    ei = torch.cat([pairs, pairs.flip(0)], 1)
    x, ea = torch.randn(n, 5, generator=g), torch.randn(ei.shape[1], 12, generator=g)
    net = EncodeProcess(5, 12, hidden=32, layers=2, heads=4, attention=attention).eval()
    h, e = net(x, ei, ea)
    perm = torch.randperm(n, generator=g)
    inv = torch.argsort(perm)  # new index of old node k is inv[k]
    eperm = torch.randperm(ei.shape[1], generator=g)
    h2, e2 = net(x[perm], inv[ei][:, eperm], ea[eperm])
    assert torch.allclose(h2, h[perm], atol=1e-5)
    assert torch.allclose(e2, e[eperm], atol=1e-5)


def rotate(state: State, angle: float, shift) -> State:
    c, s = math.cos(angle), math.sin(angle)
    rot = torch.tensor([[c, -s], [s, c]], dtype=torch.float64)
    return State(state.pos @ rot.T + torch.tensor(shift, dtype=torch.float64), state.vel @ rot.T,
                 state.mass, state.radius, state.restitution, state.batch, None), rot


@pytest.mark.parametrize("attention", [True, False])
def test_prediction_rotates_with_the_scene(attention, small_kwargs):
    sim = shake_weights(LearnedSimulator(attention=attention, **small_kwargs)).eval()
    state = state_from_scenes([cluster_scene(s) for s in range(4)])
    out = sim(state)
    assert out.num_edges > 0 and out.dv.abs().max() > 1e-2
    moved, rot = rotate(state, 1.234, [7.0, -3.0])
    out2 = sim(moved)
    assert torch.equal(out2.edge_index, out.edge_index)
    assert torch.allclose(out2.dv, out.dv @ rot.T, atol=1e-5)
    assert torch.allclose(out2.pos, out.pos @ rot.T + torch.tensor([7.0, -3.0], dtype=torch.float64),
                          atol=1e-5)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_impulse_decoder_conserves_momentum_for_random_weights(seed, small_kwargs):
    sim = shake_weights(LearnedSimulator(**small_kwargs), std=0.5, seed=seed)
    scenes = [cluster_scene(10 * seed + k, n=3 + k) for k in range(5)]
    state = state_from_scenes(scenes)
    out = sim(state)
    m, b = state.mass[:, None], state.batch
    assert out.num_edges > 0
    for k in range(len(scenes)):
        sel = b == k
        p_in = (m[sel] * state.vel[sel]).sum(0)
        p_out = (m[sel] * out.vel[sel]).sum(0)
        scale = (m[sel] * out.vel[sel]).norm(dim=1).sum() + (m[sel] * state.vel[sel]).norm(dim=1).sum()
        assert float((p_out - p_in).norm() / scale) < 1e-6, k
        # the position correction keeps the centre of mass exactly ballistic too
        com_in = (m[sel] * (state.pos[sel] + state.vel[sel] * sim.dt)).sum(0)
        com_out = (m[sel] * out.pos_raw[sel]).sum(0)
        assert float((com_out - com_in).norm() / (m[sel].sum() * (1 + scale))) < 1e-6


def test_lone_disk_moves_ballistically_for_50_frames(small_kwargs):
    sim = shake_weights(LearnedSimulator(**small_kwargs)).eval()
    lone = Scene([[0.3, -0.2]], [[1.5, -0.7]], [2.0], [0.4])
    far = Scene([[0.0, 0.0], [100.0, 0.0]], [[1.0, 0.5], [-1.0, 0.0]], [1.0, 3.0], [0.5, 0.5],
                box=(-10, -10, 110, 10))
    state = state_from_scenes([lone, cluster_scene(3), far])
    pos, vel, div = sim.rollout(state, 50)
    t = torch.arange(51, dtype=torch.float64)[:, None] * sim.dt
    for k in (0, 7, 8):  # the lone disk and the two far-apart disks of the box scene
        assert torch.allclose(pos[:, k], state.pos[k] + t * state.vel[k], atol=1e-6, rtol=0)
        assert torch.equal(vel[:, k], state.vel[k].expand(51, 2))
    assert not div.any()


def test_frame_without_edges_runs_no_network(small_kwargs, monkeypatch):
    sim = LearnedSimulator(**small_kwargs)
    monkeypatch.setattr(sim.network, "forward", lambda *a: pytest.fail("network ran"))
    state = state_from_scenes([Scene([[0, 0], [10, 0]], [[1, 0], [1, 0]], [1, 1], [0.5, 0.5])])
    out = sim(state)
    assert out.num_edges == 0 and torch.equal(out.dv, torch.zeros(2, 2, dtype=torch.float64))


def test_rollout_marks_divergence_and_stays_finite(small_kwargs):
    sim = LearnedSimulator(**small_kwargs).eval()
    with torch.no_grad():
        sim.decoder.mlp[-1].bias.fill_(1e6)
    calm = Scene([[0, 0]], [[1, 0]], [1], [0.5])
    state = state_from_scenes([cluster_scene(0), calm])
    with pytest.warns(RuntimeWarning, match="1 of 2 scenes diverged"):
        pos, vel, div = sim.rollout(state, 10)
    assert div.tolist() == [True, False]
    assert torch.isfinite(pos).all() and torch.isfinite(vel).all()
    assert pos.shape == (11, 7, 2)
    hit = state.batch == 0
    assert torch.equal(pos[-1, hit], pos[-2, hit]) and torch.equal(vel[-1, hit], vel[-2, hit])  # held
    assert float(vel[:, hit].norm(dim=-1).max()) <= 100 * float(state.vel[hit].norm(dim=1).max())
    calm_body = ~hit
    assert torch.allclose(pos[-1, calm_body], state.pos[calm_body] + 10 * sim.dt * state.vel[calm_body])


@pytest.mark.parametrize("kw", [dict(attention=False), dict(decoder="node"),
                                dict(features="paper"), dict(graph_kind="full"),
                                dict(graph_kind="radius", radius_cutoff=1.5),
                                dict(contact_chain=True)])
def test_variants_run_forward_backward_and_rollout(kw, small_kwargs):
    sim = LearnedSimulator(**{**small_kwargs, **kw})
    box = (-1, -1, 3, 3)
    state = state_from_scenes([cluster_scene(1, box=box), cluster_scene(2)])
    out = sim(state)
    (out.pos_raw.square().sum() + out.vel.square().sum()).backward()
    grads = [p.grad for p in sim.parameters() if p.grad is not None]
    assert grads and all(torch.isfinite(g).all() for g in grads)
    sim.eval()
    pos, vel, div = sim.rollout(state, 5)
    assert pos.shape == (6, 12, 2) and torch.isfinite(pos).all()


def test_walls_get_ghost_contacts_and_bodies_stay_in_the_box(small_kwargs):
    sim = shake_weights(LearnedSimulator(**small_kwargs), std=0.5).eval()
    box = (-0.6, -0.6, 2.6, 2.6)
    state = state_from_scenes([cluster_scene(s, n=9, box=box, restitution=0.7) for s in range(3)])
    out = sim(state)
    assert out.num_wall_contacts > 0 and out.wall_impulse.shape == (out.num_wall_contacts, 2)
    pos, _, _ = sim.rollout(state, 20)
    r = state.radius
    b64 = torch.tensor(box, dtype=torch.float64)
    lo, hi = b64[:2] + r[:, None], b64[2:] - r[:, None]
    assert ((pos >= lo - 1e-12) & (pos <= hi + 1e-12)).all()


def test_keep_in_box_reflects_and_ignores_free_space():
    state = State(pos=torch.zeros(2, 2, dtype=torch.float64), vel=torch.zeros(2, 2, dtype=torch.float64),
                  mass=torch.ones(2, dtype=torch.float64), radius=torch.full((2,), 0.5, dtype=torch.float64),
                  restitution=torch.full((2,), 0.5, dtype=torch.float64), batch=torch.tensor([0, 1]),
                  box=torch.tensor([[0, 0, 4, 4], [np.nan] * 4], dtype=torch.float64))
    pos = torch.tensor([[0.3, 3.9], [-9.0, 9.0]], dtype=torch.float64)
    vel = torch.tensor([[-2.0, 1.0], [-1.0, 1.0]], dtype=torch.float64)
    p, v = keep_in_box(pos, vel, state)
    assert torch.allclose(p[0], torch.tensor([0.6, 3.3], dtype=torch.float64))
    assert torch.allclose(v[0], torch.tensor([1.0, -0.5], dtype=torch.float64))
    assert torch.equal(p[1], pos[1]) and torch.equal(v[1], vel[1])


def test_fit_normaliser_buffers_survive_state_dict(small_kwargs):
    sim = LearnedSimulator(**small_kwargs)
    states = [state_from_scenes([cluster_scene(s), cluster_scene(s + 50, box=(-1, -1, 3, 3))])
              for s in range(3)]
    sim.fit_normaliser(iter(states))
    nm = sim.normaliser
    assert bool(nm.fitted) and not torch.equal(nm.edge_mean, torch.zeros_like(nm.edge_mean))
    assert float(nm.vel_scale) != 1.0 and (nm.edge_std > 0).all()
    keys = sim.state_dict().keys()
    assert {"normaliser.node_mean", "normaliser.edge_std", "normaliser.vel_scale"} <= set(keys)
    fresh = LearnedSimulator(**small_kwargs)
    fresh.load_state_dict(sim.state_dict())
    for name, buf in sim.normaliser.named_buffers():
        assert torch.equal(buf, getattr(fresh.normaliser, name)), name
    assert torch.equal(fresh.eval()(states[0]).pos, sim.eval()(states[0]).pos)


@pytest.mark.parametrize("box", [None, (-0.6, -0.6, 2.6, 2.6)])
def test_gradients_through_the_state_are_finite(box, small_kwargs):
    """Multi-step training backpropagates through states: touching, resting, missing and
    wall pairs must all give finite gradients (no NaN from the guarded roots)."""
    touching = Scene([[0.0, 0.0], [1.0, 0.0], [2.05, 0.0], [0.0, 1.2]],
                     [[0.0, 0.0], [0.0, 0.0], [-1.0, 0.0], [1.0, 0.0]], [1, 2, 3, 1], [0.5] * 4)
    state = state_from_scenes([touching, cluster_scene(4, box=box)])
    pos = state.pos.clone().requires_grad_(True)
    vel = state.vel.clone().requires_grad_(True)
    sim = LearnedSimulator(**small_kwargs)
    s1 = sim(State(pos, vel, state.mass, state.radius, state.restitution, state.batch, state.box))
    s2 = sim(State(s1.pos, s1.vel, state.mass, state.radius, state.restitution, state.batch, state.box))
    (s2.pos_raw.square().sum() + s2.vel.square().sum()).backward()
    assert torch.isfinite(pos.grad).all() and torch.isfinite(vel.grad).all()
    assert all(torch.isfinite(p.grad).all() for p in sim.parameters() if p.grad is not None)


def test_chain_pass_switch_adds_the_passed_on_hit(small_kwargs):
    # 0 hits 1 mid-frame, 1 then reaches 2: only the chain pass links 1 and 2
    scene = Scene([[0.0, 0.0], [1.1, 0.0], [2.3, 0.0]], [[4.0, 0.0], [0.0, 0.0], [0.0, 0.0]],
                  [1, 1, 1], [0.5, 0.5, 0.5])
    state = state_from_scenes([scene])
    on = LearnedSimulator(contact_chain=True, **small_kwargs)(state)
    off = LearnedSimulator(**small_kwargs)(state)  # the default: no chain pass
    pairs = lambda out: set(map(tuple, out.edge_index.T.tolist()))
    assert pairs(off) == {(0, 1), (1, 0)}
    assert {(0, 1), (1, 2), (2, 1)} <= pairs(on)  # (0, 2) may come too: the bound is conservative

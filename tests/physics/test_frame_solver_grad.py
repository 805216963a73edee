"""The frame solver's gradient path and its response hook.

The solver is differentiable in the state, the masses and e (issue 18 fits through it) and in
whatever a ``response`` computes (a learned model trains through it); gradcheck holds both on a
chain (A hits B, B then hits C) and on a wall contact, and the hook's default is eq. 4 exactly.
"""
import torch

from pignn.physics import frame_solver as fs


def _chain():
    """Three disks in a row: 0 moves right into 1, which then hits 2 inside the frame."""
    pos = torch.tensor([[0.0, 0.0], [0.62, 0.03], [1.25, -0.02]], dtype=torch.float64)
    vel = torch.tensor([[3.0, 0.2], [0.0, 0.0], [0.0, 0.1]], dtype=torch.float64)
    return pos, vel, torch.tensor([1.0, 2.0, 1.5], dtype=torch.float64), torch.full((3,), 0.3, dtype=torch.float64)


def _frame(pos, vel, mass, radius, e, box=None, response=None):
    batch = torch.zeros(len(pos), dtype=torch.long)
    e_body = e.expand(len(pos)) if e.dim() == 0 else e
    return fs.resolve_frame(pos, vel, mass, radius, e_body, batch, box, 0.1, 1, response=response)


def test_the_chain_fires_both_contacts():
    out = _frame(*_chain(), torch.tensor(0.8, dtype=torch.float64))
    assert int(out.events[0]) >= 2 and out.pairs.shape[1] == 2


def test_gradcheck_through_a_chain():
    pos, vel, mass, radius = _chain()
    def f(p, v, log_m, e):
        out = _frame(p, v, log_m.exp(), radius, e)
        return out.pos, out.vel
    inputs = (pos.requires_grad_(), vel.requires_grad_(), mass.log().requires_grad_(),
              torch.tensor(0.8, dtype=torch.float64, requires_grad=True))
    assert torch.autograd.gradcheck(f, inputs, eps=1e-7, atol=1e-6)


def test_gradcheck_through_a_wall_contact():
    pos = torch.tensor([[4.55, 0.3], [0.0, 0.0]], dtype=torch.float64)
    vel = torch.tensor([[2.0, -1.0], [0.1, 0.0]], dtype=torch.float64)
    box = torch.tensor([[-5.0, -5.0, 5.0, 5.0]], dtype=torch.float64)
    radius = torch.tensor([0.3, 0.4], dtype=torch.float64)
    def f(p, v, e):
        out = _frame(p, v, torch.tensor([1.0, 2.0], dtype=torch.float64), radius, e, box)
        return out.pos, out.vel
    e = torch.tensor(0.7, dtype=torch.float64, requires_grad=True)
    out = _frame(pos, vel, torch.ones(2, dtype=torch.float64), radius, e.detach(), box)
    assert len(out.wall_body) == 1  # the frame holds the wall contact it claims to test
    assert torch.autograd.gradcheck(f, (pos.requires_grad_(), vel.requires_grad_(), e), eps=1e-7, atol=1e-6)


def test_the_default_response_is_eq4_and_a_hook_replaces_it():
    args = (*_chain(), torch.tensor(0.8, dtype=torch.float64))
    seen = []
    def eq4_spy(c):
        seen.append(c)
        return fs.eq4_response(c)
    ref, spied = _frame(*args), _frame(*args, response=eq4_spy)
    assert torch.equal(ref.pos, spied.pos) and torch.equal(ref.vel, spied.vel) and len(seen) == 2
    # a response that rebounds with e/2 is the solver run with e/2: the hook decides the outcome
    half = lambda c: fs.eq4_response(c) * ((1.0 + c.restitution / 2) / (1.0 + c.restitution))[:, None]
    hooked, direct = _frame(*args, response=half), _frame(*args[:4], args[4] / 2)
    assert torch.allclose(hooked.pos, direct.pos, atol=1e-14) and torch.allclose(hooked.vel, direct.vel, atol=1e-14)


def test_a_wall_contact_reaches_the_hook_as_an_infinite_mass_first_body():
    pos = torch.tensor([[4.6, 0.0]], dtype=torch.float64)
    vel = torch.tensor([[2.0, 0.5]], dtype=torch.float64)
    box = torch.tensor([[-5.0, -5.0, 5.0, 5.0]], dtype=torch.float64)
    seen = []
    def spy(c):
        seen.append(c)
        return fs.eq4_response(c)
    out = _frame(pos, vel, torch.tensor([2.0], dtype=torch.float64), torch.tensor([0.3], dtype=torch.float64),
                 torch.tensor(0.5, dtype=torch.float64), box, spy)
    (c,) = seen
    assert bool(c.is_wall[0]) and torch.equal(c.normal[0], torch.tensor([-1.0, 0.0], dtype=torch.float64))
    assert float(c.reduced_mass[0]) == 2.0
    assert torch.allclose(out.vel[0], torch.tensor([-1.0, 0.5], dtype=torch.float64), atol=1e-15)


def test_a_big_scene_hands_the_response_the_batchs_body_indices():
    """Past 64 bodies the solver gathers clusters of bodies; a response still sees each contact's
    bodies by their index in the batch (a learned response reads their embeddings by it)."""
    from pignn.data.sampler import SamplerConfig, sample_scenes
    from pignn.model.api import state_from_scenes

    scenes = sample_scenes(SamplerConfig(n_bodies=(100,), speed=(2.0, 3.0)), 2, 7)
    s = state_from_scenes(scenes)
    seen = []
    def spy(c):
        seen.append(c)
        return fs.eq4_response(c)
    for _ in range(5):
        out = fs.resolve_frame(s.pos, s.vel, s.mass, s.radius, s.restitution, s.batch, None, 0.1, 2, response=spy)
        s.pos, s.vel = out.pos, out.vel
    first = torch.cat([c.first for c in seen])
    second, m2 = torch.cat([c.second for c in seen]), torch.cat([c.m_second for c in seen])
    assert len(second) > 0 and bool((first >= 0).all())
    assert torch.equal(m2, s.mass[second]) and torch.equal(torch.cat([c.m_first for c in seen]), s.mass[first])
    assert torch.equal(torch.cat([c.scene for c in seen]), s.batch[second])

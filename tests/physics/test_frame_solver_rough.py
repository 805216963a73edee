"""Rough disks (friction and spin) in the frame solver: the exact engine frame by frame, the
conserved quantities, and the gradient path through μ and ω (DESIGN §1 *Rough disks*)."""
import numpy as np
import pytest
import torch

from pignn import Scene, simulate
from pignn.data.lattice import lattice_scene
from pignn.physics import contact_kernel as kernel
from pignn.physics import frame_solver as fs

F64 = torch.float64
FRAME_TOL = 1e-9  # m, m/s, rad/s, rad: the solver against the exact engine after 20–50 frames of chaos


@pytest.fixture(autouse=True)
def torch_frame_solver(monkeypatch):
    """These tests hold the torch frame solver itself: ``simulate(engine="solver")`` runs it, not the
    compiled path (which ``test_compiled_loop.py`` holds to it)."""
    from pignn.physics import solver_engine

    monkeypatch.setattr(solver_engine, "COMPILED", False)


def _rough(scene: Scene, rng, mu=(0.05, 0.8), spin=2.0, e=None) -> Scene:
    return Scene(scene.positions, scene.velocities, scene.masses, scene.radii,
                 scene.restitution if e is None else e, scene.box, scene.steps, scene.dt,
                 friction=float(rng.uniform(*mu)), angular_velocities=rng.normal(0.0, spin, scene.n))


def _chain_scene(**rough) -> Scene:
    """Three disks in a row: 0 hits 1 obliquely, which then hits 2 inside the first frame."""
    return Scene([[0.0, 0.0], [0.62, 0.03], [1.25, -0.02]], [[3.0, 0.2], [0.0, 0.0], [0.0, 0.1]],
                 [1.0, 2.0, 1.5], [0.3, 0.3, 0.3], restitution=0.8, **rough)


def _assert_frames_match(solver, exact):
    for a, b in zip(solver, exact):
        assert np.abs(a.positions - b.positions).max() < FRAME_TOL
        assert np.abs(a.velocities - b.velocities).max() < FRAME_TOL
        assert np.abs(a.angular_velocities - b.angular_velocities).max() < FRAME_TOL
        assert np.abs(a.angles - b.angles).max() < FRAME_TOL


def _sampled(kind: str, n: int, count: int, seed: int) -> list[Scene]:
    from pignn.data.sampler import SamplerConfig, sample_scenes

    box = (0.0, 0.0, 10.0, 10.0) if kind == "box" else None
    cfg = SamplerConfig(n_bodies=[n], box=box, layout="default" if box else "aimed", restitution=(0.5, 1.0))
    rng = np.random.default_rng(seed)
    return [_rough(s, rng) for s in sample_scenes(cfg, count, seed)]


@pytest.mark.parametrize("kind, n, steps", [("aimed", 4, 50), ("aimed", 10, 50), ("box", 5, 50)])
def test_the_solver_is_the_exact_rough_engine_frame_by_frame(kind, n, steps):
    scenes = _sampled(kind, n, 6, seed=7100 + n)
    solver = simulate(scenes, steps=steps, engine="solver")
    exact = simulate(scenes, steps=steps, engine="exact")
    assert sum(t.collisions for t in exact) >= len(scenes)  # the scenes do collide
    _assert_frames_match(solver, exact)


def test_a_rough_chain_and_a_crowded_box_match_the_exact_engine():
    rng = np.random.default_rng(3)
    crowded = _rough(lattice_scene(120, 0.3, np.random.default_rng(5), (0.2, 0.4), boxed=True), rng)  # > 64 bodies: windows
    scenes = [_chain_scene(friction=0.6, angular_velocities=[4.0, -2.0, 0.0]), crowded]
    _assert_frames_match(simulate(scenes, steps=10, engine="solver"), simulate(scenes, steps=10, engine="exact"))


def test_a_spinning_disk_against_a_wall_matches_the_exact_engine():
    s = Scene([[4.3, 0.0], [0.0, 1.0]], [[2.0, -0.5], [0.0, -1.0]], [1.0, 2.0], [0.5, 0.4], restitution=0.9,
              box=(-5.0, -5.0, 5.0, 5.0), friction=0.5, angular_velocities=[6.0, -3.0])
    solver, exact = simulate(s, steps=50, engine="solver"), simulate(s, steps=50, engine="exact")
    assert exact.wall_collisions >= 2
    _assert_frames_match([solver], [exact])
    assert not np.allclose(solver.angular_velocities[-1], s.angular_velocities)  # the walls turned the disks


def test_free_rough_scenes_conserve_momentum_and_angular_momentum_and_never_gain_energy():
    scenes = _sampled("aimed", 5, 8, seed=7200)
    for s, t in zip(scenes, simulate(scenes, steps=50, engine="solver")):
        m, inertia = s.masses, s.inertia
        p = np.einsum("n,knd->kd", m, t.velocities)
        cross = t.positions[..., 0] * t.velocities[..., 1] - t.positions[..., 1] * t.velocities[..., 0]
        ang = cross @ m + t.angular_velocities @ inertia
        energy = 0.5 * np.einsum("n,knd->k", m, t.velocities**2) + 0.5 * t.angular_velocities**2 @ inertia
        scale_p = np.sum(m * np.linalg.norm(s.velocities, axis=1))
        scale_l = np.sum(m * np.abs(cross[0])) + np.sum(inertia * np.abs(s.angular_velocities))
        assert np.abs(p - p[0]).max() < 1e-13 * scale_p
        assert np.abs(ang - ang[0]).max() < 1e-12 * scale_l
        assert (np.diff(energy) <= 1e-12 * energy[0]).all()


def test_a_head_on_hit_without_spin_leaves_the_disks_unturned():
    s = Scene([[-1.0, 0.0], [1.0, 0.0]], [[2.0, 0.0], [-1.0, 0.0]], [1.0, 3.0], [0.5, 0.5], restitution=0.7,
              friction=0.8)
    rough, smooth = simulate(s, steps=20, engine="solver"), simulate(
        Scene(s.positions, s.velocities, s.masses, s.radii, restitution=0.7), steps=20, engine="solver")
    assert rough.collisions == 1 and np.all(rough.angular_velocities == 0.0)
    np.testing.assert_allclose(rough.velocities, smooth.velocities, atol=1e-15)


def test_a_smooth_scene_has_no_spin_fields_and_is_unchanged_beside_a_rough_one():
    smooth = _chain_scene()
    alone = simulate(smooth, steps=10, engine="solver")
    beside = simulate([smooth, _chain_scene(friction=0.4)], steps=10, engine="solver")
    assert alone.angular_velocities is None and beside[0].angular_velocities is None
    np.testing.assert_array_equal(alone.positions, beside[0].positions)  # μ = 0, ω = 0: J_t is exactly 0
    np.testing.assert_array_equal(alone.velocities, beside[0].velocities)


def test_spin_without_friction_only_turns_the_disks():
    s = _chain_scene(angular_velocities=[1.0, -2.0, 0.5])
    t, smooth = simulate(s, steps=5, engine="solver"), simulate(_chain_scene(), steps=5, engine="solver")
    np.testing.assert_array_equal(t.positions, smooth.positions)
    np.testing.assert_array_equal(t.angular_velocities, np.tile(s.angular_velocities, (6, 1)))
    np.testing.assert_allclose(t.angles, np.outer(np.arange(6) * 0.1, s.angular_velocities), atol=1e-15)


def test_the_rough_response_sticks_a_grazing_hit_and_slides_at_mu_jn():
    # a wall contact by hand: n = (−1, 0) from the xmax wall into the box, t = (0, −1); the disk moves
    # at (2, 1) with ω = 0, m = 1, r = 0.5: J_n = (1 + e) m · 2 = 3.6, slip s = v·t − ω r = −1, m_t = 1/3
    def contact(mu):
        one = torch.ones(1, dtype=F64)
        return kernel.Contacts(torch.tensor([[-1.0, 0.0]], dtype=F64), torch.tensor([[2.0, 1.0]], dtype=F64),
                               torch.full((1,), torch.inf, dtype=F64), one, 0.8 * one, -one.long(), 0 * one.long(),
                               0 * one.long(), mu * one, 0 * one, 0 * one, 0 * one, 0.5 * one)
    stick, slide = kernel.rough_response(contact(0.5)), kernel.rough_response(contact(0.05))
    # stick: J_t = −m_t s = 1/3 along t, so the rim stops: v_t' = v·t + J_t/m = −1 + 1/3, ω' = −r J_t / I = −4/3
    torch.testing.assert_close(stick, torch.tensor([[-3.6, -1.0 / 3.0]], dtype=F64), rtol=0, atol=1e-15)
    v_t, w = -1.0 + 1.0 / 3.0, -(0.5 * (1.0 / 3.0)) / (0.5 * 0.25)
    assert abs(v_t - w * 0.5) < 1e-15  # slip after: v_t − ω r = 0
    # slide: |J_t| = μ J_n = 0.18, against the slip
    torch.testing.assert_close(slide, torch.tensor([[-3.6, -0.18]], dtype=F64), rtol=0, atol=1e-15)


def _frame(pos, vel, mass, radius, e, spin, mu, box=None):
    n = len(pos)
    return fs.resolve_frame(pos, vel, mass, radius, e.expand(n), torch.zeros(n, dtype=torch.long), box, 0.1, 1,
                            spin=spin, friction=mu.expand(n))


def test_gradcheck_through_a_rough_chain():
    s = _chain_scene()
    radius = torch.as_tensor(s.radii)

    def f(p, v, log_m, e, w, mu):
        out = _frame(p, v, log_m.exp(), radius, e, w, mu)
        return out.pos, out.vel, out.spin, out.turn
    inputs = (torch.as_tensor(s.positions).clone().requires_grad_(), torch.as_tensor(s.velocities).clone().requires_grad_(),
              torch.as_tensor(s.masses).log().requires_grad_(), torch.tensor(0.8, dtype=F64, requires_grad=True),
              torch.tensor([4.0, -2.0, 1.0], dtype=F64, requires_grad=True),
              torch.tensor(0.3, dtype=F64, requires_grad=True))
    out = _frame(*(x.detach() for x in inputs[:2]), inputs[2].detach().exp(), radius, *(x.detach() for x in inputs[3:]))
    assert int(out.events[0]) >= 2
    assert torch.autograd.gradcheck(f, inputs, eps=1e-7, atol=1e-6)


@pytest.mark.parametrize("mu", [0.05, 0.9])  # slides, sticks
def test_gradcheck_through_a_rough_wall_contact(mu):
    pos = torch.tensor([[4.55, 0.3], [0.0, 0.0]], dtype=F64)
    vel = torch.tensor([[2.0, -1.0], [0.1, 0.0]], dtype=F64)
    box = torch.tensor([[-5.0, -5.0, 5.0, 5.0]], dtype=F64)
    radius, mass = torch.tensor([0.3, 0.4], dtype=F64), torch.tensor([1.0, 2.0], dtype=F64)

    def f(p, v, e, w, m):
        out = _frame(p, v, mass, radius, e, w, m, box)
        return out.pos, out.vel, out.spin
    inputs = (pos.requires_grad_(), vel.requires_grad_(), torch.tensor(0.7, dtype=F64, requires_grad=True),
              torch.tensor([3.0, 0.0], dtype=F64, requires_grad=True), torch.tensor(mu, dtype=F64, requires_grad=True))
    out = _frame(pos.detach(), vel.detach(), mass, radius, *(x.detach() for x in inputs[2:]), box)
    assert len(out.wall_body) == 1
    assert torch.autograd.gradcheck(f, inputs, eps=1e-7, atol=1e-6)


def test_a_rough_batch_needs_both_spin_and_friction():
    s = _chain_scene()
    with pytest.raises(ValueError, match="both spin and friction"):
        fs.resolve_frame(torch.as_tensor(s.positions), torch.as_tensor(s.velocities), torch.as_tensor(s.masses),
                         torch.as_tensor(s.radii), torch.full((3,), 0.8, dtype=F64), torch.zeros(3, dtype=torch.long),
                         None, 0.1, 1, spin=torch.zeros(3, dtype=F64))

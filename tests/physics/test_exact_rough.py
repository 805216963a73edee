"""Rough disks in the exact engine (DESIGN §1): friction μ and spin ω; each test asserts a physical fact.

The hand calculations below restate the contact law of §1 on their own, so that they check the
engine rather than repeat it.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from pignn.data.sampler import SamplerConfig, sample_scenes
from pignn.physics.exact import ExactSolver, rollout
from pignn.physics.quantities import kinetic_energy, momentum
from pignn.physics.scene import Scene

CONSERVATION_TOL = 1e-12  # relative: momentum, angular momentum, energy rise per frame
CLOSED_FORM_TOL = 1e-12  # m/s, rad/s: one contact against its hand calculation
ANGLE_TOL = 1e-12  # rad: angles against ω t (the engine adds ω Δt at each contact of the body)
NEIGHBOUR_TOL = 1e-9  # m, m/s, rad/s, rad: k-d tree path against the dense one
ROUGH_OBLIQUE = Path("/work/shared/scenes/rough_oblique.json")


def _roughen(scene: Scene, mu: float, rng: np.random.Generator, spin_sd: float = 2.0) -> Scene:
    """The same scene with friction μ and spins ω ~ N(0, spin_sd²) rad/s."""
    return Scene(scene.positions, scene.velocities, scene.masses, scene.radii, scene.restitution, scene.box,
                 scene.steps, scene.dt, friction=mu, angular_velocities=rng.normal(0.0, spin_sd, scene.n))


def _rough_scenes(count: int, seed: int, **cfg) -> list[Scene]:
    """Sampler scenes with μ ~ U[0.05, 0.8] and ω ~ N(0, 2²) rad/s per disk (DESIGN §6 *rough*)."""
    rng = np.random.default_rng(seed)
    return [_roughen(s, float(rng.uniform(0.05, 0.8)), rng) for s in sample_scenes(SamplerConfig(**cfg), count, seed)]


def _inertia(masses, radii):
    return 0.5 * np.asarray(masses) * np.asarray(radii) ** 2


def _total_energy(traj, scene) -> np.ndarray:
    """½ Σ m|v|² + ½ Σ I ω² per frame, (T+1,) J."""
    return kinetic_energy(traj.velocities, scene.masses) + 0.5 * (_inertia(scene.masses, scene.radii)
                                                                  * traj.angular_velocities**2).sum(-1)


def _angular_momentum(traj, scene) -> tuple[np.ndarray, float]:
    """L = Σ m p × v + Σ I ω about the origin per frame (T+1,), and its scale Σ m|p×v| + Σ I|ω| at frame 0."""
    p, v = traj.positions, traj.velocities
    orbital = scene.masses * (p[..., 0] * v[..., 1] - p[..., 1] * v[..., 0])
    spin = _inertia(scene.masses, scene.radii) * traj.angular_velocities
    return orbital.sum(-1) + spin.sum(-1), float(np.abs(orbital[0]).sum() + np.abs(spin[0]).sum())


def _tangent(n):
    return np.array([-n[1], n[0]])


def _pair_closed_form(v1, v2, w1, w2, m1, m2, r1, r2, n, e, mu):
    """DESIGN §1 for one pair contact, written out: (v1', v2', ω1', ω2', J_n, J_t)."""
    t = _tangent(n)
    i1, i2 = 0.5 * m1 * r1**2, 0.5 * m2 * r2**2
    jn = -(1 + e) * (m1 * m2 / (m1 + m2)) * np.dot(v2 - v1, n)
    slip = np.dot(v2 - v1, t) - w1 * r1 - w2 * r2
    mt = 1.0 / (1 / m1 + 1 / m2 + r1**2 / i1 + r2**2 / i2)
    jt = -np.sign(slip) * min(mu * jn, mt * abs(slip))
    impulse = jn * n + jt * t
    return v1 - impulse / m1, v2 + impulse / m2, w1 - r1 * jt / i1, w2 - r2 * jt / i2, jn, jt


def _slip(v1, v2, w1, w2, r1, r2, n) -> float:
    return float(np.dot(v2 - v1, _tangent(n)) - w1 * r1 - w2 * r2)


# --- conservation -------------------------------------------------------------
@pytest.mark.parametrize("restitution", [(1.0, 1.0), (0.5, 0.95)])
def test_rough_free_space_conserves_momenta_and_never_gains_energy(restitution):
    scenes = _rough_scenes(12, seed=21, n_bodies=(5, 10, 20), restitution=restitution)
    collisions = 0
    for scene in scenes:
        traj = rollout(scene, scene.steps)
        mom = momentum(traj.velocities, scene.masses)
        scale_p = float(np.sum(scene.masses * np.linalg.norm(scene.velocities, axis=1)))
        assert np.abs(mom - mom[0]).max() <= CONSERVATION_TOL * scale_p
        ang, scale_l = _angular_momentum(traj, scene)
        assert np.abs(ang - ang[0]).max() <= CONSERVATION_TOL * scale_l
        energy = _total_energy(traj, scene)
        assert np.all(np.diff(energy) <= CONSERVATION_TOL * energy[0])
        collisions += traj.collisions
    assert collisions > 50  # the scenes did collide, so friction did work


# --- single contacts against the closed form -----------------------------------
def test_head_on_hit_without_spin_stays_smooth_even_at_high_friction():
    """Along the line of centres the slip is exactly 0: no tangential impulse, ω stays 0, walls included."""
    pos, vel = [[2.0, 5.0], [5.0, 5.0], [8.0, 5.0]], [[3.0, 0.0], [-1.0, 0.0], [2.0, 0.0]]
    smooth = Scene(pos, vel, [1.0, 3.0, 0.5], [0.5, 0.4, 0.6], restitution=0.8, box=(0.0, 0.0, 10.0, 10.0))
    rough = Scene(pos, vel, [1.0, 3.0, 0.5], [0.5, 0.4, 0.6], restitution=0.8, box=(0.0, 0.0, 10.0, 10.0),
                  friction=0.8)
    a, b = rollout(smooth, 50), rollout(rough, 50)
    assert b.collisions > 2 and b.wall_collisions > 2
    np.testing.assert_array_equal(b.positions, a.positions)
    np.testing.assert_array_equal(b.velocities, a.velocities)
    assert not b.angular_velocities.any() and not b.angles.any()


def _grazing(mu: float):
    """Disk 1 (1 kg, 0.5 m) at 2 m/s along x grazes disk 2 (2 kg, 0.3 m, at rest) at offset b = 0.7 m, e = 0.8.

    Returns the solver after the contact and the hand-calculated outcome.
    """
    m1, m2, r1, r2, e, u, b = 1.0, 2.0, 0.5, 0.3, 0.8, 2.0, 0.7
    sigma = r1 + r2
    s = ExactSolver([[0.0, 0.0], [3.0, b]], [[u, 0.0], [0.0, 0.0]], [m1, m2], [r1, r2], e, friction=mu)
    s.advance_to(5.0)
    assert s.pair_events == 1
    n = np.array([np.sqrt(sigma**2 - b**2), b]) / sigma  # contact normal, 1 → 2, from the offset alone
    # no spin: slip s = u n_y; J_n = (1+e) m_r u n_x; 1/m_t = 3/m1 + 3/m2 (r²/I = 2/m), so m_t = m_r / 3
    m_r = m1 * m2 / (m1 + m2)
    jn, slip, m_t = (1 + e) * m_r * u * n[0], u * n[1], m_r / 3.0
    return s, dict(n=n, jn=jn, slip=slip, m_t=m_t, m=(m1, m2), r=(r1, r2), u=u)


def test_grazing_hit_at_high_friction_sticks():
    s, h = _grazing(mu=0.5)
    n, jn, slip, m_t = h["n"], h["jn"], h["slip"], h["m_t"]
    (m1, m2), (r1, r2) = h["m"], h["r"]
    assert m_t * slip <= 0.5 * jn  # stick: stopping the slip needs at most μ J_n
    jt = -m_t * slip
    want_v1 = np.array([h["u"], 0.0]) - (jn * n + jt * _tangent(n)) / m1
    want_v2 = (jn * n + jt * _tangent(n)) / m2
    want_w = [-r1 * jt / (0.5 * m1 * r1**2), -r2 * jt / (0.5 * m2 * r2**2)]
    _, vel = s.state()
    omega, _ = s.spin_state()
    np.testing.assert_allclose(vel, [want_v1, want_v2], rtol=0, atol=CLOSED_FORM_TOL)
    np.testing.assert_allclose(omega, want_w, rtol=0, atol=CLOSED_FORM_TOL)
    assert abs(_slip(vel[0], vel[1], omega[0], omega[1], r1, r2, n)) <= CLOSED_FORM_TOL  # it stuck


def test_grazing_hit_at_low_friction_slides_with_mu_times_normal_impulse():
    mu = 0.1
    s, h = _grazing(mu)
    n, jn, slip, m_t = h["n"], h["jn"], h["slip"], h["m_t"]
    (m1, m2), (r1, r2) = h["m"], h["r"]
    assert m_t * slip > mu * jn  # slide: friction cannot stop the slip
    _, vel = s.state()
    omega, _ = s.spin_state()
    given = m2 * vel[1]  # impulse on disk 2, which started at rest
    np.testing.assert_allclose(np.dot(given, n), jn, rtol=0, atol=CLOSED_FORM_TOL)
    np.testing.assert_allclose(np.dot(given, _tangent(n)), -mu * jn, rtol=0, atol=CLOSED_FORM_TOL)
    np.testing.assert_allclose(omega[1], r2 * mu * jn / (0.5 * m2 * r2**2), rtol=0, atol=CLOSED_FORM_TOL)
    np.testing.assert_allclose(m1 * vel[0] + given, [m1 * h["u"], 0.0], rtol=0, atol=CLOSED_FORM_TOL)
    after = _slip(vel[0], vel[1], omega[0], omega[1], r1, r2, n)
    assert 0.0 < after < slip  # slowed, not stopped, not reversed


def test_rough_oblique_scene_matches_the_closed_form():
    scene = Scene.from_json(ROUGH_OBLIQUE)
    assert scene.friction > 0 and scene.angular_velocities.any()
    traj = rollout(scene, scene.steps)
    assert traj.collisions == 1
    p, v, w = scene.positions, scene.velocities, scene.angular_velocities
    m, r = scene.masses, scene.radii
    # contact time: |dp + dv t| = r1 + r2, the smaller root
    dp, dv, sigma = p[1] - p[0], v[1] - v[0], r[0] + r[1]
    a, b, c = dv @ dv, dp @ dv, dp @ dp - sigma**2
    t_c = (-b - np.sqrt(b * b - a * c)) / a
    n = (dp + dv * t_c) / sigma
    v1, v2, w1, w2, _, _ = _pair_closed_form(v[0], v[1], w[0], w[1], m[0], m[1], r[0], r[1], n,
                                             scene.restitution, scene.friction)
    t = np.arange(scene.steps + 1) * scene.dt
    after = t > t_c
    assert after.any() and not after[0]
    k = int(np.argmax(after))  # every frame after the contact
    t_a = t[k:, None]
    np.testing.assert_allclose(traj.velocities[k:], np.broadcast_to([v1, v2], traj.velocities[k:].shape),
                               rtol=0, atol=CLOSED_FORM_TOL)
    np.testing.assert_allclose(traj.angular_velocities[k:], np.broadcast_to([w1, w2], (len(t_a), 2)),
                               rtol=0, atol=CLOSED_FORM_TOL)
    want_p = p + v * t_c + np.stack([v1, v2])[None] * (t_a - t_c)[..., None]
    np.testing.assert_allclose(traj.positions[k:], want_p, rtol=0, atol=CLOSED_FORM_TOL * 10)
    want_theta = w * t_c + np.array([w1, w2]) * (t_a - t_c)
    np.testing.assert_allclose(traj.angles[k:], want_theta, rtol=0, atol=CLOSED_FORM_TOL * 10)
    np.testing.assert_allclose(traj.angles[:k], np.outer(t[:k], w), rtol=0, atol=ANGLE_TOL)


def _rotate(vec, quarter_turns: int):
    c, s = [(1, 0), (0, 1), (-1, 0), (0, -1)][quarter_turns % 4]
    vec = np.asarray(vec, dtype=float)
    return np.array([c * vec[0] - s * vec[1], s * vec[0] + c * vec[1]])


@pytest.mark.parametrize("quarter_turns", [0, 1, 2, 3])  # the xmin, ymin, xmax, ymax walls in turn
@pytest.mark.parametrize("mu, want_vt, want_w", [
    # xmin wall, n = (1, 0), t = (0, 1); m = 2 kg, r = 0.5 m, I = 0.25 kg m², e = 0.8, v = (−2, 1), ω = 4
    # slip s = v_y − ω r = −1; J_n = (1+e) m 2 = 7.2; 1/m_t = 1/m + r²/I = 1.5, so m_t |s| = 2/3
    (0.3, 4 / 3, 8 / 3),  # μ J_n = 2.16 ≥ 2/3: stick, J_t = 2/3: v_y = 1 + J_t/m, ω = 4 − r J_t / I
    (0.05, 1.18, 3.28),  # μ J_n = 0.36 < 2/3: slide, J_t = 0.36
])
def test_spinning_disk_on_a_wall(quarter_turns, mu, want_vt, want_w):
    """The xmin case by hand, and the other three walls as the same case turned about the box centre."""
    centre = np.array([5.0, 5.0])
    start = centre + _rotate([0.0, 0.0], quarter_turns)
    v0 = _rotate([-2.0, 1.0], quarter_turns)
    s = ExactSolver([start], [v0], [2.0], [0.5], 0.8, (0.0, 0.0, 10.0, 10.0), friction=mu, angular_velocities=[4.0])
    s.advance_to(3.0)  # the wall at t = 2.25 s, then free flight
    assert s.wall_events == 1 and s.pair_events == 0
    _, vel = s.state()
    omega, _ = s.spin_state()
    np.testing.assert_allclose(vel[0], _rotate([1.6, want_vt], quarter_turns), rtol=0, atol=CLOSED_FORM_TOL)
    np.testing.assert_allclose(omega, [want_w], rtol=0, atol=CLOSED_FORM_TOL)
    before = 0.5 * 2.0 * (v0 @ v0) + 0.5 * 0.25 * 4.0**2
    after = 0.5 * 2.0 * (vel[0] @ vel[0]) + 0.5 * 0.25 * omega[0] ** 2
    assert after < before


# --- the smooth limit, the neighbour list, determinism --------------------------
def test_zero_friction_and_zero_spin_is_the_smooth_engine_bit_for_bit():
    for scene in sample_scenes(SamplerConfig(n_bodies=(3, 8), restitution=(0.6, 1.0), box=(0.0, 0.0, 12.0, 12.0),
                                             box_share=0.5), 6, seed=31):
        marked = Scene(scene.positions, scene.velocities, scene.masses, scene.radii, scene.restitution,
                       scene.box, scene.steps, scene.dt, friction=0.0, angular_velocities=np.zeros(scene.n))
        a, b = rollout(scene, scene.steps), rollout(marked, marked.steps)
        np.testing.assert_array_equal(b.positions, a.positions)
        np.testing.assert_array_equal(b.velocities, a.velocities)
        assert b.angular_velocities is None and b.angles is None


def test_zero_friction_with_spin_keeps_spin_and_the_smooth_frames():
    rng = np.random.default_rng(32)
    for scene in sample_scenes(SamplerConfig(n_bodies=(4, 8), box=(0.0, 0.0, 12.0, 12.0), box_share=0.5), 6, seed=32):
        spun = _roughen(scene, 0.0, rng)
        a, b = rollout(scene, scene.steps), rollout(spun, spun.steps)
        assert b.collisions + b.wall_collisions > 0
        np.testing.assert_array_equal(b.positions, a.positions)
        np.testing.assert_array_equal(b.velocities, a.velocities)
        np.testing.assert_array_equal(b.angular_velocities, np.broadcast_to(spun.angular_velocities, b.angles.shape))
        t = np.arange(scene.steps + 1) * scene.dt
        np.testing.assert_allclose(b.angles, np.outer(t, spun.angular_velocities), rtol=0, atol=ANGLE_TOL)
        assert not b.angles[0].any()


def test_neighbour_list_matches_dense_on_a_rough_box():
    cfg = dict(n_bodies=(30,), radius=(0.3, 0.5), box=(0.0, 0.0, 10.0, 10.0), restitution=(0.7, 1.0), steps=20)
    scene = _rough_scenes(1, seed=33, **cfg)[0]
    dense = rollout(scene, scene.steps, neighbour_list=False)
    tree = rollout(scene, scene.steps, neighbour_list=True)
    assert dense.collisions == tree.collisions > 20 and dense.wall_collisions == tree.wall_collisions > 5
    for name in ("positions", "velocities", "angular_velocities", "angles"):
        np.testing.assert_allclose(getattr(tree, name), getattr(dense, name), rtol=0, atol=NEIGHBOUR_TOL,
                                   err_msg=name)


def test_rough_rollout_is_deterministic():
    scene = _rough_scenes(1, seed=34, n_bodies=(12,), box=(0.0, 0.0, 10.0, 10.0))[0]
    a, b = rollout(scene, scene.steps), rollout(scene, scene.steps)
    assert a.collisions == b.collisions > 0
    for name in ("positions", "velocities", "angular_velocities", "angles"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    assert a.angles.shape == a.angular_velocities.shape == (scene.steps + 1, scene.n)
    assert not a.angles[0].any()

"""The torch contact kernel (physics/contact_kernel.py) held against the independent NumPy
reference (physics/exact.py): contact and wall times, the swept tests, the eq. 4 impulse, and
the conserved quantities against physics/quantities.py (the metrics' NumPy statement).

Every torch caller (frame solver, graph builders and features, training windows, losses) uses
the kernel, so these are the only copies left to hold together.
"""
import numpy as np
import pytest
import torch

from pignn.data.windows import contact_frames
from pignn.graphs.builders import contact_graph, wall_contacts
from pignn.physics import contact_kernel as kernel
from pignn.physics import quantities as q
from pignn.physics.exact import APPROACH_TOL, ExactSolver, contact_times, wall_times
from pignn.training import losses

RNG = np.random.default_rng(12)
DT = 0.1  # s


def _t(a):
    return torch.tensor(np.asarray(a, dtype=np.float64))


def _grazing_pairs(n: int, rng) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pairs aimed to pass at an impact parameter within ±1e-9 relative of sigma (hit or just miss)."""
    sigma = rng.uniform(0.2, 2.0, n)
    angle = rng.uniform(0, 2 * np.pi, n)
    u = np.stack([np.cos(angle), np.sin(angle)], 1)  # direction of dv
    side = np.stack([-u[:, 1], u[:, 0]], 1)
    impact = sigma * (1.0 + rng.uniform(-1e-9, 1e-9, n))
    dp = -u * rng.uniform(3.0, 10.0, n)[:, None] + side * impact[:, None]
    return dp, u * rng.uniform(0.5, 5.0, n)[:, None], sigma


def _touching_pairs(n: int, rng) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pairs at contact or overlapping by up to 1e-3 sigma, approaching, separating or sliding by."""
    sigma = rng.uniform(0.2, 2.0, n)
    angle = rng.uniform(0, 2 * np.pi, n)
    dp = np.stack([np.cos(angle), np.sin(angle)], 1) * (sigma * (1.0 - rng.uniform(0, 1e-3, n)))[:, None]
    dv = rng.normal(size=(n, 2))
    dv[: n // 4] -= (dv[: n // 4] * dp[: n // 4]).sum(1, keepdims=True) * dp[: n // 4] / sigma[: n // 4, None] ** 2
    return dp, dv, sigma  # the first quarter slides by: no normal approach


def _assert_same_times(kernel_t: np.ndarray, truth: np.ndarray):
    np.testing.assert_array_equal(np.isinf(kernel_t), np.isinf(truth))
    hit = np.isfinite(truth)
    np.testing.assert_allclose(kernel_t[hit], truth[hit], rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("cases", ["random", "grazing", "touching"])
def test_contact_time_matches_the_exact_engine(cases):
    if cases == "random":
        dp, dv, sigma = RNG.normal(size=(3000, 2)) * 2, RNG.normal(size=(3000, 2)) * 3, RNG.uniform(0.2, 2.0, 3000)
    else:
        dp, dv, sigma = (_grazing_pairs if cases == "grazing" else _touching_pairs)(3000, RNG)
    truth = contact_times(dp, dv, sigma)
    got = kernel.contact_time(_t(dp), _t(dv), _t(sigma)).numpy()
    hits = np.isfinite(truth).mean()
    assert 0.05 < hits < 0.95  # both hits and misses are exercised
    _assert_same_times(got, truth)


def test_on_random_pairs_and_walls_the_kernel_is_the_exact_engine_to_round_off():
    """The kernel and the reference share the formula, so random cases agree to a few ulps."""
    rng = np.random.default_rng(0)
    dp, dv, sigma = rng.normal(size=(2000, 2)) * 2, rng.normal(size=(2000, 2)) * 3, rng.uniform(0.2, 2.0, 2000)
    got, want = kernel.contact_time(_t(dp), _t(dv), _t(sigma)).numpy(), contact_times(dp, dv, sigma)
    np.testing.assert_array_equal(np.isinf(got), np.isinf(want))
    np.testing.assert_allclose(got, want, rtol=1e-14)
    box = (-3.0, -2.0, 4.0, 5.0)
    pos, vel, r = rng.uniform(-1, 2, (500, 2)), rng.normal(size=(500, 2)), rng.uniform(0.1, 0.5, 500)
    got = kernel.wall_time(_t(pos), _t(vel), _t(r), _t([box] * 500)).numpy()
    np.testing.assert_allclose(got, wall_times(pos, vel, r, box), rtol=1e-15)


def test_slow_approach_below_the_tolerance_is_no_approach():
    dp, sigma = np.array([[1.0, 0.0], [1.0, 0.0]]), np.array([1.0, 1.0])
    dv = np.array([[-0.1 * APPROACH_TOL, 0.0], [-10 * APPROACH_TOL, 0.0]])  # touching
    got = kernel.contact_time(_t(dp), _t(dv), _t(sigma)).numpy()
    np.testing.assert_array_equal(got, [np.inf, 0.0])
    np.testing.assert_array_equal(got, contact_times(dp, dv, sigma))


def _disks_in_box(n: int, box, rng):
    radius = rng.uniform(0.1, 0.6, n)
    lo, hi = np.array(box[:2]) + radius[:, None], np.array(box[2:]) - radius[:, None]
    pos = lo + (hi - lo) * rng.uniform(size=(n, 2))
    pos[: n // 10, 0] = lo[: n // 10, 0]  # a tenth already at the xmin wall
    vel = rng.normal(size=(n, 2)) * 3
    vel[n // 10: n // 5, 1] = 0.0  # and a tenth not moving along y
    return pos, vel, radius


def test_wall_time_matches_the_exact_engine():
    box = (-2.0, -1.0, 3.0, 2.5)
    pos, vel, radius = _disks_in_box(2000, box, RNG)
    truth = wall_times(pos, vel, radius, box)
    got = kernel.wall_time(_t(pos), _t(vel), _t(radius), _t([box] * len(pos))).numpy()
    _assert_same_times(got, truth)
    free = kernel.wall_time(_t(pos), _t(vel), _t(radius), torch.full((len(pos), 4), torch.nan))
    assert torch.isinf(free).all()


def test_swept_pair_test_is_a_contact_within_the_frame():
    """margin 0: the swept test says a pair can touch exactly when the exact contact time is ≤ dt."""
    dp, dv = RNG.normal(size=(4000, 2)) * 1.5, RNG.normal(size=(4000, 2)) * 10
    sigma = RNG.uniform(0.2, 1.0, 4000)
    apart = np.linalg.norm(dp, axis=1) > sigma
    dp, dv, sigma = dp[apart], dv[apart], sigma[apart]
    truth = contact_times(dp, dv, sigma) <= DT
    got = kernel.pairs_can_touch(_t(dp), _t(dv), _t(sigma), DT, 0.0).numpy()
    assert 0.05 < truth.mean() < 0.95
    np.testing.assert_array_equal(got, truth)
    wider = kernel.pairs_can_touch(_t(dp), _t(dv), _t(sigma), DT, 0.1).numpy()
    assert (wider >= got).all() and wider.sum() > got.sum()


def test_swept_wall_test_is_a_wall_contact_within_the_frame():
    """margin 0: reachable exactly when the exact wall time is ≤ dt. Disks touching a wall are
    left out: the kernel counts one as reaching it whichever way it moves (gap ≤ margin), the
    exact engine only if it moves at it, and which side of 0 their gap rounds to is chance."""
    box, dt = (-2.0, -1.0, 3.0, 2.5), 0.3
    pos, vel, radius = _disks_in_box(2000, box, RNG)
    truth = wall_times(pos, vel, radius, box) <= dt
    got = kernel.walls_can_touch(_t(pos), _t(vel), _t(radius), _t([box] * len(pos)), dt, 0.0).numpy()
    assert 0.05 < truth.mean() < 0.95
    away = len(pos) // 10  # the touching ones
    np.testing.assert_array_equal(got[away:], truth[away:])
    np.testing.assert_array_equal(got[:away, 1:], truth[:away, 1:])


@pytest.mark.parametrize("e", [1.0, 0.6, 0.0])
def test_pair_impulse_is_the_exact_engines_collision(e):
    n = 200
    sigma, m = RNG.uniform(0.4, 2.0, n), RNG.uniform(0.5, 5.0, (n, 2))
    angle = RNG.uniform(0, 2 * np.pi, n)
    dp = np.stack([np.cos(angle), np.sin(angle)], 1) * sigma[:, None]
    vel = RNG.normal(size=(n, 2, 2))
    vel[:, 1] = vel[:, 0] + RNG.normal(size=(n, 2)) * 0.3 - 3.0 * dp / sigma[:, None]  # body 1 approaches body 0
    m_r = m[:, 0] * m[:, 1] / m.sum(1)
    jn = kernel.pair_impulse(_t(dp), _t(vel[:, 1] - vel[:, 0]), _t(m_r), torch.full((n,), e, dtype=torch.float64)).numpy()
    for k in range(n):
        solver = ExactSolver([[0.0, 0.0], dp[k]], vel[k], m[k], [sigma[k] / 2] * 2, restitution=e)
        solver.advance_to(1e-9)
        after = solver.state()[1]
        np.testing.assert_allclose(after[1], vel[k, 1] + jn[k] / m[k, 1], rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(after[0], vel[k, 0] - jn[k] / m[k, 0], rtol=1e-12, atol=1e-12)


def test_energy_momentum_penetration_agree():
    n, scenes = 6, 5
    pos = RNG.uniform(0, 4, (scenes, n, 2))
    vel = RNG.normal(size=(scenes, n, 2))
    mass, radius = RNG.uniform(0.5, 5, n), RNG.uniform(0.3, 0.9, n)
    batch = torch.arange(scenes).repeat_interleave(n)
    m_all, r_all = _t(np.tile(mass, scenes)), _t(np.tile(radius, scenes))
    v_all, p_all = _t(vel.reshape(-1, 2)), _t(pos.reshape(-1, 2))
    np.testing.assert_allclose(kernel.kinetic_energy(v_all, m_all, batch, scenes).numpy(),
                               q.kinetic_energy(vel, mass), rtol=1e-14)
    np.testing.assert_allclose(kernel.momentum(v_all, m_all, batch, scenes).numpy(), q.momentum(vel, mass),
                               rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(kernel.momentum_scale(v_all, m_all, batch, scenes).numpy(),
                               [q.momentum_scale(v, mass) for v in vel], rtol=1e-14)
    i, j = np.triu_indices(n, 1)
    for s in range(scenes):
        pen = losses.pair_penetration(_t(pos[s]), _t(radius), torch.tensor(np.stack([i, j])))
        assert abs(float(pen.max()) - float(q.penetration(pos[s], radius))) < 1e-12
    box = (-1.0, -1.0, 3.0, 3.0)
    walls = losses.wall_penetration(p_all, r_all, _t([box] * scenes), batch)
    np.testing.assert_allclose(walls.reshape(scenes, n).amax(1).numpy(), q.wall_penetration(pos, radius, box),
                               rtol=1e-12, atol=1e-15)


def test_windows_flag_exactly_the_frames_the_contact_graph_or_a_wall_contact_has():
    n, steps, dt, margin = 5, 30, 0.1, 0.1
    rng = np.random.default_rng(5)
    pos = np.clip(np.cumsum(rng.normal(scale=0.3, size=(n, steps + 1, 2)), axis=1), -1.0, 1.0)
    pos = pos + np.array([1.6, 0.0]) * np.arange(n)[:, None, None]  # a row of disks jiggling into each other
    vel = rng.normal(scale=2.0, size=(n, steps + 1, 2))
    radius = RNG.uniform(0.2, 0.6, n)
    box = np.array([-1.8, -1.8, 8.2, 1.8])
    batch = torch.zeros(n, dtype=torch.long)
    pair_frames, wall_frames = [], []
    for k in range(steps + 1):
        p, v, r = _t(pos[:, k]), _t(vel[:, k]), _t(radius)
        pair_frames.append(contact_graph(p, v, r, batch, dt, margin).shape[1] > 0)
        wall_frames.append(len(wall_contacts(p, v, r, batch, _t(box)[None], dt, margin)[0]) > 0)
    pair_frames, wall_frames = np.array(pair_frames), np.array(wall_frames)
    assert pair_frames.any() and wall_frames.any() and not (pair_frames | wall_frames).all()
    np.testing.assert_array_equal(contact_frames(pos, vel, radius, dt, margin, box), pair_frames | wall_frames)
    np.testing.assert_array_equal(contact_frames(pos, vel, radius, dt, margin, None), pair_frames)

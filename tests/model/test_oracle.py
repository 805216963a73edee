"""The decoder's physics structure is exact: with the analytic impulse in place of the MLP,
one learned step reproduces the event-driven engine for a contact in the middle of a frame
(pair frame, signs, the −t*·J position correction and the wall ghosts all agree)."""
import numpy as np
import pytest
import torch

from pignn.model.api import state_from_scenes
from pignn.model.simulator import LearnedSimulator
from pignn.physics import simulate
from pignn.physics.scene import Scene

CONTACT_TOL = 1e-9  # m; |gap at t*| below this means the pair touches within the frame


def use_oracle(sim, e, wall):
    """(a, b, c, d) = (−(1+e) dv·n / s, 0, 0, 0) for touching pairs; a wall ghost mirrors the
    body, so there dv·n is twice the approach speed (hence the factor 1/2)."""
    s = float(sim.normaliser.vel_scale)

    def coefficients(h, edge, pairs, frame):
        hit = (frame.gap_star.abs() < CONTACT_TOL) & (frame.dvn < 0)
        a = torch.where(hit, -(1 + e) * frame.dvn / s * (0.5 if wall else 1.0), 0 * frame.dvn)
        return torch.stack([a, 0 * a, 0 * a, 0 * a], dim=1)

    sim.decoder.coefficients = coefficients


@pytest.mark.parametrize("e", [1.0, 0.6])
def test_oracle_pair_step_matches_exact_engine(e):
    # an oblique hit at t ≈ 0.04 s, mid-frame, unequal masses; plus a free body
    scene = Scene([[0.0, 0.0], [1.15, 0.3], [9.0, 9.0]], [[2.0, 0.5], [-1.5, 0.0], [0.3, 0.1]],
                  [1.0, 3.0, 2.0], [0.5, 0.5, 0.4], restitution=e)
    sim = LearnedSimulator(hidden=16, layers=1, heads=2)
    use_oracle(sim, e, wall=False)
    out = sim(state_from_scenes([scene]))
    truth = simulate(scene, steps=1, engine="exact")
    assert out.num_edges == 2
    assert np.allclose(out.vel.numpy(), truth.velocities[1], atol=1e-9)
    assert np.allclose(out.pos.numpy(), truth.positions[1], atol=1e-9)


def test_oracle_wall_step_matches_exact_engine():
    scene = Scene([[0.6, 1.0], [2.0, 2.0]], [[-1.5, 0.7], [0.2, 0.0]], [2.0, 1.0], [0.5, 0.5],
                  restitution=0.8, box=(0.0, 0.0, 10.0, 10.0))
    sim = LearnedSimulator(hidden=16, layers=1, heads=2)
    use_oracle(sim, 0.8, wall=True)
    out = sim(state_from_scenes([scene]))
    truth = simulate(scene, steps=1, engine="exact")
    assert out.num_edges == 0 and out.num_wall_contacts == 1
    assert np.allclose(out.vel.numpy(), truth.velocities[1], atol=1e-9)
    assert np.allclose(out.pos.numpy(), truth.positions[1], atol=1e-9)

"""The fit's forward model: the replay equals the exact engine, its Jacobian equals finite
differences of the engine, and the backward run (velocities negated, restitution 1/e) undoes
a forward one."""
import numpy as np
import pytest
import torch

from pignn.identify.events import contact_groups, run_logged
from pignn.identify.forward import pack, replay

DT, FRAMES = 0.1, 10
# a chain: 0 hits 1 (frame 4), 1 then hits 2 (frame 6); 2 then meets the xmax wall
CHAIN = dict(pos=np.array([[0.0, 0.0], [1.5, 0.1], [3.0, -0.1]]), vel=np.array([[2.0, 0.0], [0.0, 0.0], [-1.0, 0.0]]),
             mass=np.array([1.0, 2.0, 0.7]), radii=np.array([0.5, 0.4, 0.3]), e=0.8, box=(-2.0, -3.0, 3.35, 3.0))


def logged(case, **change):
    c = {**case, **change}
    return run_logged(c["pos"], c["vel"], c["mass"], c["radii"], c["e"], c["box"], DT, FRAMES)


def replayed(theta, case, contacts):
    return replay(theta, torch.tensor(case["radii"]), torch.tensor(case["box"], dtype=torch.float64), DT, FRAMES, contacts)


def theta_of(case):
    return torch.tensor(pack(case["pos"], case["vel"], np.log(case["mass"]), case["e"]))


def test_the_chain_has_pair_and_wall_contacts_and_the_replay_matches_exact():
    frames, _, contacts = logged(CHAIN)
    assert [(c.body, c.partner) for c in contacts if c.partner >= 0] == [(0, 1), (1, 2)]
    assert any(c.partner == -3 for c in contacts)  # the xmax wall
    assert np.abs(replayed(theta_of(CHAIN), CHAIN, contacts).numpy() - frames).max() < 1e-12
    group, identified = contact_groups(3, contacts)
    assert group.tolist() == [0, 0, 0] and identified.all()


@pytest.mark.parametrize("k", range(16))
def test_jacobian_column_equals_central_differences_of_the_engine(k):
    frames, _, contacts = logged(CHAIN)
    theta = theta_of(CHAIN)
    jac = torch.func.jacfwd(lambda t: replayed(t, CHAIN, contacts))(theta)[..., k].numpy()
    h = 1e-6
    sides = []
    for sign in (1, -1):
        t = theta.numpy().copy()
        t[k] += sign * h
        f, _, c = run_logged(t[:6].reshape(3, 2), t[6:12].reshape(3, 2), np.exp(t[12:15]), CHAIN["radii"], t[15],
                             CHAIN["box"], DT, FRAMES)
        assert [(x.body, x.partner) for x in c] == [(x.body, x.partner) for x in contacts]  # same sequence
        sides.append(f)
    fd = (sides[0] - sides[1]) / (2 * h)
    assert np.abs(jac - fd).max() < 1e-6 * max(1.0, np.abs(fd).max()), np.abs(jac - fd).max()
    if k in (12, 13, 14, 15):  # masses and e act only through contacts: the columns are not zero
        assert np.abs(jac).max() > 1e-3


def test_backward_run_with_inverse_restitution_recovers_frame_zero():
    frames, vel, _ = logged(CHAIN)
    back, back_vel, _ = run_logged(frames[-1], -vel[-1], CHAIN["mass"], CHAIN["radii"], 1 / CHAIN["e"],
                                   CHAIN["box"], DT, FRAMES)
    assert np.abs(back[::-1] - frames).max() < 1e-10
    assert np.abs(-back_vel[-1] - CHAIN["vel"]).max() < 1e-10

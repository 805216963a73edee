"""The fit's gradient path through the frame solver: the backward window equals the exact engine,
gradcheck holds on a chain and on a wall contact, the batched Jacobian equals central differences
of the exact engine, and the backward run (velocities negated, restitution 1/e) undoes a forward one."""
import numpy as np
import pytest
import torch

from pignn.identify.events import contact_groups, run_logged
from pignn.identify.solver_model import pack, stacked_jacobians, window_frames, window_jacobian

DT, FRAMES = 0.1, 10
# a chain: 0 hits 1 (frame 4), 1 then hits 2 (frame 6); 2 then meets the xmax wall (frame 10)
CHAIN = dict(pos=np.array([[0.0, 0.0], [1.5, 0.1], [3.0, -0.1]]), vel=np.array([[2.0, 0.0], [0.0, 0.0], [-1.0, 0.0]]),
             mass=np.array([1.0, 2.0, 0.7]), radii=np.array([0.5, 0.4, 0.3]), e=0.8, box=(-2.0, -3.0, 3.35, 3.0))


@pytest.fixture(scope="module")
def forward():
    c = CHAIN
    return run_logged(c["pos"], c["vel"], c["mass"], c["radii"], c["e"], c["box"], DT, FRAMES)


def theta_at_h(forward, e=CHAIN["e"]):
    """θ at frame H of the chain's forward run."""
    frames, vel, _ = forward
    return pack(frames[-1], vel[-1], np.log(CHAIN["mass"]), e)


def test_the_chain_holds_pair_and_wall_contacts(forward):
    _, _, contacts = forward
    assert [(c.body, c.partner) for c in contacts] == [(0, 1), (1, 2), (2, -3)]  # -3: the xmax wall
    group, identified = contact_groups(3, contacts)
    assert group.tolist() == [0, 0, 0] and identified.all()


def test_the_solver_window_equals_the_exact_frames(forward):
    frames, jac = window_jacobian(theta_at_h(forward), CHAIN["radii"], CHAIN["box"], DT, FRAMES)
    assert np.abs(frames.reshape(FRAMES + 1, 3, 2) - forward[0]).max() < 1e-12
    assert jac.shape == (2 * 3 * (FRAMES + 1), 16)


@pytest.mark.parametrize("start, frames, box, contacts", [(9, 8, None, [(1, 2), (0, 1)]),
                                                    (10, 3, CHAIN["box"], [(2, -3)])], ids=["chain", "wall"])
def test_gradcheck_through_resolve_frame(forward, start, frames, box, contacts):
    """Backwards from frame 9 to 1 the window holds both pair contacts of the chain; from 10 to 7, in
    the box, the wall contact alone."""
    pos, vel, _ = forward
    mass, radii = CHAIN["mass"], CHAIN["radii"]
    _, _, seen = run_logged(pos[start], -vel[start], mass, radii, 1 / CHAIN["e"], box, DT, frames)
    assert [(c.body, c.partner) for c in seen] == contacts  # the window holds what it claims to test
    theta = torch.tensor(pack(pos[start], vel[start], np.log(mass), CHAIN["e"]), requires_grad=True)
    box_t = None if box is None else torch.tensor(box, dtype=torch.float64)[None]
    assert torch.autograd.gradcheck(lambda t: window_frames(t[None], torch.tensor(radii), box_t, DT, frames),
                                    (theta,), eps=1e-7, atol=1e-6)


@pytest.mark.parametrize("k", range(16))
def test_jacobian_column_equals_central_differences_of_the_exact_engine(forward, k):
    theta = theta_at_h(forward)
    _, jac = window_jacobian(theta, CHAIN["radii"], CHAIN["box"], DT, FRAMES)
    h, sides = 1e-6, []
    for sign in (1, -1):
        t = theta.copy()
        t[k] += sign * h
        back, _, c = run_logged(t[:6].reshape(3, 2), -t[6:12].reshape(3, 2), np.exp(t[12:15]), CHAIN["radii"],
                                1 / t[15], CHAIN["box"], DT, FRAMES)
        assert len(c) == 3  # the same contacts on both sides: the frames are smooth here
        sides.append(back[::-1].reshape(-1))
    fd = (sides[0] - sides[1]) / (2 * h)
    assert np.abs(jac[:, k] - fd).max() < 1e-6 * max(1.0, np.abs(fd).max()), np.abs(jac[:, k] - fd).max()
    if k >= 12:  # masses and e act only through contacts: their columns are not zero
        assert np.abs(jac[:, k]).max() > 1e-3


def test_backward_run_with_inverse_restitution_recovers_frame_zero(forward):
    frames, vel, _ = forward
    back, back_vel, _ = run_logged(frames[-1], -vel[-1], CHAIN["mass"], CHAIN["radii"], 1 / CHAIN["e"],
                                   CHAIN["box"], DT, FRAMES)
    assert np.abs(back[::-1] - frames).max() < 1e-10
    assert np.abs(-back_vel[-1] - CHAIN["vel"]).max() < 1e-10


def test_forward_and_reverse_mode_give_the_same_jacobian(forward):
    theta = theta_at_h(forward)
    stacks = [np.stack([theta, theta + 1e-3])]
    args = ([CHAIN["radii"]], [CHAIN["box"]], DT, FRAMES)
    (f_frames, f_jac), = stacked_jacobians(stacks, *args, mode="forward")
    (r_frames, r_jac), = stacked_jacobians(stacks, *args, mode="reverse")
    assert f_jac.shape == r_jac.shape == (2, 2 * 3 * (FRAMES + 1), 16)
    assert np.abs(f_frames - r_frames).max() < 1e-12 and np.abs(f_jac - r_jac).max() < 1e-9
    with pytest.raises(ValueError, match="mode must be forward or reverse, got 'sideways'"):
        stacked_jacobians(stacks, *args, mode="sideways")


def test_forward_mode_keeps_off_torchs_python_kernels(forward):
    # a dual-by-plain operation (a Python scalar, a radius without a tangent) sends torch 2.13 through
    # ZeroTensor kernels written in Python (torch/_refs, torch/_prims): ~40× the cost of a call. The
    # chain has pair and wall contacts, so every kernel of the loop runs here.
    import sys

    theta = theta_at_h(forward)
    entered = []

    def watch(frame, event, arg):
        if event == "call" and any(part in frame.f_code.co_filename for part in ("torch/_refs", "torch/_prims")):
            entered.append(f"{frame.f_code.co_filename}:{frame.f_code.co_name}")

    stacked_jacobians([theta[None]], [CHAIN["radii"]], [CHAIN["box"]], DT, FRAMES)  # warm: lazy imports
    sys.setprofile(watch)
    try:
        stacked_jacobians([theta[None]], [CHAIN["radii"]], [CHAIN["box"]], DT, FRAMES, mode="forward")
    finally:
        sys.setprofile(None)
    assert not entered, entered[:5]

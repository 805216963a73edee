"""The learned response cannot create energy, for any weights (``model/response.py``, form "bounded").

Each check draws random weights (scaled up so that the raw outputs sweep far past both bounds)
and runs them through the frame solver on single contacts, chains, a disk squeezed by two at the
same instant, walls and rough contacts: the energy of every contact's pair, spin included, after
the impulse is at most the energy before (+1e-12 relative), and so is every frame's. The earlier
"free" response fails the same check, so the check binds.
"""
import numpy as np
import pytest
import torch

from pignn import Scene
from pignn.model.api import state_from_scenes
from pignn.model.event_simulator import EventSimulator
from pignn.model.response import ContactResponse
from pignn.physics import frame_solver as fs
from pignn.physics.contact_kernel import kinetic_energy, rotational_energy, tangent_of
from pignn.physics.neighbours import dot

ENERGY_TOL = 1e-12  # relative: round-off of one contact


def _random_response(seed: int, form: str = "bounded", gain: float = 20.0, stick_zone: float = 0.0,
                     features: str = "plain", slip_floor: float = -1.0) -> ContactResponse:
    torch.manual_seed(seed)
    resp = ContactResponse(hidden=16, context=0, form=form, stick_zone=stick_zone, features=features,
                           slip_floor=slip_floor)
    with torch.no_grad():
        resp.head[-1].weight.mul_(gain)
        resp.head[-1].bias.uniform_(-3.0, 3.0)
    return resp


def _constant_response(rebound: float, slip: float, stick_zone: float = 0.0, slip_floor: float = -1.0) -> ContactResponse:
    """A response whose raw outputs (g, b) are these two numbers for every contact (all weights zero)."""
    resp = ContactResponse(hidden=8, context=0, stick_zone=stick_zone, slip_floor=slip_floor)
    with torch.no_grad():
        for layer in resp.head:
            if isinstance(layer, torch.nn.Linear):
                layer.weight.zero_()
        resp.head[-1].bias.copy_(torch.tensor([rebound, slip]))
    return resp


def contact_energy_change(c, impulse: torch.Tensor) -> torch.Tensor:
    """ΔE (K,) of each contact's two bodies from the impulse on the second (−on the first): the
    relative motion ½ m_r |u|² and, for rough contacts, ½ I ω² of both (I = ½ m r²; a wall has none)."""
    m_r = c.reduced_mass
    u_after = c.rel_vel + impulse / m_r[:, None]
    change = 0.5 * m_r * (dot(u_after, u_after) - dot(c.rel_vel, c.rel_vel))
    if c.is_rough:
        j_t = dot(impulse, tangent_of(c.normal))
        for spin, r, m in ((c.spin_first, c.r_first, c.m_first), (c.spin_second, c.r_second, c.m_second)):
            inertia = torch.where(torch.isfinite(m), 0.5 * m * r**2, torch.zeros_like(m))
            turned = spin - torch.where(inertia > 0, r * j_t / inertia.clamp_min(1e-300), torch.zeros_like(m))
            change = change + 0.5 * inertia * (turned**2 - spin**2)
    return change


def _slip_after(c, j):
    """The slip of the contact points after the impulse j: u·t changes by J_t/m_r, each spin by −r J_t/I."""
    j_t = dot(j, c.tangent)
    inv = 1.0 / c.m_second + torch.where(c.is_wall, torch.zeros_like(c.m_first), 1.0 / c.m_first)
    return c.slip + j_t * (inv + 2.0 * inv)


def _energy(state, spin=None) -> torch.Tensor:
    e = kinetic_energy(state[1], state[2], state[5], int(state[5].max()) + 1)
    if spin is not None:
        e = e + rotational_energy(spin, state[2], state[3], state[5], int(state[5].max()) + 1)
    return e


def _scenes(rough: bool) -> list[Scene]:
    rng = np.random.default_rng(11)
    spin = (lambda n: rng.normal(0.0, 3.0, n)) if rough else (lambda n: np.zeros(n))
    mu = (lambda: float(rng.uniform(0.05, 1.0))) if rough else (lambda: 0.0)
    scenes = [
        # a single oblique contact, unequal masses
        Scene([[0.0, 0.0], [1.5, 0.4]], [[2.0, 0.0], [-1.0, 0.3]], [1.0, 3.0], [0.5, 0.4], restitution=0.9,
              friction=mu(), angular_velocities=spin(2)),
        # a chain: 0 hits 1, which hits 2 inside the frame
        Scene([[0.0, 0.0], [0.62, 0.03], [1.25, -0.02]], [[3.0, 0.2], [0.0, 0.0], [0.0, 0.1]], [1.0, 2.0, 1.5],
              [0.3, 0.3, 0.3], restitution=1.0, friction=mu(), angular_velocities=spin(3)),
        # a light disk at rest squeezed by two heavy ones at the same instant
        Scene([[-1.1, 0.0], [0.0, 0.0], [1.1, 0.0]], [[2.0, 0.0], [0.0, 0.0], [-2.0, 0.0]], [5.0, 0.5, 5.0],
              [0.5, 0.4, 0.5], restitution=1.0, friction=mu(), angular_velocities=spin(3)),
        # walls: a corner hit and a grazing one
        Scene([[4.45, 4.45], [-4.5, 0.0]], [[2.0, 2.5], [-1.5, 0.2]], [1.0, 2.0], [0.4, 0.45], restitution=1.0,
              box=(-5.0, -5.0, 5.0, 5.0), friction=mu(), angular_velocities=spin(2)),
    ]
    return scenes


@pytest.mark.parametrize("features", ["plain", "log"])
@pytest.mark.parametrize("stick_zone", [0.0, 0.1], ids=["no-stick-zone", "stick-zone"])
@pytest.mark.parametrize("rough", [False, True], ids=["smooth", "rough"])
@pytest.mark.parametrize("seed", range(6))
def test_no_contact_and_no_frame_gains_energy_for_random_weights(seed, rough, stick_zone, features):
    worst, contacts = _worst_gain(_random_response(seed, stick_zone=stick_zone, features=features), rough)
    assert contacts >= 5  # over five frames: single, chain, squeezed and wall contacts
    assert worst <= ENERGY_TOL, worst


@pytest.mark.parametrize("seed", range(6))
def test_no_contact_gains_energy_for_random_weights_with_the_slip_floor_at_zero(seed):
    worst, contacts = _worst_gain(_random_response(seed, features="log", slip_floor=0.0), rough=True)
    assert contacts >= 5
    assert worst <= ENERGY_TOL, worst


def test_the_free_response_fails_the_same_check():
    worst = max(_worst_gain(_random_response(seed, form="free"), rough=False)[0] for seed in range(6))
    assert worst > 1e-3  # an unbounded rebound creates energy: the check above binds


def _worst_gain(resp: ContactResponse, rough: bool) -> tuple[float, int]:
    """The largest relative energy gain of any contact or frame, and how many contacts were checked."""
    state = state_from_scenes(_scenes(rough), rough=True)
    gains, count = [], 0

    def spy(c):
        nonlocal count
        j = resp(c, None)
        scale = 0.5 * c.reduced_mass * dot(c.rel_vel, c.rel_vel)
        if c.is_rough:
            scale = scale + 0.25 * c.m_second * (c.r_second * c.spin_second) ** 2
        gains.append((contact_energy_change(c, j) / scale).max().item())
        count += len(j)
        return j

    pos, vel, spin = state.pos, state.vel, state.spin
    for _ in range(5):  # five frames: the contacts of later frames meet outputs of earlier ones
        args = (pos, vel, state.mass, state.radius, state.restitution, state.batch)
        before = _energy(args, spin)
        with torch.no_grad():
            out = fs.resolve_frame(*args, state.box, 0.1, state.num_scenes, response=spy, spin=spin,
                                   friction=state.friction)
        pos, vel, spin = out.pos, out.vel, out.spin
        gains.append(((_energy((pos, vel, *args[2:]), spin) - before) / before).max().item())
    return max(gains), count


def test_an_elastic_output_at_the_bound_keeps_the_energy_exactly():
    # weights that put g and β past 1 on every contact: the contact is exactly elastic and frictionless
    resp = _constant_response(5.0, 5.0)
    state = state_from_scenes(_scenes(False), rough=True)
    args = (state.pos, state.vel, state.mass, state.radius, state.restitution, state.batch)
    with torch.no_grad():
        out = fs.resolve_frame(*args, state.box, 0.1, state.num_scenes, response=lambda c: resp(c, None),
                               spin=state.spin, friction=state.friction)
        ref = fs.resolve_frame(*args, state.box, 0.1, state.num_scenes)  # eq. 4 at e = 1 (these scenes' e)
    elastic = state.restitution == 1.0
    assert torch.allclose(out.vel[elastic], ref.vel[elastic], atol=1e-14, rtol=0)
    assert torch.equal(out.spin, torch.zeros_like(out.spin))


def test_a_disk_turning_model_rolls_out_a_smooth_scene_with_spins_kept_internally():
    sim = EventSimulator(hidden=16, layers=1, heads=2)
    assert sim.turns_disks
    state = state_from_scenes(_scenes(False)[:1], rough=sim.turns_disks)
    frames = sim.rollout_frames(state, 3)
    assert frames.spin is not None and frames.spin.shape == (4, 2)


def _first_frame_contacts(rough: bool) -> list:
    """The Contacts batches the frame solver hands the response in the first frame of the scenes above."""
    state = state_from_scenes(_scenes(rough), rough=True)
    seen, reference = [], _random_response(0)

    def spy(c):
        seen.append(c)
        return reference(c, None)

    with torch.no_grad():
        fs.resolve_frame(state.pos, state.vel, state.mass, state.radius, state.restitution, state.batch, state.box,
                         0.1, state.num_scenes, response=spy, spin=state.spin, friction=state.friction)
    return seen


def test_training_noise_acts_only_in_training_and_keeps_energy_from_rising():
    resp = _random_response(3)
    contacts = _first_frame_contacts(rough=True)
    with torch.no_grad():
        clean = [resp(c, None) for c in contacts]
        resp.output_noise = 0.5
        resp.eval()
        assert all(torch.equal(resp(c, None), j) for c, j in zip(contacts, clean))  # inference: no noise
        resp.train()
        torch.manual_seed(0)
        noisy = [resp(c, None) for c in contacts]
    assert any(not torch.equal(a, b) for a, b in zip(noisy, clean))
    torch.manual_seed(1)
    worst, _ = _worst_gain(resp, rough=True)  # noise goes in before the clamps: still no gain
    assert worst <= ENERGY_TOL, worst


@pytest.mark.parametrize("noise", [0.0, 0.05])
def test_training_noise_pushes_an_elastic_rebound_past_its_bound(noise):
    # the elastic contacts of the first frame, trained on their outgoing normal speed from a rebound that
    # starts below 1: without noise the raw output creeps up to 1 and stops there (the gradient vanishes at
    # the bound), so round-off and any pull of other contacts leave it on either side; with noise σ it moves
    # a margin past 1, where inference keeps the energy exactly
    contacts = _first_frame_contacts(rough=False)
    torch.manual_seed(0)
    resp = _constant_response(0.9, 0.9)
    resp.output_noise = noise
    resp.train()
    opt = torch.optim.SGD([resp.head[-1].bias], lr=0.05)
    for _ in range(400):
        loss = 0.0
        for c in contacts:
            elastic = c.restitution == 1.0
            j_n = dot(resp(c, None), c.normal)
            u_n = dot(c.rel_vel, c.normal)
            error = j_n / (c.reduced_mass * u_n) + 2.0  # relative to the elastic truth J_n = −2 m_r u·n
            loss = loss + (error[elastic] ** 2).sum()
        opt.zero_grad()
        loss.backward()
        opt.step()
    raw = resp.head[-1].bias[0].item()
    if noise == 0.0:
        assert abs(raw - 1.0) < 1e-3
    else:
        assert raw > 1.0 + noise, raw


def test_the_training_noise_reaches_only_outputs_near_or_past_a_bound():
    from pignn.model.response import noise_at_bounds

    #                 g: inside, near 1, past 1, near 0 | β: inside, past −1, near 1, inside
    out = torch.tensor([[0.5, 0.0], [0.985, -1.2], [1.3, 0.98], [0.02, 0.4]], dtype=torch.float64)
    torch.manual_seed(0)
    moved = noise_at_bounds(out, 0.01) != out
    assert moved.tolist() == [[False, False], [True, True], [True, True], [True, False]]
    assert bool((noise_at_bounds(out, 0.01, band=None) != out).all())  # band=None: every output


def test_a_raw_slip_inside_the_stick_zone_sticks_exactly():
    from pignn.model.response import stick_zone_passing_gradient

    b = torch.tensor([-1.0, -0.3, -0.05, 0.0, 0.049, 0.1, 0.5, 1.0], dtype=torch.float64, requires_grad=True)
    beta = stick_zone_passing_gradient(b, 0.05)
    expected = torch.tensor([-1.0, -0.25 / 0.95, 0.0, 0.0, 0.0, 0.05 / 0.95, 0.45 / 0.95, 1.0], dtype=torch.float64)
    torch.testing.assert_close(beta.detach(), expected, rtol=0, atol=1e-15)
    beta.sum().backward()
    assert torch.equal(b.grad, torch.ones_like(b))  # straight through: a contact inside the zone still learns
    with torch.no_grad():
        torch.testing.assert_close(stick_zone_passing_gradient(b, 0.05), expected, rtol=0, atol=1e-15)
    assert stick_zone_passing_gradient(b, 0.0) is b


def test_a_rough_contact_whose_slip_output_is_in_the_stick_zone_leaves_without_slip():
    resp = _constant_response(0.5, 0.07, stick_zone=0.1)  # g = 0.5, b inside the zone
    for c in _first_frame_contacts(rough=True):
        slip_after = _slip_after(c, resp(c, None))  # I = ½ m r²: r²/I = 2/m
        torch.testing.assert_close(slip_after, torch.zeros_like(slip_after), rtol=0, atol=1e-12)


def test_all_spins_gives_the_spins_a_disk_turning_model_gives_a_smooth_scene():
    # a response that keeps only half the slip turns smooth disks too; rollout(all_spins=True) shows those
    # spins (the energy that cannot rise counts them), the default keeps a smooth scene's Trajectory smooth
    from pignn.model.api import PretrainedModel

    sim = EventSimulator(hidden=16, layers=1, heads=2).eval()
    with torch.no_grad():
        sim.decoder.head[-1].weight.zero_()
        sim.decoder.head[-1].bias.copy_(torch.tensor([1.0, 0.5]))  # g = 1, β = 0.5
    model = PretrainedModel.from_simulator(sim)
    scene = _scenes(False)[0]  # one oblique contact, smooth
    assert model.rollout(scene, steps=20).angular_velocities is None
    turned = model.rollout(scene, steps=20, all_spins=True)
    assert turned.angular_velocities.shape == (21, 2) and np.abs(turned.angular_velocities[-1]).min() > 0.01
    energy = 0.5 * (scene.masses * (turned.velocities**2).sum(-1)).sum(-1) \
        + 0.5 * (scene.inertia * turned.angular_velocities**2).sum(-1)
    assert (np.diff(energy) <= 1e-12 * energy[0]).all()


@pytest.mark.parametrize("raw", [0.0, -0.3, -5.0])
def test_with_the_slip_floor_at_zero_every_raw_slip_at_or_below_zero_sticks_exactly(raw):
    resp = _constant_response(0.5, raw, slip_floor=0.0)
    for c in _first_frame_contacts(rough=True):
        slip_after = _slip_after(c, resp(c, None))
        torch.testing.assert_close(slip_after, torch.zeros_like(slip_after), rtol=0, atol=1e-12)


def test_with_the_slip_floor_at_minus_one_a_negative_raw_slip_reverses_the_slip():
    resp = _constant_response(0.5, -0.25, slip_floor=-1.0)  # β = −0.25 (exact in float32): the points slip back
    for c in _first_frame_contacts(rough=True):
        torch.testing.assert_close(_slip_after(c, resp(c, None)), -0.25 * c.slip, rtol=0, atol=1e-12)


def test_the_training_noise_reaches_raw_slips_near_the_slip_floor():
    from pignn.model.response import noise_at_bounds

    out = torch.tensor([[0.5, 0.02], [0.5, -0.2], [0.5, 0.4]], dtype=torch.float64)  # β near 0, past it, inside
    torch.manual_seed(0)
    assert (noise_at_bounds(out, 0.01, slip_floor=0.0) != out)[:, 1].tolist() == [True, True, False]
    assert (noise_at_bounds(out, 0.01, slip_floor=-1.0) != out)[:, 1].tolist() == [False, False, False]


@pytest.mark.parametrize("floor", [0.5, -1.5, float("nan")])
def test_a_slip_floor_outside_minus_one_to_zero_is_refused(floor):
    with pytest.raises(ValueError, match=r"model.slip_floor must be in \[-1, 0\], got"):
        ContactResponse(hidden=8, context=0, slip_floor=floor)

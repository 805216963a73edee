"""Decoders that must express a direction: a rotated scene must change (or rotate) the predicted Δv.

Issue 11 §1: invariant node/edge features + the global-frame node decoder gave the same Δv for a
rotated scene, so the best such model predicted Δv ≈ 0. These tests fail on any decoder and feature
choice the config accepts that cannot express a direction, and on a node decoder that returns zeros.
"""
import itertools

import pytest
import torch

from pignn.model.api import state_from_scenes
from pignn.model.checkpoint import simulator_from_config
from pignn.model.decoders import DECODERS, NodeDecoder
from pignn.model.simulator import LearnedSimulator, State
from pignn.training.config import FEATURES, validate_config

from tests.conftest import compose

from .conftest import cluster_scene
from .test_simulator import shake_weights

ROT90 = torch.tensor([[0.0, -1.0], [1.0, 0.0]], dtype=torch.float64)  # exact in floating point
SMALL = ["model.hidden=32", "model.heads=4", "model.layers=2", "model.kinematics=frame"]  # the frame decoders
MIN_DV = 1e-2  # m/s: random weights must give a Δv well away from zero
DIFFER = 1e-3  # m/s: "the prediction changed with the orientation"


def rotated(state: State, rot: torch.Tensor) -> State:
    return State(state.pos @ rot.T, state.vel @ rot.T, state.mass, state.radius, state.restitution,
                 state.batch, None)


def scenes_state() -> State:
    return state_from_scenes([cluster_scene(s, n=3 + s) for s in range(3)])


def direction_response(sim: LearnedSimulator) -> tuple[torch.Tensor, torch.Tensor]:
    """(Δv of a scene, Δv of the same scene rotated by 90°), each (N, 2)."""
    state = scenes_state()
    with torch.no_grad():
        return sim(state).dv, sim(rotated(state, ROT90)).dv


def expresses_direction(sim: LearnedSimulator) -> bool:
    """True when a 90° rotation of the scene changes the predicted Δv (a direction-capable decoder)."""
    dv, dv_rot = direction_response(sim)
    return float(dv.abs().max()) > MIN_DV and float((dv_rot - dv).abs().max()) > DIFFER


def random_sim(decoder: str, features: str, graph: str = "contact", seed: int = 0) -> LearnedSimulator:
    cfg = compose(SMALL + [f"model.decoder={decoder}", f"graph.features={features}", f"graph.kind={graph}",
                           "model.prior=false"])
    return shake_weights(simulator_from_config(cfg), seed=seed).eval()


def accepted(decoder: str, features: str) -> bool:
    cfg = compose(["model.kinematics=frame", f"model.decoder={decoder}", f"graph.features={features}", "model.prior=false"])
    try:
        validate_config(cfg)
    except ValueError:
        return False
    return True


@pytest.mark.parametrize("decoder, features", list(itertools.product(DECODERS, FEATURES)))
def test_every_accepted_decoder_can_express_a_direction(decoder, features):
    sim = random_sim(decoder, features)
    if accepted(decoder, features):
        assert expresses_direction(sim), f"decoder={decoder} features={features} is blind to orientation"
    else:  # refused at start-up; and rightly so: it really is blind
        dv, dv_rot = direction_response(sim)
        assert torch.equal(dv, dv_rot)


def test_invariant_node_decoder_is_refused_at_config_time():
    cfg = compose(["model.kinematics=frame", "model.decoder=node", "graph.features=invariant", "model.prior=false"])
    with pytest.raises(ValueError, match="model.decoder"):
        validate_config(cfg)


def test_invariant_node_decoder_is_blind():
    """The combination the old ablation used: exactly the same Δv whatever the orientation."""
    sim = random_sim("node", "invariant")
    dv, dv_rot = direction_response(sim)
    assert float(dv.abs().max()) > MIN_DV
    assert torch.equal(dv, dv_rot) and not expresses_direction(sim)


@pytest.mark.parametrize("name", ["ablation_nodedecoder", "paper_model"])
def test_node_decoder_experiments_can_express_a_direction(name):
    cfg = compose(SMALL + [f"+experiment={name}"])
    validate_config(cfg)
    assert cfg["model"]["decoder"] in ("node", "equivariant")
    assert expresses_direction(shake_weights(simulator_from_config(cfg)).eval())


def test_zero_node_decoder_is_caught(monkeypatch):
    """Mutant check: a NodeDecoder that returns zeros must fail the direction test."""
    sim = random_sim("node", "paper", graph="full")
    assert expresses_direction(sim)

    def zeros(self, h, *args, **kwargs):
        z = torch.zeros(len(h), 2, dtype=torch.float64)
        return z, z.clone(), None

    monkeypatch.setattr(NodeDecoder, "forward", zeros)
    assert not expresses_direction(sim)


# --- the equivariant node decoder (issue 11, §3) ---------------------------------------------
@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("turns", [1, 2, 3])
def test_equivariant_decoder_rotates_exactly_with_the_scene(seed, turns):
    """Quarter turns are exact in floating point, so the invariant features are bit-identical and
    Δv, Δp must rotate to round-off for random weights."""
    sim = random_sim("equivariant", "invariant", seed=seed)
    rot = torch.linalg.matrix_power(ROT90, turns)
    state = scenes_state()
    with torch.no_grad():
        out, out_rot = sim(state), sim(rotated(state, rot))
    assert out.num_edges > 0 and float(out.dv.abs().max()) > MIN_DV
    assert torch.allclose(out_rot.dv, out.dv @ rot.T, atol=1e-9, rtol=0)
    assert torch.allclose(out_rot.pos_raw, out.pos_raw @ rot.T, atol=1e-9, rtol=0)


def test_equivariant_decoder_follows_any_rotation_and_shift():
    sim = random_sim("equivariant", "invariant")
    c, s = torch.cos(torch.tensor(1.234, dtype=torch.float64)), torch.sin(torch.tensor(1.234, dtype=torch.float64))
    rot = torch.stack([torch.stack([c, -s]), torch.stack([s, c])])
    shift = torch.tensor([7.0, -3.0], dtype=torch.float64)
    state = scenes_state()
    moved = State(state.pos @ rot.T + shift, state.vel @ rot.T, state.mass, state.radius,
                  state.restitution, state.batch, None)
    with torch.no_grad():
        out, out2 = sim(state), sim(moved)
    assert torch.allclose(out2.dv, out.dv @ rot.T, atol=1e-5)  # float32 network: 1e-5, not 1e-9
    assert torch.allclose(out2.pos, out.pos @ rot.T + shift, atol=1e-5)


def test_equivariant_decoder_does_not_conserve_momentum_by_construction():
    """Its coefficients are per node, not per pair: Σ m Δv ≠ 0 for random weights (unlike impulse)."""
    state = scenes_state()
    for decoder, exact in (("equivariant", False), ("impulse", True)):
        with torch.no_grad():
            out = random_sim(decoder, "invariant")(state)
        dp = torch.zeros(3, 2, dtype=torch.float64).index_add_(0, state.batch, state.mass[:, None] * out.dv)
        assert (float(dp.abs().max()) < 1e-9) == exact, decoder


def test_equivariant_decoder_is_in_the_config_choices():
    cfg = compose(["model.kinematics=frame", "model.decoder=equivariant", "model.prior=false"])
    validate_config(cfg)
    with pytest.raises(ValueError, match="model.prior"):
        validate_config(compose(["model.kinematics=frame", "model.decoder=equivariant", "model.prior=true"]))


# --- model.impulse_scale=pair: coefficients in units of each pair's own |dv| (issue 11, §3) -------
@pytest.mark.parametrize("decoder", ["impulse", "equivariant"])
def test_pair_scale_multiplies_the_coefficients_by_each_pairs_speed(decoder, monkeypatch):
    """With the same weights, pair scale = global scale × |dv| / s, pair by pair: a decoder that
    ignored the option (or used one speed for all pairs) fails."""
    import pignn.model.decoders as decoders

    cfg = compose(SMALL + [f"model.decoder={decoder}", "model.prior=false"])
    sim = shake_weights(simulator_from_config(cfg)).eval()
    state = scenes_state()
    seen = {}
    real_frame = decoders.pair_speed_scale

    def spy(frame, vel_scale):
        seen["speed"], seen["s"] = frame.speed, vel_scale
        return real_frame(frame, vel_scale)

    monkeypatch.setattr(decoders, "pair_speed_scale", spy)
    with torch.no_grad():
        base = sim(state).dv
        sim.decoder.pair_scale = True
        paired = sim(state).dv
    assert "speed" in seen and float(seen["speed"].max() / seen["speed"].min()) > 1.5  # speeds differ
    assert float(base.abs().max()) > MIN_DV and not torch.allclose(paired, base, atol=1e-6)
    if decoder == "impulse":  # the units changed, not the structure: momentum stays exact
        dp = torch.zeros(3, 2, dtype=torch.float64).index_add_(0, state.batch, state.mass[:, None] * paired)
        assert float(dp.abs().max()) < 1e-9  # still exact by construction


def test_pair_scale_impulse_is_speed_times_the_learned_coefficients():
    """J = m_r |dv| (a n + b tan) for every pair, to round-off."""
    from pignn.graphs.features import pair_frame

    dec = DECODERS["impulse"](8, scale="pair")
    torch.manual_seed(0)
    n_nodes, pairs = 4, torch.tensor([[0, 1, 2], [1, 2, 3]])
    pos = torch.tensor([[0.0, 0.0], [1.1, 0.2], [2.0, 1.5], [3.5, 1.0]], dtype=torch.float64)
    vel = torch.tensor([[1.0, 0.0], [-0.5, 0.3], [0.1, -2.0], [-3.0, 0.0]], dtype=torch.float64)
    radius = torch.full((n_nodes,), 0.5, dtype=torch.float64)
    frame = pair_frame(pos, vel, radius, pairs[0], pairs[1], 0.1)
    h, e = torch.randn(n_nodes, 8), torch.randn(2 * pairs.shape[1], 8)
    inv_mass = torch.tensor([1.0, 0.5, 2.0, 0.25], dtype=torch.float64)
    s = torch.tensor(1.7, dtype=torch.float64)
    _, _, impulse = dec(h, e, pairs, frame, inv_mass, s, 0.1)
    coef = dec.coefficients(h, e, pairs, frame)
    m_r = 1.0 / (inv_mass[pairs[0]] + inv_mass[pairs[1]])
    expected = (m_r * frame.speed)[:, None] * (coef[:, :1] * frame.n + coef[:, 1:2] * frame.tan)
    assert torch.allclose(impulse, expected, atol=1e-12, rtol=0)
    assert not torch.allclose(impulse, (m_r * s)[:, None] * (coef[:, :1] * frame.n + coef[:, 1:2] * frame.tan))


def test_pair_scale_needs_a_pair_frame_decoder():
    cfg = compose(["model.kinematics=frame", "model.decoder=node", "graph.features=paper", "model.prior=false", "model.impulse_scale=pair"])
    with pytest.raises(ValueError, match=r"model\.impulse_scale.*=pair needs a pair-frame decoder"):
        validate_config(cfg)
    with pytest.raises(ValueError, match="impulse_scale"):
        DECODERS["node"](8, scale="pair")


# --- model.impulse_form=polar: u' = e^ℓ |u| unit(u + s (a n + b tan)), J = m_r (u' − u) (issue 11) -------
def contact_pairs():
    """Three body pairs, each placed exactly at contact (t* = 0), with masses and velocities."""
    from pignn.graphs.features import pair_frame

    pos = torch.tensor([[0.0, 0.0], [0.9, 0.3], [5.0, 5.0], [5.4, 4.3], [-3.0, 2.0], [-2.2, 2.0]],
                       dtype=torch.float64)
    radius = torch.tensor([0.5, 0.45, 0.4, 0.41, 0.3, 0.5], dtype=torch.float64)
    vel = torch.tensor([[1.5, 0.2], [-0.7, 0.4], [0.3, -0.9], [-0.2, 1.1], [2.0, 1.0], [-1.0, -0.5]],
                       dtype=torch.float64)
    pairs = torch.tensor([[0, 2, 4], [1, 3, 5]])
    for a, b in pairs.T.tolist():  # place each pair exactly at contact along its centre line
        d = pos[b] - pos[a]
        pos[b] = pos[a] + d / d.norm() * (radius[a] + radius[b])
    inv_mass = torch.tensor([1.0, 0.4, 2.0, 1.0, 0.25, 0.8], dtype=torch.float64)
    return pos, vel, radius, pairs, inv_mass, pair_frame(pos, vel, radius, pairs[0], pairs[1], 0.1)


def polar_impulse(a, b, log_ratio, frame, inv_i, inv_j):
    zero = torch.zeros_like(a)
    out = torch.stack([a, b, zero, zero, log_ratio], 1)
    return DECODERS["impulse"]._polar_impulse(out, frame, frame.speed, inv_i, inv_j)


def test_polar_form_reproduces_eq4():
    """The elastic and an inelastic eq. 4 impulse are expressible: (a, b) aim u at its eq. 4 value and
    ℓ is the log of its speed ratio; the form then gives eq. 4 to round-off."""
    from pignn.physics.contact_kernel import pair_impulse

    pos, vel, radius, pairs, inv_mass, frame = contact_pairs()
    i, j = pairs
    m_r = 1.0 / (inv_mass[i] + inv_mass[j])
    u = vel[j] - vel[i]
    for e in (1.0, 0.6):
        want = pair_impulse(pos[j] - pos[i], u, m_r, torch.full_like(m_r, e))
        a = (want * frame.n).sum(1) / (m_r * frame.speed)
        b = (want * frame.tan).sum(1) / (m_r * frame.speed)
        ratio = (u + want / m_r[:, None]).norm(dim=1) / u.norm(dim=1)
        got = polar_impulse(a, b, ratio.log(), frame, inv_mass[i], inv_mass[j])
        assert torch.allclose(got, want, atol=1e-12, rtol=0), e
        assert (e == 1.0) == bool(torch.allclose(ratio, torch.ones_like(ratio), atol=1e-12))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_polar_form_at_ratio_one_keeps_the_energy_whatever_the_direction(seed):
    """ℓ = 0: the kinetic energy of every pair is unchanged to round-off for any aim outside the core
    (|aim| ≥ κ|u|); ℓ ≠ 0 changes it."""
    from pignn.model.decoders import POLAR_CORE

    _, vel, _, pairs, inv_mass, frame = contact_pairs()
    i, j = pairs
    gen = torch.Generator().manual_seed(seed)
    a, b = torch.rand(2, 3, generator=gen, dtype=torch.float64) * 4.0 - 2.0
    u = vel[j] - vel[i]
    aim = u + frame.speed[:, None] * (a[:, None] * frame.n + b[:, None] * frame.tan)
    outside = aim.norm(dim=1) >= POLAR_CORE * u.norm(dim=1)
    a, b = torch.where(outside, a, 2 * a), torch.where(outside, b, 2 * b)  # push the rest out of the core
    aim = u + frame.speed[:, None] * (a[:, None] * frame.n + b[:, None] * frame.tan)
    assert bool((aim.norm(dim=1) >= POLAR_CORE * u.norm(dim=1)).all())

    def energy_change(log_ratio):
        J = polar_impulse(a, b, torch.full_like(a, log_ratio), frame, inv_mass[i], inv_mass[j])
        vi, vj = vel[i] - J * inv_mass[i][:, None], vel[j] + J * inv_mass[j][:, None]
        before = (vel[i] ** 2).sum(1) / inv_mass[i] + (vel[j] ** 2).sum(1) / inv_mass[j]
        after = (vi ** 2).sum(1) / inv_mass[i] + (vj ** 2).sum(1) / inv_mass[j]
        return (after - before).abs() / before, J

    change, J = energy_change(0.0)
    assert float(J.abs().min()) > 1e-3 and float(change.max()) < 1e-13
    assert float(energy_change(0.05)[0].min()) > 1e-3


def test_polar_form_is_continuous_through_a_head_on_aim():
    """Inside the core the map is linear in aim: a head-on contact's u' goes from +u to −u smoothly
    as a goes from 0 to 2 (u = dv = (−2, 0), n = (1, 0), s = |u|), through 0 at a = 1 (no jump, so the
    gradient never vanishes); at a = 2 it is the elastic bounce."""
    from pignn.graphs.features import pair_frame

    pos = torch.tensor([[0.0, 0.0], [1.0, 0.0]], dtype=torch.float64)
    vel = torch.tensor([[1.0, 0.0], [-1.0, 0.0]], dtype=torch.float64)
    frame = pair_frame(pos, vel, torch.full((2,), 0.5, dtype=torch.float64), torch.tensor([0]),
                       torch.tensor([1]), 0.1)
    a = torch.linspace(0.0, 2.0, 201, dtype=torch.float64)
    one = torch.ones_like(a)
    J = DECODERS["impulse"]._polar_impulse(torch.stack([a, 0 * a, 0 * a, 0 * a, 0 * a], 1),
                                           _repeat(frame, len(a)), _repeat(frame, len(a)).speed, one, one)
    jn = J[:, 0]
    assert float(jn[0]) == 0.0 and jn[-1].item() == pytest.approx(2.0, abs=1e-12)  # m_r (u' − u) = ½ (2 + 2)
    assert float(jn.diff().abs().max()) < 0.05  # 201 steps: no jump anywhere


def _repeat(frame, k):
    from dataclasses import fields, replace

    return replace(frame, **{f.name: getattr(frame, f.name).repeat(k, *[1] * (getattr(frame, f.name).dim() - 1))
                             for f in fields(frame)})


def test_polar_form_is_zero_at_zero_outputs():
    _, _, _, pairs, inv_mass, frame = contact_pairs()
    zero = torch.zeros(3, dtype=torch.float64)
    assert float(polar_impulse(zero, zero, zero, frame, inv_mass[pairs[0]], inv_mass[pairs[1]]).abs().max()) < 1e-15


def test_polar_form_bounces_a_body_off_its_wall_ghost():
    """A wall pair (ghost: mirrored, 1/m = 0) uses u = dv/2, the body's own approach: aimed back along n
    at ℓ = 0, the body bounces elastically, v = (vx, vy) → (−vx, vy) (with u = dv it would leave at 3 vx)."""
    from pignn.graphs.features import pair_frame

    wall, r, v = 2.0, 0.5, torch.tensor([1.3, -0.4], dtype=torch.float64)
    pos = torch.tensor([[wall - r, 0.0], [wall + r, 0.0]], dtype=torch.float64)
    vel = torch.stack([v, v * torch.tensor([-1.0, 1.0], dtype=torch.float64)])
    pairs, inv_mass = torch.tensor([[0], [1]]), torch.tensor([0.7, 0.0], dtype=torch.float64)
    frame = pair_frame(pos, vel, torch.full((2,), r, dtype=torch.float64), pairs[0], pairs[1], 0.1)
    for a in (1.5, 3.0):  # any aim back along n, outside the core: ℓ = 0 gives the length |u| = vx
        J = polar_impulse(torch.tensor([a], dtype=torch.float64), torch.zeros(1, dtype=torch.float64),
                          torch.zeros(1, dtype=torch.float64), frame, inv_mass[:1], inv_mass[1:])
        assert torch.allclose(v - J[0] * inv_mass[0], torch.tensor([-1.3, -0.4], dtype=torch.float64), atol=1e-12)


def test_polar_form_is_refused_with_the_prior_or_another_decoder():
    for overrides in (["model.impulse_form=polar", "model.kinematics=frame", "model.prior=true"],
                      ["model.impulse_form=polar", "model.kinematics=frame", "model.decoder=equivariant"]):
        with pytest.raises(ValueError,
                           match=r"model\.impulse_form.*needs model\.decoder=impulse and model\.prior=false"):
            validate_config(compose(overrides))
    validate_config(compose(["model.impulse_form=polar", "model.kinematics=frame"]))
    with pytest.raises(ValueError, match=r"model\.impulse_form.*with model\.kinematics=events"):
        validate_config(compose(["model.impulse_form=polar"]))  # the event model has units of its own

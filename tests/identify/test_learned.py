"""method=learned (the default): the shipped checkpoint end to end through the CLI and the API, the
output format, determinism, a head-on collision's mass ratio, refine=K (side by side, and its gate), and
+experiment=identify."""
import importlib
import json
import math

import numpy as np
import pytest
import torch

from pignn.identify import Observation, identify
from pignn.identify.events import run_logged
from pignn.identify.config import load as load_config
from pignn.identify.fit import (_lockstep, _Problem, _Run, _solver_residuals, backward_contacts, refine, refine_many,
                                screened_restarts)
from pignn.identify.learned import (PRETRAINED, explains_window, learned_estimates, learned_thetas,
                                    load_identifier)
from pignn.identify.solver_model import pack
from pignn.identify.starts import noise_level
from pignn.identify.suite import draw_case, observe
from tests.conftest import compose

cli = importlib.import_module("pignn.identify.__main__")
HEAD_ON_RATIO_TOL = 0.10  # the learned guess (no refine) on a noise-free head-on hit: |log ratio error| ≤ this


def window(pos, vel, masses, radii, e, frames=10):
    p, _, _ = run_logged(np.array(pos, float), np.array(vel, float), np.array(masses, float),
                         np.array(radii, float), e, None, 0.1, frames)
    return {"radii": list(radii), "observed": p.tolist()}


# 0 and 1 collide head on near frame 5; 2 flies off on its own
TINY = window([[0, 0], [2.5, 0], [0, 4]], [[1, 0], [-1, 0], [0.3, 1]], [1.0, 2.5, 2.0], [0.5, 0.4, 0.3], 0.8)


def test_cli_and_api_give_the_same_estimate_in_the_format(tmp_path, capsys):
    src, out = tmp_path / "o.jsonl", tmp_path / "f.jsonl"
    src.write_text(json.dumps(TINY) + "\n" + json.dumps(TINY) + "\n")
    assert cli.main([f"observed={src}", f"out={out}", "steps=7"]) == 0
    rows = [json.loads(line) for line in out.read_text().splitlines()]
    api = identify(TINY, steps=7).to_dict()
    # the network runs in float32: a window's place in the batch moves its outputs by round-off only
    assert len(rows) == 2 and same_estimate(rows[0], rows[1]) and same_estimate(rows[0], api)
    assert np.array(api["positions"]).shape == (8, 3, 2) and np.array(api["velocities"]).shape == (8, 3, 2)
    assert api["identified"] == [True, True, False] and api["masses"][2] is None
    assert api["group"][0] == api["group"][1] != api["group"][2]
    assert 0.05 <= api["restitution"] <= 1.0 and api["mass_log_std"][2] is None
    # frame 0 of the forecast is the estimated state at the last observed frame
    assert np.abs(np.array(api["positions"][0]) - np.array(TINY["observed"][-1])).max() < 0.01


def same_estimate(a: dict, b: dict, tol: float = 1e-5) -> bool:
    return (a["group"] == b["group"] and a["identified"] == b["identified"]
            and [m is None for m in a["masses"]] == [m is None for m in b["masses"]]
            and np.allclose([m or 0 for m in a["masses"]], [m or 0 for m in b["masses"]], rtol=tol)
            and math.isclose(a["restitution"], b["restitution"], rel_tol=tol)
            and np.allclose(a["positions"], b["positions"], atol=tol)
            and np.allclose(a["velocities"], b["velocities"], atol=tol))


def test_a_window_with_no_contact_has_no_e_and_no_masses():
    est = identify(window([[0, 0], [3, 0]], [[0.5, 0.2], [0.5, -0.2]], [1, 1], [0.5, 0.5], 0.9, frames=6), steps=3)
    assert est.restitution is None and not est.identified.any() and np.isnan(est.masses).all()
    assert est.to_dict()["restitution"] is None and est.to_dict()["masses"] == [None, None]


def test_the_same_window_gives_the_same_estimate_and_a_batch_matches_one_by_one():
    a, b = identify(TINY, steps=5), identify(TINY, steps=5)
    assert a.to_dict() == b.to_dict()
    case = draw_case(3, 10, 5, np.random.default_rng(5))
    other = observe(case, 0.01, 5, 0)
    batch = identify([Observation.from_dict(TINY), other], steps=5)
    assert np.allclose(batch[0].positions, a.positions, atol=1e-5)
    assert np.allclose(batch[1].positions, identify(other, steps=5).positions, atol=1e-5)


def test_noise_free_head_on_collision_gives_the_mass_ratio():
    obs = Observation.from_dict(window([[0, 0], [2.6, 0]], [[1.2, 0], [-0.8, 0]], [1.0, 3.0], [0.5, 0.5], 0.9))
    est = identify(obs, steps=10)
    ratio = est.masses[1] / est.masses[0]
    assert abs(math.log(ratio / 3.0)) <= HEAD_ON_RATIO_TOL, ratio
    assert abs(est.restitution - 0.9) <= 0.1, est.restitution


def test_refine_lowers_the_cost_from_the_learned_guess():
    case = draw_case(3, 10, 5, np.random.default_rng(7))
    obs = observe(case, 0.01, 7, 0)
    (theta, _, _), = learned_thetas(load_identifier(), [obs])
    start, cost, _ = backward_contacts(obs, theta)
    refined = refine(obs, start, 3)
    assert refined.cost < cost
    assert identify(obs, steps=5, refine=3).to_dict() != identify(obs, steps=5).to_dict()


def test_bad_checkpoint_raises_in_the_api(tmp_path):
    with pytest.raises(ValueError, match="no such file"):
        identify(TINY, checkpoint=tmp_path / "none.ckpt")
    with pytest.raises(ValueError, match="method=learned"):
        identify(TINY, method="fit", refine=2)
    with pytest.raises(ValueError, match="refine"):
        identify(TINY, refine=-1)
    with pytest.raises(ValueError, match="rotations must be a positive integer, got 0"):
        identify(TINY, rotations=0)
    with pytest.raises(ValueError, match="method=learned"):
        identify(TINY, method="fit", rotations=4)


def test_the_shipped_checkpoint_is_small():
    assert PRETRAINED.stat().st_size < 5 * 2**20


def tiny_identify(tmp_path, *overrides, experiment="identify"):
    return compose([f"+experiment={experiment}", "identify.n_train=24", "identify.n_val=8", "identify.workers=1",
                    "identify.hidden=16", "identify.layers=1", "identify.batch_size=8", "trainer.max_epochs=1",
                    "trainer.enable_progress_bar=false", "trainer.accelerator=cpu", f"data.root={tmp_path / 'data'}",
                    *overrides])


def test_experiment_identify_trains_and_writes_a_loadable_checkpoint(tmp_path):
    from pignn.identify.training import train_identify

    cfg = tiny_identify(tmp_path)
    assert cfg["task"] == "identify"
    metrics = train_identify(cfg, tmp_path / "run")
    assert (tmp_path / "run" / "checkpoints" / "last.ckpt").is_file()
    assert json.loads((tmp_path / "run" / "metrics.json").read_text())["epochs"] == 1
    assert math.isfinite(metrics["loss_total"]) and 0 <= metrics["mass_within_5pct"] <= 1
    net = load_identifier(tmp_path / "run" / "checkpoints" / "last.ckpt")
    est = identify(TINY, steps=3, checkpoint=tmp_path / "run" / "checkpoints" / "last.ckpt")
    assert sum(p.numel() for p in net.parameters()) < 50_000 and est.positions.shape == (4, 3, 2)


def test_a_second_pass_trains_on_the_first_passes_estimate_and_ships_with_it(tmp_path):
    from pignn.identify.learned import run_passes
    from pignn.identify.solver_model import unpack
    from pignn.identify.training import train_identify

    first = tmp_path / "one" / "checkpoints" / "last.ckpt"
    train_identify(tiny_identify(tmp_path), tmp_path / "one")
    with pytest.raises(ValueError, match="config: identify.first_passes must name"):
        train_identify(tiny_identify(tmp_path, experiment="identify_pass2"), tmp_path / "bad")
    with pytest.raises(ValueError, match="config: identify.first_passes must be an identify checkpoint of"):
        train_identify(tiny_identify(tmp_path, f"identify.first_passes={first}"), tmp_path / "bad")
    metrics = train_identify(tiny_identify(tmp_path, f"identify.first_passes={first}", experiment="identify_pass2"),
                             tmp_path / "two")
    passes = load_identifier(tmp_path / "two" / "checkpoints" / "last.ckpt")
    assert metrics["passes"] == 2 and len(passes) == 2
    one = load_identifier(first)[0]
    assert all(torch.equal(a, b) for a, b in zip(one.state_dict().values(), passes[0].state_dict().values()))
    # the second pass reads the features rebuilt around the first pass's estimate
    obs = Observation.from_dict(TINY)
    _, ((theta, _, _),) = run_passes(passes[:1], [obs])
    (feat,), _ = run_passes(passes, [obs])
    pos, vel, log_m, e = unpack(theta, obs.n)
    assert np.allclose(feat.base_pos, pos) and np.allclose(feat.base_vel, vel) and feat.base_e == pytest.approx(e)
    est = identify(TINY, steps=3, checkpoint=tmp_path / "two" / "checkpoints" / "last.ckpt")
    assert est.positions.shape == (4, 3, 2)


def test_training_windows_do_not_depend_on_the_worker_count():
    from pignn.identify.dataset import make_split

    cfg = {**compose(["+experiment=identify"])["identify"], "workers": 1}
    one, two = make_split(cfg, "val", 4), make_split({**cfg, "workers": 2}, "val", 4)
    for a, b in zip(one, two):
        assert all(np.array_equal(a[k], b[k]) for k in ("node_vec", "edge_scalar", "y_state", "y_log_m"))


def test_pignn_evaluate_scores_the_observed_suite_when_asked(tmp_path):
    from pignn.benches.evaluate import observed_suite
    from pignn.evaluate import observed_options

    cfg = compose_evaluate()
    assert observed_options(cfg) is None  # the default run is unchanged
    options = observed_options({**cfg, "observed": True, "observed_methods": ["naive", "learned"], "observed_scenes": 1})
    metrics, text = observed_suite(options, tmp_path)
    assert (tmp_path / "observed.md").read_text().strip() == text.strip()
    assert 0 <= metrics["observed/learned/sigma0.01/accuracy"] <= 1 and "learned (GNN" in text
    with pytest.raises(ValueError, match="observed_methods"):
        observed_options({**cfg, "observed": True, "observed_methods": ["magic"]})


def compose_evaluate():
    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir
    from omegaconf import OmegaConf

    from tests.conftest import CONF

    with initialize_config_dir(config_dir=str(CONF), version_base=None):
        return OmegaConf.to_container(hydra_compose("evaluate"), resolve=True)


@pytest.mark.parametrize("override, key", [("identify.n_train=0", "identify.n_train"),
                                           ("identify.window=[5,40]", "identify.window"),
                                           ("identify.restitution=[0.0,1.0]", "identify.restitution"),
                                           ("identify.n_bodies=[1]", "identify.n_bodies"),
                                           ("identify.loss.velocity_unit=0", "identify.loss.velocity_unit"),
                                           ("identify.loss.mass_unit=-0.01", "identify.loss.mass_unit")])
def test_a_bad_identify_setting_is_refused_at_start_up(tmp_path, override, key):
    from pignn.identify.training import train_identify

    with pytest.raises(ValueError, match=f"config: {key} "):
        train_identify(compose(["+experiment=identify", override]), tmp_path)


def test_refining_windows_side_by_side_matches_one_at_a_time_and_keeps_the_damping_order():
    cases = [draw_case(n, h, 5, np.random.default_rng(20 + n)) for n, h in ((2, 10), (3, 6), (5, 10))]
    observations = [observe(case, 0.01, 20, k) for k, case in enumerate(cases)]  # two window lengths
    starts = [backward_contacts(obs, theta)[0] for obs, (theta, _, _) in
              zip(observations, learned_thetas(load_identifier(), observations))]
    together = refine_many(observations, starts, 3)
    for obs, start, result in zip(observations, starts, together):
        alone = refine(obs, start, 3)
        assert np.allclose(result.theta, alone.theta, rtol=0, atol=1e-9)
        assert math.isclose(result.cost, alone.cost, rel_tol=1e-9) and result.contacts == alone.contacts
        # every damping level in one round picks the step one level after another would
        runs = [_Run.start(_Problem(obs), start)]
        _lockstep(runs, 3, 0.0, _solver_residuals, per_round=1)
        assert np.allclose(runs[0].theta, result.theta, rtol=0, atol=1e-9)


def test_refine_keeps_the_learned_guess_where_the_refined_one_does_not_explain_the_window():
    obs = observe(draw_case(3, 10, 5, np.random.default_rng(7)), 0.01, 7, 0)
    learned = identify(obs, steps=5).to_dict()
    refined = identify(obs, steps=5, refine=3).to_dict()
    assert refined != learned  # refined to the noise: kept
    never = load_config("refine", gate=0.0)  # no cost passes a zero gate
    assert learned_estimates([obs], 5, refine_iterations=3, refine_cfg=never)[0].to_dict() == learned


def test_restarts_are_refined_where_the_refined_guess_stays_above_the_noise():
    obs = observe(draw_case(5, 10, 5, np.random.default_rng(11)), 0.01, 11, 0)
    (theta, _, _), = learned_thetas(load_identifier(), [obs])
    start = backward_contacts(obs, theta)[0]
    one, = refine_many([obs], [start], 2)
    restarts, = screened_restarts([obs], [one.theta], screen=16, starts=3, seed=0)
    assert len(restarts) == 3 and not any(np.array_equal(r, one.theta) for r in restarts)
    # retry 0: every window retries; the kept result is the lowest cost of the learned guess and the restarts
    always = load_config("refine", retry=0.0, gate=1e9, screen=16, starts=3)
    best = min([one.cost] + [r.cost for r in refine_many([obs] * 3, restarts, 2)])
    est = learned_estimates([obs], 5, refine_iterations=2, refine_cfg=always)[0]
    assert math.isclose(backward_contacts(obs, est_theta(est, obs))[1], best, rel_tol=1e-6)


def est_theta(est, obs):
    """θ back from an estimate: its state at frame H, log masses (gauged: the cost is scale-free), e."""
    return pack(est.positions[0], est.velocities[0], np.log(np.where(est.identified, est.masses, obs.radii**2)),
                est.restitution)


def test_a_window_is_explained_to_its_noise_by_a_cost_near_its_expected_value():
    obs = observe(draw_case(2, 10, 5, np.random.default_rng(3)), 0.01, 3, 0)
    expected = obs.observed.size * noise_level(obs) ** 2  # E Σ r² at the true θ
    assert explains_window(obs, expected, 3.0, 1e-3) and not explains_window(obs, 10 * expected, 3.0, 1e-3)
    quiet = observe(draw_case(2, 10, 5, np.random.default_rng(3)), 0.0, 3, 0)
    assert explains_window(quiet, quiet.observed.size * 1e-6, 3.0, 1e-3)
    assert not explains_window(quiet, 10 * quiet.observed.size * 1e-6, 3.0, 1e-3)


@pytest.mark.parametrize("setting, words", [({"gate": -1.0}, "refine.gate must be a number >= 0, got -1.0"),
                                            ({"starts": 1.5}, "refine.starts must be a non-negative integer"),
                                            ({"budget": 3}, "unknown refine setting 'budget'")])
def test_a_bad_refine_setting_is_refused_by_name(setting, words):
    with pytest.raises(ValueError, match=words.replace(".", r"\.")):
        load_config("refine", **setting)


@pytest.mark.parametrize("setting, words", [({"rotations": 0}, "learned.rotations must be a positive integer, got 0"),
                                            ({"rotations": 2.0}, "learned.rotations must be a positive integer")])
def test_a_bad_learned_setting_is_refused_by_name(setting, words):
    with pytest.raises(ValueError, match=words.replace(".", r"\.")):
        load_config("learned", **setting)


def turned(obs: Observation, angle: float) -> Observation:
    """The same free-space window seen turned by ``angle`` about the origin."""
    c, s = math.cos(angle), math.sin(angle)
    return Observation.from_dict({"radii": obs.radii.tolist(), "noise": obs.noise,
                                  "observed": (obs.observed @ np.array([[c, s], [-s, c]])).tolist()})


def test_the_averaged_look_turns_with_the_window_and_a_single_look_does_not():
    """With R looks the learned guess is equivariant to a turn by 2π/R: the state at frame H turns with
    the window, masses and e stay (to the network's float32 round-off). One look is only as
    equivariant as training made it."""
    obs = observe(draw_case(3, 10, 5, np.random.default_rng(11)), 0.005, 11, 0)
    rotations, angle = 8, 2 * math.pi / 8
    turn = np.array([[math.cos(angle), -math.sin(angle)], [math.sin(angle), math.cos(angle)]])
    net = load_identifier()
    gaps = {}
    for r in (1, rotations):
        (a, _, _), (b, _, _) = learned_thetas(net, [obs, turned(obs, angle)], rotations=r)
        n = obs.n
        pa, va, pb, vb = (x[: 4 * n].reshape(2, n, 2)[k] for x in (a, b) for k in (0, 1))
        gaps[r] = max(np.abs(pa @ turn.T - pb).max(), np.abs(va @ turn.T - vb).max(), np.abs(a[4 * n:] - b[4 * n:]).max())
    assert gaps[rotations] < 1e-5, gaps
    assert gaps[1] > 10 * gaps[rotations], gaps

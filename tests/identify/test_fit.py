"""method=fit on noise-free windows: the true e, mass ratios and forecast come back; bodies that
touched nothing get no mass, a window with no contact no e; the same seed gives the same fit."""
import math

import numpy as np
import pytest

from pignn.identify import Observation, identify
from pignn.identify.config import load
from pignn.identify.events import run_logged
from pignn.identify.suite import observe, observed_suite

STEPS = 20


@pytest.fixture(scope="module")
def cases():
    return observed_suite(load("suite", n_bodies=[2, 3], scenes_per_count=1), seed=11)


@pytest.mark.parametrize("k", [0, 1])
def test_noise_free_fit_recovers_e_mass_ratios_and_forecast(cases, k):
    case = cases[k]
    est = identify(observe(case, 0.0, 11, k), steps=STEPS, method="fit")
    truth = case.scene
    assert est.identified.all() and len(set(est.group.tolist())) == 1
    assert abs(est.restitution - truth.restitution) < 1e-6
    ratio, true_ratio = est.masses / est.masses[0], truth.masses / truth.masses[0]
    assert np.abs(np.log(ratio / true_ratio)).max() < 1e-6
    h = case.window
    assert np.abs(est.positions - case.truth.positions[h:h + STEPS + 1]).max() < 1e-6
    assert np.abs(est.velocities[0] - case.truth.velocities[h]).max() < 1e-6
    # the group's gauge: geometric mean of m / r² is 1 kg/m²
    assert math.isclose(np.exp(np.mean(np.log(est.masses / truth.radii**2))), 1.0, rel_tol=1e-12)
    assert est.restitution_std < 1e-6 and np.nanmax(est.mass_log_std) < 1e-6


def window_of(pos, vel, masses, radii, e, frames=8):
    p, _, _ = run_logged(np.array(pos, float), np.array(vel, float), np.array(masses, float),
                         np.array(radii, float), e, None, 0.1, frames)
    return Observation(radii, p.tolist())


def test_a_body_that_touched_nothing_has_no_mass_and_its_own_group():
    # 0 and 1 collide head on; 2 flies apart from both
    obs = window_of([[0, 0], [1.5, 0], [0, 4]], [[1, 0], [-1, 0], [0, 1]], [1.0, 3.0, 2.0], [0.5, 0.4, 0.3], 0.7)
    est = identify(obs, steps=5, method="fit")
    assert est.identified.tolist() == [True, True, False]
    assert est.group[0] == est.group[1] != est.group[2]
    assert np.isnan(est.masses[2]) and est.to_dict()["masses"][2] is None
    assert math.isclose(est.masses[1] / est.masses[0], 3.0, rel_tol=1e-6)
    assert math.isclose(est.restitution, 0.7, rel_tol=1e-6)
    assert est.positions.shape == (6, 3, 2)


def test_no_contact_gives_no_e_and_no_masses_but_still_a_forecast():
    obs = window_of([[0, 0], [3, 0]], [[0.5, 0.2], [0.5, -0.2]], [1, 1], [0.5, 0.5], 0.9, frames=5)
    est = identify(obs, steps=3, method="fit")
    assert est.restitution is None and not est.identified.any() and np.isnan(est.masses).all()
    assert est.to_dict()["restitution"] is None
    # free flight: the forecast is the straight line the window shows
    assert np.abs(est.positions[-1] - (obs.observed[-1] + np.array([[0.5, 0.2], [0.5, -0.2]]) * 0.3)).max() < 1e-9


def test_the_same_seed_gives_the_same_fit(cases):
    obs = observe(cases[1], 0.01, 11, 1)
    a, b = identify(obs, steps=5, method="fit"), identify(obs, steps=5, method="fit")
    assert a.to_dict() == b.to_dict()


def test_cli_writes_one_estimate_a_line(tmp_path, capsys):
    import importlib
    import json

    cli = importlib.import_module("pignn.identify.__main__")
    touching = window_of([[0, 0], [1.5, 0]], [[1, 0], [-1, 0]], [1.0, 2.0], [0.5, 0.4], 0.8)
    apart = window_of([[0, 0], [3, 0]], [[0.5, 0.2], [0.5, -0.2]], [1, 1], [0.5, 0.5], 0.9, frames=5)
    src, out = tmp_path / "o.jsonl", tmp_path / "f.jsonl"
    src.write_text("".join(json.dumps(o.to_dict()) + "\n" for o in (touching, apart)))
    assert cli.main([f"observed={src}", f"out={out}", "steps=7", "method=fit", "starts=2"]) == 0
    assert capsys.readouterr().out.startswith("pignn.identify: 2 scenes, ")
    first, second = (json.loads(line) for line in out.read_text().splitlines())
    assert set(first) == {"masses", "restitution", "group", "identified", "positions", "velocities",
                          "mass_log_std", "restitution_std"}
    assert math.isclose(first["masses"][1] / first["masses"][0], 2.0, rel_tol=1e-6)
    assert np.array(first["positions"]).shape == (8, 2, 2)
    assert second["restitution"] is None and second["masses"] == [None, None]


def test_a_wall_contact_in_a_box_is_fitted_too():
    # 0 hits 1 head on, 1 bounces off the xmax wall and meets 0 again: e shows in all three
    pos, vel = np.array([[0.0, 0.0], [1.2, 0.05]]), np.array([[2.0, 0.0], [0.0, 0.0]])
    box = (-3.0, -3.0, 2.4, 3.0)
    p, _, contacts = run_logged(pos, vel, np.array([1.0, 0.6]), np.array([0.5, 0.4]), 0.85, box, 0.1, 10)
    assert [c.partner for c in contacts] == [1, -3, 0]  # a pair, the xmax wall, the pair again
    est = identify(Observation([0.5, 0.4], p.tolist(), box=list(box)), steps=5, method="fit")
    assert math.isclose(est.restitution, 0.85, rel_tol=1e-6)
    assert math.isclose(est.masses[1] / est.masses[0], 0.6, rel_tol=1e-6)

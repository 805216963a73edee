"""The observed suite: seeded bit for bit, every disk collides in the window, the truth is the exact
engine, the noise has the σ asked for; the scores and baselines behave as their definitions say."""
import math

import numpy as np
import pytest

from pignn.identify import baselines
from pignn.identify.config import load
from pignn.identify.estimate import Estimate
from pignn.identify.evaluate import evaluate, markdown
from pignn.identify.suite import MASS, RADIUS, RESTITUTION, observe, observed_suite
from pignn.identify.score import score, summarise
from pignn.physics import simulate

CFG = load("suite", scenes_per_count=3)


@pytest.fixture(scope="module")
def cases():
    return observed_suite(CFG, seed=21)


def test_same_seed_same_suite_bit_for_bit(cases):
    again, other = observed_suite(CFG, seed=21), observed_suite(CFG, seed=22)
    assert all(np.array_equal(a.truth.positions, b.truth.positions) for a, b in zip(cases, again))
    assert not np.array_equal(cases[0].scene.positions, other[0].scene.positions)


def test_every_disk_collides_inside_the_window_and_ranges_hold(cases):
    assert [c.scene.n for c in cases] == [2] * 3 + [3] * 3 + [5] * 3
    for c in cases:
        touched = {b for x in c.contacts if x.partner >= 0 for b in (x.body, x.partner)}
        assert touched == set(range(c.scene.n)) and all(x.frame <= c.window for x in c.contacts)
        s = c.scene
        assert MASS[0] <= s.masses.min() and s.masses.max() <= MASS[1]
        assert RADIUS[0] <= s.radii.min() and s.radii.max() <= RADIUS[1]
        assert RESTITUTION[0] <= s.restitution <= RESTITUTION[1]


def test_the_truth_is_the_exact_engine(cases):
    c = cases[-1]
    truth = simulate(c.scene, steps=c.window + CFG.steps, engine="exact")
    assert np.abs(truth.positions - c.truth.positions).max() < 1e-12


def test_noise_has_the_sigma_asked_for(cases):
    assert np.array_equal(observe(cases[0], 0.0, 1, 0).observed, cases[0].truth.positions[:CFG.window + 1])
    residuals = np.concatenate([(observe(c, 0.01, 1, k).observed - c.truth.positions[:CFG.window + 1]).ravel()
                                for k, c in enumerate(cases)])
    assert abs(residuals.std() / 0.01 - 1) < 0.1 and abs(residuals.mean()) < 0.002


def perfect(case) -> Estimate:
    h, n = case.window, case.scene.n
    return Estimate(case.scene.masses * 3.0, case.scene.restitution, np.zeros(n, int), np.ones(n, bool),
                    case.truth.positions[h:h + CFG.steps + 1], case.truth.velocities[h:h + CFG.steps + 1])


def test_scores_of_a_perfect_and_a_broken_estimate(cases):
    c = cases[3]
    s = score(c, perfect(c), CFG.steps)  # masses carry a common scale: the ratios still count
    assert s["hits"] == s["body_frames"] == CFG.steps * c.scene.n and s["e_error"] == 0
    assert s["pairs_ok"] == s["pairs"] >= 2
    broken = perfect(c)
    broken.masses = broken.masses.copy()
    broken.masses[0] *= 1.06  # 6 % off: every pair with body 0 fails
    broken.positions = broken.positions + 0.6 * c.scene.radii.max()  # every body-frame outside 0.5 r
    bad = score(c, broken, CFG.steps)
    with_0 = sum(0 in p for p in {(x.body, x.partner) for x in c.contacts if x.partner >= 0})
    assert bad["hits"] == 0 and bad["pairs_ok"] == bad["pairs"] - with_0 < bad["pairs"]
    assert summarise([s, bad])["accuracy"] == 0.5


def test_the_line_baseline_recovers_the_state_the_finite_difference_misses_under_noise(cases):
    line_err, fd_err = [], []
    for k, c in enumerate(cases):
        obs = observe(c, 0.01, 3, k)
        h = c.window
        for est, errs in ((baselines.true_line(obs, 1, c.scene.masses, c.scene.restitution), line_err),
                          (baselines.true_fd(obs, 1, c.scene.masses, c.scene.restitution), fd_err)):
            errs.extend(np.linalg.norm(est.velocities[0] - c.truth.velocities[h], axis=-1))
    # σ = 0.01 m: a two-frame velocity is off by ~2σ/dt ≈ 0.2 m/s (norm of two components); a line
    # through the last contact-free frames less, though many such runs are only 2–4 frames long here
    # (measured on these 9 scenes: medians 0.16 and 0.08 m/s)
    assert np.median(fd_err) > 0.1 and np.median(line_err) < 0.6 * np.median(fd_err)


def test_evaluate_prints_one_row_per_method():
    table = evaluate(("naive", "true_line"), scenes=1)
    assert set(table) == {"naive", "true_line"} and list(table["naive"]) == list(CFG.noise)
    assert table["naive"][0.0]["e_error"] > 0 and table["true_line"][0.0]["e_error"] == 0
    text = markdown(table)
    assert text.count("\n| ") == 2 and "σ = 0.005 m" in text


@pytest.mark.slow
def test_the_fit_beats_the_naive_baseline_noise_free_and_at_one_centimetre():
    table = evaluate(("naive", "fit"), scenes=3)
    for sigma in (0.0, 0.01):
        assert table["fit"][sigma]["accuracy"] > table["naive"][sigma]["accuracy"], sigma
    assert table["fit"][0.0]["e_error"] < 0.03 and table["fit"][0.0]["pairs_within_5pct"] > 0.7


def test_the_bound_draw_is_the_truth_without_noise_and_seeded_with_it(cases):
    from pignn.identify.bound import bound_estimate

    c = cases[4]
    exact = bound_estimate(observe(c, 0.0, 1, 4), c, CFG.steps, 0, 4)
    assert score(c, exact, CFG.steps)["hits"] == CFG.steps * c.scene.n
    assert abs(exact.restitution - c.scene.restitution) < 1e-12
    noisy = [bound_estimate(observe(c, 0.01, 1, 4), c, CFG.steps, 0, 4) for _ in range(2)]
    assert noisy[0].to_dict() == noisy[1].to_dict() and noisy[0].restitution != c.scene.restitution


def test_evaluate_draws_its_figures(tmp_path):
    from pignn.identify.evaluate import main

    assert main(["scenes=1", "methods=[naive,bound]", f"figures={tmp_path}"]) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["e_error.png", "mass_ratio_bound.png"]


@pytest.mark.parametrize("methods, needle", [("[naive,magic]", "unknown method 'magic'"),
                                             ("naive,bound", "Ambiguous value"), ("[]", "unknown method '[]'")])
def test_evaluate_refuses_bad_methods_in_one_line(capsys, methods, needle):
    from pignn.identify.evaluate import main

    with pytest.raises(SystemExit) as stop:
        main(["scenes=1", f"methods={methods}"])
    err = capsys.readouterr().err.splitlines()
    assert stop.value.code == 2 and len(err) == 1 and needle in err[0], err

"""The on-policy refit of the learned response (``pignn.training.refit``, ``python -m pignn.refit``): the recording
leaves the rollout as it was, the labels are the exact law, the fit recovers a damaged head and touches nothing
else, a seed gives the same weights, and bad input is one line."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from pignn.model.checkpoint import load_model, read_checkpoint
from pignn.training.refit import contact_scores, fit_head, record_contacts, refit_response, response_of, training_scenes
from tests.cli.test_entry_points import _one_line_error, _run
from tests.conftest import REPO

SHIPPED = REPO / "pignn" / "pretrained" / "pignn.ckpt"
PAPER = REPO / "pignn" / "pretrained" / "paper.ckpt"


@pytest.fixture(scope="module")
def shipped():
    cfg, _ = read_checkpoint(SHIPPED)
    return cfg


def _damaged(slip_shift: float = 0.2):
    """The shipped model with its raw slip output raised by ``slip_shift``: too little friction on every contact."""
    model = load_model(SHIPPED)
    with torch.no_grad():
        response_of(model).head[-1].bias[1] += slip_shift
    return model


def test_recording_leaves_the_rollout_unchanged(shipped):
    """Frames with the recording are the frames without it, bit for bit, and the response's forward is back after."""
    model = load_model(SHIPPED)
    scenes = training_scenes(shipped, 3)("refit", 0, 6)
    rec, recorded = record_contacts(model, scenes)
    plain = model.rollout(scenes)
    assert len(rec) > 50
    for a, b in zip(recorded, plain):
        np.testing.assert_array_equal(a.positions, b.positions)
        np.testing.assert_array_equal(a.velocities, b.velocities)
    assert "forward" not in vars(response_of(model))


def test_labels_are_the_exact_law(shipped):
    """Every label's normal part is eq. 4's, (1 + e) m_r a; a rough label's tangential part stops the slip at most
    (|J_t| ≤ m_t |s|) and opposes it."""
    rec, _ = record_contacts(load_model(SHIPPED), training_scenes(shipped, 4)("refit", 0, 12))
    j_n = (rec.exact * rec.normal).sum(-1)
    torch.testing.assert_close(j_n, (1 + rec.restitution) * rec.m_r * rec.approach, rtol=1e-12, atol=1e-12)
    j_t = (rec.exact * rec.tangent).sum(-1)
    rough = rec.rough
    assert rough.any() and (j_t[rough].abs() > 1e-6).any()
    assert (j_t[rough].abs() <= rec.m_slip[rough] * rec.slip[rough].abs() * (1 + 1e-12) + 1e-15).all()
    assert (j_t[rough] * rec.slip[rough] <= 1e-12 * rec.m_slip[rough] * rec.slip[rough] ** 2).all()
    assert (j_t[~rough].abs() < 1e-12).all()  # a smooth batch (none in a mixture of rough scenes) has no friction


def test_fit_recovers_a_damaged_head(shipped):
    """A head with too little friction everywhere, refitted on its own contacts, keeps under a third of its damage
    in the slip ratio and under 0.4 of it in the impulse error on held-out contacts, its rebound within 0.002 of e."""
    model = _damaged()
    response = response_of(model)
    fitted, _ = record_contacts(model, training_scenes(shipped, 0)("refit", 0, 30))
    held_out, _ = record_contacts(model, training_scenes(shipped, 0)("refit_check", 0, 20))
    intact = contact_scores(response_of(load_model(SHIPPED)), held_out)
    damaged = contact_scores(response, held_out)
    assert damaged["slip_ratio_error"] > 5 * intact["slip_ratio_error"]
    fit_head(response, fitted, steps=600, lr=3e-4, batch=1024, seed=0, noise=0.01, progress=False)
    mended = contact_scores(response, held_out)
    assert mended["slip_ratio_error"] < damaged["slip_ratio_error"] / 3
    assert mended["contact_error"] < damaged["contact_error"] / 2.5
    assert mended["rebound_error"] < 0.002


def _refit(seed):
    model = load_model(SHIPPED)
    cfg, _ = read_checkpoint(SHIPPED)
    history = refit_response(model, training_scenes(cfg, seed), rounds=1, scenes=6, steps=20, lr=1e-4, batch=256,
                             seed=seed, noise=0.01, progress=False)
    return model.simulator.state_dict(), history


def test_refit_changes_the_head_alone_and_a_seed_repeats():
    before = load_model(SHIPPED).simulator.state_dict()
    after, history = _refit(0)
    again, _ = _refit(0)
    head = [k for k in before if k.startswith("decoder.head.")]
    assert head and any(not torch.equal(before[k], after[k]) for k in head)
    assert all(torch.equal(before[k], after[k]) for k in before if k not in head)
    assert all(torch.equal(after[k], again[k]) for k in after)
    assert history[0]["fitted_contacts"] > 0 and np.isfinite(history[0]["after"]["contact_error"])


def test_refit_needs_a_bounded_response():
    with pytest.raises(ValueError, match="no bounded learned response"):
        response_of(load_model(PAPER))


def test_refit_command_writes_a_checkpoint_that_loads(tmp_path):
    out = tmp_path / "refit.ckpt"
    proc = _run("pignn.refit", f"checkpoint={SHIPPED}", f"out={out}", "rounds=1", "scenes=4", "steps=5", timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    lines = proc.stdout.strip().splitlines()
    assert lines[0].startswith("pignn.refit: round 1: ") and "held-out contact error" in lines[0]
    assert lines[-1] == f"pignn.refit: {SHIPPED} -> {out}"
    cfg, _ = read_checkpoint(out)
    assert cfg["refit"]["rounds"] == 1 and cfg["refit"]["scenes"] == 4 and cfg["refit"]["scenes_from"] == "suites"
    load_model(out)


def test_refit_bad_input_is_one_line_and_writes_nothing(tmp_path):
    out = tmp_path / "out.ckpt"
    _one_line_error(_run("pignn.refit", f"checkpoint={PAPER}", f"out={out}"), "pignn.refit",
                    "no bounded learned response")
    _one_line_error(_run("pignn.refit", f"checkpoint={SHIPPED}", f"out={SHIPPED}"), "pignn.refit",
                    "is the checkpoint read")
    _one_line_error(_run("pignn.refit", f"checkpoint={SHIPPED}", f"out={out}", "lr=0"), "pignn.refit",
                    "lr=0: expected a positive number")
    _one_line_error(_run("pignn.refit", f"checkpoint={SHIPPED}", f"out={out}", "rounds=0"), "pignn.refit",
                    "rounds=0: expected a positive integer")
    _one_line_error(_run("pignn.refit", f"checkpoint={tmp_path / 'none.ckpt'}", f"out={out}"), "pignn.refit",
                    "no such checkpoint")
    _one_line_error(_run("pignn.refit", f"checkpoint={SHIPPED}", f"out={out}", "suites=[rough_aimed,moon]"),
                    "pignn.refit", "unknown suite 'moon'")
    _one_line_error(_run("pignn.refit", f"checkpoint={SHIPPED}", f"out={out}", "scenes_from=pymunk"),
                    "pignn.refit", "scenes_from=pymunk: must be one of suites, training, both")
    assert list(tmp_path.iterdir()) == []


def test_suite_draws_never_meet_the_scored_scenes(shipped):
    """The refit's suite scenes come from streams of its own: none is a scene the suite scores, at the same seed."""
    from pignn.benches.evaluate import suite_scenes
    from pignn.refit import _suite_draws, _suites

    suites = _suites(["rough_pileup_20", "aimed"])
    drawn = _suite_draws(shipped, suites, 0)("refit", 0, 8) + _suite_draws(shipped, suites, 0)("refit_check", 0, 8)
    scored = [s for name, suite in suites.items() for s in suite_scenes(shipped, suite, 20, 0, name)]
    assert len(drawn) == 16 and sum(len(s.positions) == 20 for s in drawn) == 8
    assert not any(np.array_equal(a.positions, b.positions) for a in drawn for b in scored)

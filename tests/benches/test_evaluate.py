"""evaluate: suites against the exact engine, the chaos floor, sweep collection."""
import json
import subprocess
import sys

import pytest

from pignn.benches.evaluate import collect_sweep, evaluate_checkpoint
from pignn.model.checkpoint import SHIPPED

SUITES = {"bodies_8": {"n_bodies": [8], "steps": 10}, "box": {"box": [-4.0, -4.0, 4.0, 4.0], "n_bodies": [4],
                                                              "steps": 10}}


@pytest.mark.skipif(not SHIPPED.is_file(), reason="no shipped checkpoint")
def test_evaluate_checkpoint_writes_metrics_and_report(tmp_path):
    metrics = evaluate_checkpoint(None, tmp_path, SUITES, n_scenes=4, seed=0, test_split=False)
    assert 0.0 <= metrics["bodies_8/accuracy"] <= 1.0
    assert metrics["bodies_8/n_scenes"] == 4
    # the chaos floor is a baseline now: every suite gets it, box or not (DESIGN §6)
    assert "box/chaos_floor_valid_time" in metrics and "bodies_8/chaos_floor_accuracy" in metrics
    assert metrics["box/momentum_error_max"] >= 0
    saved = json.loads((tmp_path / "metrics.json").read_text())
    assert saved["bodies_8/accuracy"] == pytest.approx(metrics["bodies_8/accuracy"])
    report = (tmp_path / "report.md").read_text()
    assert "bodies_8" in report and "chaos_floor_valid_time" in report


def fake_job(root, name, overrides, accuracy):
    job = root / name
    (job / ".hydra").mkdir(parents=True)
    (job / ".hydra" / "overrides.yaml").write_text("".join(f"- {o}\n" for o in overrides))
    (job / "metrics.json").write_text(json.dumps({"accuracy": accuracy, "compliance": 1.0}))


def test_collect_sweep_pools_seeds_and_names_variants(tmp_path):
    sweep = tmp_path / "sweep"
    fake_job(sweep, "0", ["+experiment=ablation_noattn", "seed=0", "threads=1"], 0.8)
    fake_job(sweep, "1", ["+experiment=ablation_noattn", "seed=1", "threads=1"], 0.9)
    fake_job(sweep, "2", ["+experiment=ablation_nophys", "seed=0", "threads=1"], 0.7)
    rows = collect_sweep(sweep, tmp_path)
    by_name = {r["variant"]: r for r in rows}
    assert set(by_name) == {"+experiment=ablation_noattn", "+experiment=ablation_nophys"}
    assert by_name["+experiment=ablation_noattn"]["seeds"] == 2
    assert by_name["+experiment=ablation_noattn"]["accuracy"] == "0.85 ± 0.05"
    assert (tmp_path / "sweep.png").stat().st_size > 0


def test_collect_sweep_scores_each_jobs_checkpoint_on_suites_and_caches(tmp_path, monkeypatch):
    """sweep_suites: every job's tested checkpoint is rolled out on the suite against the exact
    engine; its seeds are pooled; a second collection reads the job's cache instead of the model."""
    import shutil

    import pignn.model.checkpoint as checkpoint
    from pignn.benches.evaluate import evaluate_suites

    learned = SHIPPED.parent / "learned.ckpt"

    sweep, suite = tmp_path / "sweep", {"pile": {"layout": "pileup", "n_bodies": [10], "steps": 30}}
    for k in range(2):
        fake_job(sweep, str(k), ["+experiment=learned", f"seed={k}"], 0.9)
        (sweep / str(k) / "checkpoints").mkdir()
        shutil.copy(learned, sweep / str(k) / "checkpoints" / "best-epoch003.ckpt")
    rows = collect_sweep(sweep, tmp_path, suite, n_scenes=3, seed=0)
    model = checkpoint.load_model(learned)
    direct = evaluate_suites(model, model.config, suite, 3, 0, baselines=False)[0]["pile/accuracy"]
    (row,) = rows
    assert row["seeds"] == 2 and row["_pile/accuracy"] == (pytest.approx(direct), 0.0)
    assert 0.0 < direct < 1.0  # the learned model misses pile-ups: a real score, not a default
    assert "pile/accuracy" in (tmp_path / "sweep.md").read_text()

    def no_model(*args, **kwargs):
        raise AssertionError("the cached suite scores were not used")

    monkeypatch.setattr(checkpoint, "load_model", no_model)
    assert collect_sweep(sweep, tmp_path, suite, n_scenes=3, seed=0)[0]["_pile/accuracy"][0] == pytest.approx(direct)
    with pytest.raises(AssertionError, match="cached"):  # another scene count is another key
        collect_sweep(sweep, tmp_path, suite, n_scenes=2, seed=0)


def test_evaluate_cli_refuses_an_unknown_sweep_suite(tmp_path):
    fake_job(tmp_path / "sweep", "0", ["seed=0"], 0.9)
    r = subprocess.run([sys.executable, "-m", "pignn.evaluate", f"sweep={tmp_path / 'sweep'}",
                        "sweep_suites=[pileup_7]", f"hydra.run.dir={tmp_path / 'run'}"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert "sweep_suites: 'pileup_7' is not a suite" in r.stderr


def test_evaluate_cli_on_an_empty_sweep_exits_2(tmp_path):
    r = subprocess.run([sys.executable, "-m", "pignn.evaluate", f"sweep={tmp_path}",
                        f"hydra.run.dir={tmp_path / 'run'}"], capture_output=True, text=True, timeout=120)
    assert r.returncode == 2
    assert "holds no job folder" in r.stderr and "Traceback" not in r.stderr


@pytest.mark.skipif(not SHIPPED.is_file(), reason="no shipped checkpoint")
def test_residual_false_scores_the_prior_alone(tmp_path):
    metrics = evaluate_checkpoint(SHIPPED.parent / "hybrid.ckpt", tmp_path, {"small": {"n_bodies": [3], "steps": 10}}, n_scenes=3,
                                  seed=0, test_split=False, correction=False)
    assert metrics["correction"] is False and 0.0 <= metrics["small/accuracy"] <= 1.0


def test_without_correction_returns_a_new_model_and_leaves_its_argument_trained():
    """Issue 9: ``prior = without_correction(model)`` must not zero the trained model in place."""
    import torch

    from pignn.model.checkpoint import load_model, without_correction

    model = load_model(SHIPPED.parent / "hybrid.ckpt", correction=True)
    before = [p.detach().clone() for p in model.simulator.parameters()]
    prior = without_correction(model)
    assert prior is not model and prior.simulator is not model.simulator
    for p, q in zip(before, model.simulator.parameters()):
        torch.testing.assert_close(p, q, rtol=0, atol=0)
    assert model.simulator.correction and not prior.simulator.correction


def test_sensitivity_measures_the_suite_against_offsets_and_the_model_one_step():
    """The exact engine as the 'model': its one-step error is round-off; an offset of 1e-9 m changes
    nothing, and a bigger offset costs at least as much accuracy as a smaller one."""
    from pignn.benches.evaluate import suite_sensitivity, suite_scenes
    from pignn.physics.engines import simulate

    class Exact:
        def rollout(self, scenes, steps):
            return simulate(scenes, steps, "exact")

    cfg = {"data": {"n_bodies": [4], "mass": [0.5, 5.0], "radius": [0.2, 1.0], "speed": [0.5, 3.0],
                    "restitution": [1.0, 1.0], "steps": 12, "dt": 0.1}}
    scenes = suite_scenes(cfg, {"layout": "aimed"}, 6, 0)
    truths = simulate(scenes, None, "exact")
    out = suite_sensitivity(Exact(), scenes, truths, (1e-9, 0.02, 0.2))
    assert out["offset_1e-09_accuracy"] == 1.0
    assert out["offset_1e-09_accuracy"] >= out["offset_0.02_accuracy"] >= out["offset_0.2_accuracy"]
    assert out["offset_0.2_accuracy"] < 1.0
    assert out["one_step_error_p90_mm"] < 1e-6 and out["one_step_error_median_mm"] <= out["one_step_error_p90_mm"]


def test_evaluate_refuses_a_bad_sensitivity_offset(tmp_path):
    with pytest.raises(ValueError, match="'sensitivity' must be a list of offsets > 0 m"):
        evaluate_checkpoint(None, tmp_path, SUITES, n_scenes=2, seed=0, test_split=False, sensitivity=(0.01, 0))

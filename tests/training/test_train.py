"""The main job end to end on a tiny config: fit, test, metrics.json, report.md, TensorBoard."""
import json
import subprocess
import sys

import pytest

from pignn.training.run import train
from tests.conftest import TINY

# Test accuracy@0.5r of the tiny config (2–5 body scenes, the learned model, no eq. 4 anywhere):
# after one fast_dev_run batch it is measured 0.721 (constant velocity: 0.586 on the same 8 test
# scenes); after the 2 epochs of the CLI run 0.996. A response that does not learn, or a rollout
# scored against the wrong truth, fails the second floor.
TINY_CLI_ACCURACY_FLOOR = 0.98


def test_fast_dev_run_trains_and_tests(tiny_cfg, tmp_path):
    tiny_cfg["trainer"]["fast_dev_run"] = True
    metrics = train(tiny_cfg, tmp_path / "run")
    assert metrics["accuracy"] > _constant_velocity_accuracy(tiny_cfg)
    assert metrics["momentum_error_max"] < 1e-9  # impulse decoder: momentum exact whatever the weights


def _constant_velocity_accuracy(cfg) -> float:
    """The baseline's accuracy on the run's own test scenes (truth: the dataset's engine)."""
    from pignn.benches.baselines import constant_velocity_batch
    from pignn.data.datamodule import RolloutDataModule
    from pignn.data.dataset import data_to_scene, data_to_truth
    from pignn.metrics.scores import aggregate

    dt = float(cfg["data"]["dt"])
    data = RolloutDataModule(cfg["data"]).scenes("test")
    scenes, truths = [data_to_scene(d, dt) for d in data], [data_to_truth(d, dt) for d in data]
    return aggregate(scenes, truths, constant_velocity_batch(scenes))["accuracy"]


@pytest.fixture(scope="module")
def cli_run(tmp_path_factory):
    root = tmp_path_factory.mktemp("cli")
    run_dir = root / "run"
    r = subprocess.run([sys.executable, "-m", "pignn.train", *TINY, "trainer.max_epochs=2",
                        f"data.root={root / 'data'}", f"hydra.run.dir={run_dir}"],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    return run_dir, r


def test_main_job_writes_metrics_report_and_checkpoints(cli_run):
    run_dir, r = cli_run
    metrics = json.loads((run_dir / "metrics.json").read_text())
    assert metrics["accuracy"] >= TINY_CLI_ACCURACY_FLOOR  # two epochs teach the response to bounce
    for key in ("accuracy", "accuracy_2body", "compliance", "energy_rate", "momentum_rate", "valid_time",
                "penetration_max", "fit_seconds"):
        assert key in metrics, key
    assert (run_dir / "checkpoints" / "last.ckpt").is_file()
    report = (run_dir / "report.md").read_text()
    assert "Against baselines" in report and "constant velocity" in report
    assert (run_dir / "figures" / "rollout_0.gif").is_file()
    assert "test accuracy@0.5r" in r.stdout


def test_tensorboard_holds_every_loss_term_metric_and_figure(cli_run):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    run_dir, _ = cli_run
    acc = EventAccumulator(str(run_dir / "tensorboard"), size_guidance={"images": 0, "scalars": 0})
    acc.Reload()
    scalars = set(acc.Tags()["scalars"])
    for term in ("pred", "velocity_l1", "energy", "momentum", "collision"):
        assert f"train/loss_{term}_epoch" in scalars and f"val/loss_{term}" in scalars
    for metric in ("val/accuracy", "val/compliance", "val/energy_error", "val/momentum_error", "lr-AdamW"):
        assert metric in scalars, metric
    assert "val/trajectories" in acc.Tags()["images"]


def test_lightning_logs_appear_once_and_reach_the_run_log(cli_run):
    run_dir, r = cli_run
    log = (run_dir / "train.log").read_text()
    assert "Trainer.fit` stopped" in log
    assert r.stderr.count("Trainer.fit` stopped") + r.stdout.count("Trainer.fit` stopped") <= 1


def test_mixed_free_and_box_batches_have_finite_gradients():
    import torch

    from pignn.data.sampler import SamplerConfig, sample_scenes
    from pignn.model.api import state_from_scenes
    from pignn.model.simulator import LearnedSimulator
    from pignn.training import losses

    scenes = sample_scenes(SamplerConfig(box=(-5, -5, 5, 5), box_share=0.5), 16, 0)
    assert 0 < sum(s.box is not None for s in scenes) < 16
    state = state_from_scenes(scenes)
    sim = LearnedSimulator(hidden=16, heads=2, layers=1)
    sim.fit_normaliser([state])
    out = sim(state)
    e = losses.kinetic_energy(state.vel, state.mass, state.batch, 16)
    terms = losses.step_terms(out.pos_raw, out.vel, state.pos, state.vel, state.mass, state.radius,
                              state.batch, 16, out.edge_index, state.box, e, e)
    sum(terms.values()).backward()
    assert all(torch.isfinite(p.grad).all() for p in sim.parameters() if p.grad is not None)


def test_velocity_l1_is_the_mean_speed_error_and_keeps_its_gradient_as_the_error_shrinks():
    """|v̂ − v| / v_scale per body, not squared: for an error δ the term is δ (to ε) and its gradient
    is 1 whatever δ, where the squared term's gradient 2δ fades (issue 11)."""
    import torch

    from pignn.training import losses

    for delta in (1e-1, 1e-3):
        vel = torch.tensor([[1.0, 0.0], [0.0, -2.0]], dtype=torch.float64)
        pred = (vel + torch.tensor([[delta, 0.0], [0.0, 0.0]], dtype=torch.float64)).requires_grad_()
        pos = torch.zeros(2, 2, dtype=torch.float64)
        mass, radius = torch.ones(2, dtype=torch.float64), torch.full((2,), 0.5, dtype=torch.float64)
        batch = torch.zeros(2, dtype=torch.long)
        scale = torch.ones(1, dtype=torch.float64)
        terms = losses.step_terms(pos, pred, pos, vel, mass, radius, batch, 1, torch.zeros(2, 0, dtype=torch.long),
                                  None, scale, scale)
        assert float(terms["velocity_l1"]) == pytest.approx(delta / 2, abs=1e-6)  # mean of two bodies; ε = 1e-6
        (grad,) = torch.autograd.grad(terms["velocity_l1"], pred)
        assert float(grad[0, 0]) == pytest.approx(0.5, rel=1e-3) and float(grad[1].abs().max()) < 1e-6

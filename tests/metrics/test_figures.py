"""Every figure writes a non-empty image; the report and metrics.json read back."""
from __future__ import annotations

import json

import numpy as np
import pytest
import torch
from matplotlib.figure import Figure

from pignn.benches.baselines import constant_velocity
from pignn.metrics import figures as F
from pignn.metrics.scores import aggregate
from pignn.physics.scene import Scene, Trajectory
from pignn.reports.report import markdown_table, write_metrics_json, write_report


@pytest.fixture(scope="module")
def rollouts():
    rng = np.random.default_rng(1)
    scenes, truths, preds = [], [], []
    for s in range(4):
        n = 2 + s % 3
        scene = Scene(np.c_[3.0 * np.arange(n), np.zeros(n)], rng.normal(size=(n, 2)), rng.uniform(0.5, 5, n),
                      rng.uniform(0.2, 1.0, n), box=(-3.0, -4.0, 3.0 * n + 3.0, 4.0) if s == 1 else None, steps=12)
        truth = constant_velocity(scene)
        drift = np.cumsum(rng.normal(scale=0.03, size=truth.positions.shape), axis=0)
        drift[0] = 0
        scenes.append(scene)
        truths.append(truth)
        preds.append(Trajectory(truth.positions + drift, truth.velocities * 1.005))
    return scenes, truths, preds


def nonempty_png(path):
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 2000
    return path


def test_scene_figures(tmp_path, rollouts):
    scenes, truths, preds = rollouts
    nonempty_png(F.trajectory_plot(scenes[1], truths[1], preds[1], tmp_path / "traj.png"))
    assert isinstance(F.trajectory_figure(scenes[0], truths[0], preds[0]), Figure)
    nonempty_png(F.conservation_plot(scenes, truths, preds, tmp_path / "cons.png"))
    nonempty_png(F.conservation_plot(scenes[0], truths[0], preds[0], tmp_path / "cons1.png"))
    nonempty_png(F.error_growth_plot(scenes, truths, preds, tmp_path / "growth.png"))
    nonempty_png(F.error_histogram(scenes, truths, preds, tmp_path / "hist.png"))


def test_summary_figures(tmp_path, rollouts):
    metrics = aggregate(*rollouts)
    nonempty_png(F.accuracy_by_bodies_plot(metrics, tmp_path / "acc.png", reference={2: 0.823, 4: 0.645}))
    history = {"pred": [(i, 1.0 / (i + 1)) for i in range(20)], "energy": [(i, 0.1 * 0.9 ** i) for i in range(20)]}
    nonempty_png(F.loss_curves_plot(history, tmp_path / "loss.png"))
    net = torch.nn.Sequential(torch.nn.Linear(4, 32), torch.nn.ReLU(), torch.nn.Linear(32, 2))
    nonempty_png(F.parameter_counts_plot(net, tmp_path / "params.png"))
    rows = [{"name": "exact", "frames_per_s": 2e4, "accuracy": 1.0},
            {"name": "gnn", "frames_per_s": 3e5, "accuracy": 0.8},
            {"name": "constant velocity", "frames_per_s": 1e7, "accuracy": 0.3}]
    nonempty_png(F.pareto_plot(rows, tmp_path / "pareto.png"))


def test_rollout_gif(tmp_path, rollouts):
    from PIL import Image

    scenes, truths, preds = rollouts
    pred = Trajectory(preds[0].positions.copy(), preds[0].velocities)
    pred.positions[-2:] = np.nan  # a diverged tail must not break the animation
    path = F.rollout_gif(scenes[0], truths[0], pred, tmp_path / "roll.gif", max_frames=8)
    with Image.open(path) as im:
        assert im.format == "GIF" and im.n_frames == 8 and max(im.size) < 600


def test_report_and_metrics_json(tmp_path, rollouts):
    metrics = aggregate(*rollouts)
    metrics["energy_error_max_box"] = float("inf")
    fig = F.error_histogram(*rollouts, tmp_path / "figures" / "hist.png")
    report = write_report(tmp_path, metrics, {"Final error": fig}, "Test run", {"Notes": "hello"})
    text = report.read_text()
    assert text.startswith("# Test run")
    assert "](figures/hist.png)" in text and "## Notes" in text and "## Definitions" in text
    for name in ("accuracy", "accuracy@0.1", "compliance", "energy_rate", "momentum_rate", "valid_time"):
        assert f" {name} |" in text
    assert "| 2 bodies |" in text and "| 4 bodies |" in text and "| box |" in text
    path = write_metrics_json(tmp_path, metrics)
    back = json.loads(path.read_text())
    assert back["accuracy"] == metrics["accuracy"] and back["energy_error_max_box"] is None
    assert not list(tmp_path.glob(".*.tmp"))


def test_markdown_table():
    table = markdown_table([{"a": 1, "b": 0.123456}, {"a": 2}], ["a", ("b", "B value")])
    assert table.splitlines() == ["| a | B value |", "|---|---|", "| 1 | 0.1235 |", "| 2 | — |"]


def test_attention_figure_draws_the_busiest_frame(tmp_path):
    from pignn.benches.run_report import _attention_figure
    from pignn.data.sampler import SamplerConfig, sample_scenes
    from pignn.model.simulator import LearnedSimulator
    from pignn.physics.engines import simulate

    scenes = sample_scenes(SamplerConfig(n_bodies=(4,), steps=20), 3, seed=1)
    truths = simulate(scenes, 20, "exact")
    sim = LearnedSimulator(hidden=16, heads=2, layers=1)
    path = _attention_figure(sim, scenes, truths, tmp_path / "attention.png")
    assert path is not None and path.stat().st_size > 0
    assert _attention_figure(LearnedSimulator(hidden=16, layers=1, attention=False), scenes, truths,
                             tmp_path / "none.png") is None


def _overlapping_truth():
    """A head-on pair whose truth frames overlap by 3 mm mid-rollout, as pymunk leaves them."""
    scene = Scene([[0.0, 0.0], [1.2, 0.0]], [[1.0, 0.0], [-1.0, 0.0]], [1.0, 1.0], [0.5, 0.5], steps=6)
    x = np.array([0.0, 0.1, 0.1015, 0.1015, 0.0, -0.1, -0.2])  # frame 2: gap 1.2 - 2·0.1015 - 1 = -0.003
    pos = np.stack([np.c_[x, 0 * x], np.c_[1.2 - x, 0 * x]], axis=1)
    vel = np.zeros_like(pos)
    vel[:, 0, 0], vel[:, 1, 0] = 1.0, -1.0
    return scene, Trajectory(pos, vel)


def test_every_report_figure_draws_a_truth_frame_that_overlaps(tmp_path):
    """Issue 9: a truth frame is not user input; the report draws it without validating it."""
    from pignn.benches.run_report import _attention_figure
    from pignn.model.simulator import LearnedSimulator

    scene, truth = _overlapping_truth()
    with pytest.raises(ValueError, match="overlap"):  # as user input the frame is refused...
        scene.with_state(truth.positions[2], truth.velocities[2])
    moved = scene.with_state_unchecked(truth.positions[2], truth.velocities[2])  # ...inside the pipeline it moves
    np.testing.assert_array_equal(moved.positions, truth.positions[2])
    torch.manual_seed(0)
    sim = LearnedSimulator(hidden=16, layers=1, heads=2, prior=True).eval()
    nonempty_png(_attention_figure(sim, [scene], [truth], tmp_path / "attention.png"))
    nonempty_png(F.trajectory_plot(scene, truth, truth, tmp_path / "traj.png"))
    nonempty_png(F.conservation_plot([scene], [truth], [truth], tmp_path / "cons.png"))
    nonempty_png(F.error_growth_plot([scene], [truth], [truth], tmp_path / "growth.png"))
    nonempty_png(F.error_histogram([scene], [truth], [truth], tmp_path / "hist.png"))
    assert F.rollout_gif(scene, truth, truth, tmp_path / "roll.gif").stat().st_size > 1000


def _gif_frames(path) -> list:
    from PIL import Image

    with Image.open(path) as im:
        frames = []
        for k in range(im.n_frames):
            im.seek(k)
            frames.append(np.asarray(im.convert("RGB"), dtype=np.int16))
    return frames


def test_spin_segments_point_along_each_disks_angle():
    pos, r, theta = np.array([[1.0, 2.0], [-3.0, 0.5]]), np.array([0.5, 0.25]), np.array([0.0, np.pi / 2])
    seg = F.spin_segments(pos, r, theta)
    assert seg.shape == (2, 2, 2)
    np.testing.assert_allclose(seg[:, 0], pos)  # from the centre ...
    np.testing.assert_allclose(seg[:, 1], [[1.5, 2.0], [-3.0, 0.75]], atol=1e-15)  # ... to the rim at θ


def test_rough_rollout_gif_turns_each_disks_radius_line_with_its_angle(tmp_path):
    """Two disks at rest, one spinning: against the same scene with no spin the GIF is the same at
    frame 0 (angle 0 for both) and differs after it, where the line has turned by ω t."""
    from pignn.physics.engines import simulate

    def scene(omega):
        return Scene([[-1.5, 0.0], [1.5, 0.0]], [[0.0, 0.0], [0.0, 0.0]], [1.0, 1.0], [0.8, 0.8], steps=4,
                     friction=0.3, angular_velocities=[omega, 0.0])

    spinning, still = scene(np.pi / 2), scene(0.0)  # a quarter turn a second: 9° a frame
    truth = simulate(spinning, engine="exact")
    np.testing.assert_allclose(truth.angles[:, 0], np.pi / 2 * truth.dt * np.arange(5), atol=1e-12)
    np.testing.assert_allclose(F.spin_segments(truth.positions[4], spinning.radii, truth.angles[4])[0, 1],
                               [-1.5 + 0.8 * np.cos(0.2 * np.pi), 0.8 * np.sin(0.2 * np.pi)], atol=1e-12)
    a = _gif_frames(F.rollout_gif(spinning, truth, truth, tmp_path / "spin.gif", px_per_m=40))
    b = _gif_frames(F.rollout_gif(still, simulate(still, engine="exact"), simulate(still, engine="exact"),
                                  tmp_path / "still.gif", px_per_m=40))
    assert len(a) == len(b) == 5
    assert np.array_equal(a[0], b[0])
    half = a[0].shape[1] // 2
    for x, y in zip(a[1:], b[1:]):  # the change is the left disk's line; the right disk does not spin
        changed = np.abs(x - y).sum(axis=-1) > 0  # (a GIF's per-frame palette moves a few pixels anywhere)
        left, right = int(changed[:, :half].sum()), int(changed[:, half:].sum())
        assert left > 50 and left > 3 * right, (left, right)
    # a smooth scene draws no line: its frame 0 lacks the still rough scene's radius lines
    smooth = Scene(still.positions, still.velocities, still.masses, still.radii, steps=4)
    c = _gif_frames(F.rollout_gif(smooth, constant_velocity(smooth), constant_velocity(smooth),
                                  tmp_path / "smooth.gif", px_per_m=40))
    assert (np.abs(c[0] - b[0]).sum(axis=-1) > 0).sum() > 50


def test_rough_side_by_side_gif_and_suite_figures(tmp_path):
    from pignn.physics.engines import simulate

    scene = Scene([[-1.5, 0.1], [1.5, 0.0]], [[1.0, 0.0], [-1.0, 0.0]], [1.0, 2.0], [0.5, 0.4], steps=6,
                  friction=0.4, angular_velocities=[3.0, -1.0])
    runs = {"exact": simulate(scene, engine="exact"), "pymunk": simulate(scene, engine="pymunk")}
    assert F.side_by_side_gif(scene, runs, tmp_path / "sbs.gif").read_bytes()[:3] == b"GIF"
    rows = [{"suite": "rough_aimed", "accuracy": 0.9, "spin_accuracy": 0.6, "pymunk100_accuracy": 1.0,
             "pymunk100_spin_accuracy": 1.0}, {"suite": "rough_pooled", "accuracy": 0.8, "spin_accuracy": 0.5},
            {"suite": "aimed", "accuracy": 0.95, "spin_accuracy": None}]
    errors = {"rough_aimed": [np.abs(np.random.default_rng(0).normal(0, 0.1, (6, 2)))]}
    nonempty_png(F.rough_suites_plot(rows, errors, tmp_path / "rough.png"))
    speed = [{"name": "exact", "frames_per_s": 2e4, "accuracy": 1.0, "spin_accuracy": 1.0},
             {"name": "gnn", "frames_per_s": 3e5, "accuracy": 0.8, "spin_accuracy": 0.6}]
    nonempty_png(F.pareto_plot(speed, tmp_path / "pareto.png"))

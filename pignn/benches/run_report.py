"""The report at the end of a training run: figures, baselines on the same test scenes, report.md.

``pignn.train`` hands :func:`training_report` to :func:`pignn.training.run.train`, which calls it
on rank 0 after testing; training itself does not know the report (this room stands above it).
"""
from __future__ import annotations

import logging
from pathlib import Path

from .baselines import BASELINE_COLUMNS, baseline_rows, rollout_model
from ..metrics.figures import (accuracy_by_bodies_plot, conservation_plot, error_growth_plot, error_histogram,
                            loss_curves_plot, parameter_counts_plot, rollout_gif, trajectory_plot)
from ..reports.report import markdown_table, write_report

log = logging.getLogger(__name__)
FIGURE_SCENES = 3  # test scenes drawn as trajectory plots


def training_report(run_dir, cfg, metrics, dm, module, best_ckpt, data_summary) -> Path:
    from ..data.dataset import data_to_scene, data_to_truth

    run_dir = Path(run_dir)
    fig_dir = run_dir / "figures"
    fig_dir.mkdir(exist_ok=True)
    dt = float(cfg["data"]["dt"])
    data = dm.scenes("test")
    scenes = [data_to_scene(d, dt, source=f"test[{k}]") for k, d in enumerate(data)]
    truths = [data_to_truth(d, dt) for d in data]
    preds, seconds = rollout_model(module.sim, scenes)
    figures = {}
    for k in range(min(FIGURE_SCENES, len(scenes))):
        figures[f"Test scene {k} ({scenes[k].n} bodies): truth solid, prediction dashed"] = trajectory_plot(
            scenes[k], truths[k], preds[k], fig_dir / f"trajectories_{k}.png")
    figures["Rollout of test scene 0 (animated)"] = rollout_gif(scenes[0], truths[0], preds[0],
                                                               fig_dir / "rollout_0.gif")
    figures["Energy and momentum error over the rollout"] = conservation_plot(scenes, truths, preds,
                                                                            fig_dir / "conservation.png")
    figures["Error growth over frames"] = error_growth_plot(scenes, truths, preds, fig_dir / "error_growth.png")
    figures["Distribution of the final error"] = error_histogram(scenes, truths, preds, fig_dir / "error_hist.png")
    figures["Accuracy by body count"] = accuracy_by_bodies_plot(metrics, fig_dir / "accuracy_by_bodies.png")
    history = getattr(module, "history", None)
    if history:
        figures["Loss components during training"] = loss_curves_plot(history, fig_dir / "losses.png")
    figures["Parameters per component"] = parameter_counts_plot(module.sim, fig_dir / "parameters.png")
    attention = _attention_figure(module.sim, scenes, truths, fig_dir / "attention.png")
    if attention is not None:
        figures["Attention weights at the busiest frame of the first test scenes"] = attention
    rows = baseline_rows(scenes, truths, preds, seconds, module.sim)
    sections = {
        "Against baselines (same test scenes)": markdown_table(rows, BASELINE_COLUMNS),
        "Run": markdown_table([{"key": k, "value": metrics.get(k)} for k in
                               ("epochs", "fit_seconds", "data_seconds", "train_windows_per_s", "parameters")],
                              ("key", "value"))
        + f"\n\nBest checkpoint: `{best_ckpt}`.\n\nDataset: `{data_summary.get('folder')}` "
          f"({data_summary.get('bytes', 0) / 1e6:.1f} MB on disk, generated in {data_summary.get('seconds')} s).",
        "Configuration": "```yaml\n" + _yaml(cfg) + "```",
    }
    _log_to_tensorboard(module, figures)
    return write_report(run_dir, metrics, figures, f"pignn run: {cfg.get('name', 'main')}", sections)


def _attention_figure(sim, scenes, truths, path, candidates: int = 50):
    """The frame with the most contact edges among the first ``candidates`` test scenes."""
    from ..metrics.figures import attention_plot
    from ..model.api import state_from_scenes

    if not any(getattr(layer.conv, "heads", None) for layer in sim.network.layers):
        return None  # no attention layers (model.attention=false): nothing to draw
    best = None
    for s, t in zip(scenes[:candidates], truths[:candidates]):
        for k in range(0, t.steps, 2):
            state = state_from_scenes([s.with_state_unchecked(t.positions[k], t.velocities[k])])
            edges, alphas = sim.attention_weights(state)
            n_body = int(((edges[0] < s.n) & (edges[1] < s.n)).sum()) if edges.numel() else 0
            if alphas and (best is None or n_body > best[0]):
                best = (n_body, s, t.positions[k], edges, alphas[-1], k)
    if best is None or best[0] == 0:
        return None
    n_body, s, pos, edges, alpha, k = best
    return attention_plot(s, pos, edges, alpha, path, f"attention, last layer: {s.source}, frame {k}")


def _yaml(cfg) -> str:
    from omegaconf import OmegaConf

    return OmegaConf.to_yaml(OmegaConf.create(cfg))


def _log_to_tensorboard(module, figures):
    logger = getattr(module, "logger", None)
    experiment = getattr(logger, "experiment", None)
    if experiment is None or not hasattr(experiment, "add_image"):
        return
    import numpy as np
    from PIL import Image

    for caption, path in figures.items():
        if str(path).endswith(".png"):
            img = np.asarray(Image.open(path).convert("RGB"))
            experiment.add_image(f"report/{Path(path).stem}", img, dataformats="HWC")

"""Figures of the observed suite: estimated against true mass ratio, the error in e against σ, and a
forecast GIF with the observed window marked.

Built on ``matplotlib.figure.Figure`` with the Agg canvas (``pignn.metrics.figures``), never pyplot.
Both read the per-case rows that ``evaluate.evaluate(..., keep_rows=True)`` keeps.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from pignn.metrics.figures import new_figure, save_figure

from .score import MASS_RATIO_TOL


def mass_ratio_plot(rows_by_sigma: dict, path, method: str) -> Path:
    """Estimated against true log mass ratio of every colliding pair, one colour per σ; the band is
    the ±5 % the table counts. Pairs without an estimate (not identified) are left out."""
    fig = new_figure(5.2, 5.0)
    ax = fig.add_subplot()
    lim = 0.0
    for sigma, rows in rows_by_sigma.items():
        pts = np.array([r for row in rows for r in row["ratios"]]).reshape(-1, 2)
        pts = pts[np.isfinite(pts).all(axis=1)]
        ax.scatter(pts[:, 0], pts[:, 1], s=9, alpha=0.7, label=f"σ = {sigma:g} m")
        lim = max(lim, float(np.abs(pts).max()) if len(pts) else 0.0)
    line = np.array([-lim, lim])
    ax.fill_between(line, line - math.log(MASS_RATIO_TOL), line + math.log(MASS_RATIO_TOL), color="0.85")
    ax.plot(line, line, color="0.3", lw=0.8)
    ax.set(xlabel="true log(m_i / m_j)", ylabel="estimated log(m_i / m_j)", title=f"{method}: mass ratios")
    ax.legend(fontsize=8)
    return save_figure(fig, path)


def e_error_plot(rows_by_method: dict, path) -> Path:
    """Mean |e error| against σ, one line per method that gives an e."""
    fig = new_figure()
    ax = fig.add_subplot()
    for method, by_sigma in rows_by_method.items():
        sigmas = list(by_sigma)
        means = [np.mean([r["e_error"] for r in rows if r["e_error"] is not None] or [np.nan])
                 for rows in by_sigma.values()]
        ax.plot(sigmas, means, marker="o", label=method)
    ax.set(xlabel="σ (m)", ylabel="mean |e error|", title="error in e against noise")
    ax.legend(fontsize=8)
    return save_figure(fig, path)


def forecast_gif(case, obs, est, path, px_per_m: float = 24.0, fps: int = 8) -> Path:
    """Animated GIF (pillow writer) of one case: the truth as filled disks over frames 0..H+steps; in the
    observed window (title "observed") the noisy positions as crosses; after it (title "forecast") the
    estimate's forecast as dashed rings starting from its estimated state at frame H."""
    from matplotlib import colormaps
    from matplotlib.animation import FuncAnimation, PillowWriter
    from matplotlib.patches import Circle

    h, r = case.window, case.scene.radii
    truth = case.truth.positions[:h + len(est.positions)]
    pad = float(r.max())
    lo, hi = truth.reshape(-1, 2).min(0) - pad, truth.reshape(-1, 2).max(0) + pad
    size = np.maximum((hi - lo) * px_per_m, 80.0)
    fig = Figure(figsize=(size[0] / 50.0, size[1] / 50.0 + 0.5), dpi=50)
    FigureCanvasAgg(fig)
    ax = fig.add_axes((0, 0, 1, size[1] / (size[1] + 25)))
    ax.set(xlim=(lo[0], hi[0]), ylim=(lo[1], hi[1]), aspect="equal")
    ax.axis("off")
    colors = [colormaps["tab10"](i % 10) for i in range(len(r))]
    disks = [ax.add_patch(Circle(truth[0, i], r[i], color=c, alpha=0.5)) for i, c in enumerate(colors)]
    rings = [ax.add_patch(Circle((np.nan, np.nan), r[i], fill=False, color=c, lw=2, ls="--"))
             for i, c in enumerate(colors)]
    seen = ax.scatter(obs.observed[0, :, 0], obs.observed[0, :, 1], marker="x", c="k", s=40)
    title = ax.set_title("", fontsize=14)

    def draw(k):
        for i in range(len(r)):
            disks[i].center = truth[k, i]
            rings[i].center = est.positions[k - h, i] if k >= h else (np.nan, np.nan)
        seen.set_offsets(obs.observed[k] if k <= h else np.full((len(r), 2), np.nan))
        phase = f"observed (frames 0..{h})" if k <= h else "forecast (dashed: estimate)"
        title.set_text(f"t = {k * obs.dt:.1f} s, {phase}")
        title.set_color("black" if k <= h else "tab:blue")
        return disks + rings + [seen, title]

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    FuncAnimation(fig, draw, frames=range(len(truth)), blit=False).save(path, writer=PillowWriter(fps=fps), dpi=50)
    return path


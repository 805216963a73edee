"""Figures of the observed suite: estimated against true mass ratio, and the error in e against σ.

Built on ``matplotlib.figure.Figure`` with the Agg canvas (as ``eval/figures.py``), never pyplot.
Both read the per-case rows that ``evaluate.evaluate(..., keep_rows=True)`` keeps.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from .score import MASS_RATIO_TOL

DPI = 120


def _figure(w: float = 6.4, h: float = 4.8) -> Figure:
    fig = Figure(figsize=(w, h), dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def mass_ratio_plot(rows_by_sigma: dict, path, method: str) -> Path:
    """Estimated against true log mass ratio of every colliding pair, one colour per σ; the band is
    the ±5 % the table counts. Pairs without an estimate (not identified) are left out."""
    fig = _figure(5.2, 5.0)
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
    return _save(fig, path)


def e_error_plot(rows_by_method: dict, path) -> Path:
    """Mean |e error| against σ, one line per method that gives an e."""
    fig = _figure()
    ax = fig.add_subplot()
    for method, by_sigma in rows_by_method.items():
        sigmas = list(by_sigma)
        means = [np.mean([r["e_error"] for r in rows if r["e_error"] is not None] or [np.nan])
                 for rows in by_sigma.values()]
        ax.plot(sigmas, means, marker="o", label=method)
    ax.set(xlabel="σ (m)", ylabel="mean |e error|", title="error in e against noise")
    ax.legend(fontsize=8)
    return _save(fig, path)


def _save(fig: Figure, path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=DPI)
    return path

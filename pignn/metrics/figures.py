"""Figures for reports and dashboards: each ``*_plot`` writes a PNG and returns its path.

Built on ``matplotlib.figure.Figure`` with the Agg canvas, never pyplot, so no
display is needed and no global backend is changed. Truth is drawn solid,
prediction dashed, one colour per body; thresholds come from :mod:`.metrics`.
In the animations a rough scene's disks (DESIGN §1, ``Trajectory.angles``) carry a radius line from
the centre at the disk's angle (pointing along +x at frame 0), so their spin shows; smooth disks have none.
"""
from __future__ import annotations

from pathlib import Path
from typing import Mapping, Sequence

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Circle, Rectangle

from .scores import ACCURACY_TAUS, CONSERVATION_TOL, HEADLINE_TAU, PENETRATION_TOL, SPIN_TOL, scene_errors

LOG_FLOOR = 1e-12  # errors below this are drawn at it on log axes (0 has no logarithm)
DPI = 120


def new_figure(w: float = 6.4, h: float = 4.8) -> Figure:
    """A figure of ``w`` × ``h`` inches on the Agg canvas (no pyplot, no display), laid out constrained."""
    fig = Figure(figsize=(w, h), dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def save_figure(fig: Figure, path) -> Path:
    """Write ``fig`` to ``path`` (its folder made if missing) at the figures' DPI; returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=DPI)
    return path


def _as_lists(scenes, truths, preds):
    if not isinstance(scenes, (list, tuple)):
        return [scenes], [truths], [preds]
    return list(scenes), list(truths), list(preds)


def _colors(n: int):
    from matplotlib import colormaps

    cmap = colormaps["tab10" if n <= 10 else "turbo"]
    return [cmap(i % 10) if n <= 10 else cmap(i / max(n - 1, 1)) for i in range(n)]


def _draw_box(ax, box) -> None:
    if box is not None:
        xmin, ymin, xmax, ymax = box
        ax.add_patch(Rectangle((xmin, ymin), xmax - xmin, ymax - ymin, fill=False, lw=1.5, color="0.3"))


# --- one scene ------------------------------------------------------------------
def _view(P, Ph, r, box, reach: float = 1.0):
    """Axis limits (lo, hi) covering the truth, the box and the prediction where it stays within
    ``reach`` times the truth's extent beyond it; ``clipped`` when a runaway prediction is cut off."""
    pad = float(r.max())
    lo, hi = P.reshape(-1, 2).min(0) - pad, P.reshape(-1, 2).max(0) + pad
    if box is not None:
        lo, hi = np.minimum(lo, box[:2]), np.maximum(hi, box[2:])
    span = np.maximum(hi - lo, 1.0)
    pts = Ph.reshape(-1, 2)
    pts = pts[np.isfinite(pts).all(axis=1)]
    clipped = len(pts) < len(Ph.reshape(-1, 2))
    if len(pts):
        plo, phi = pts.min(0) - pad, pts.max(0) + pad
        clipped |= bool((plo < lo - reach * span).any() or (phi > hi + reach * span).any())
        lo = np.maximum(np.minimum(lo, plo), lo - reach * span)
        hi = np.minimum(np.maximum(hi, phi), hi + reach * span)
    return lo, hi, clipped


def trajectory_figure(scene, truth, pred, title: str | None = None) -> Figure:
    """Predicted (dashed) vs true (solid) paths, disks to scale at the start (filled) and end.

    truth.positions, pred.positions (T+1, N, 2). Returns the Figure (for TensorBoard's add_figure).
    """
    fig = new_figure(6.4, 6.0)
    ax = fig.add_subplot()
    P, Ph, r = np.asarray(truth.positions), np.asarray(pred.positions), scene.radii
    for i, c in enumerate(_colors(scene.n)):
        ax.plot(P[:, i, 0], P[:, i, 1], "-", color=c, lw=1.6)
        ax.plot(Ph[:, i, 0], Ph[:, i, 1], "--", color=c, lw=1.4)
        ax.add_patch(Circle(P[0, i], r[i], color=c, alpha=0.35, lw=0))
        ax.add_patch(Circle(P[-1, i], r[i], fill=False, color=c, lw=1.6))
        if np.isfinite(Ph[-1, i]).all():
            ax.add_patch(Circle(Ph[-1, i], r[i], fill=False, color=c, lw=1.4, ls="--"))
    _draw_box(ax, scene.box)
    ax.plot([], [], "-", color="0.2", label="truth")
    ax.plot([], [], "--", color="0.2", label="prediction")
    lo, hi, clipped = _view(P, Ph, r, scene.box)
    center, half = (lo + hi) / 2, (hi - lo).max() / 2  # a square view keeps the aspect equal
    ax.set(xlim=(center[0] - half, center[0] + half), ylim=(center[1] - half, center[1] + half))
    ax.set_aspect("equal", adjustable="box")
    note = " (prediction leaves the view)" if clipped else ""
    ax.set(xlabel="x (m)", ylabel="y (m)",
           title=title or f"{scene.n} bodies, e = {scene.restitution:g}, T = {len(P) - 1} frames{note}")
    ax.legend(loc="best", fontsize=8, title="filled: start, rings: end", title_fontsize=8)
    ax.grid(alpha=0.3)
    return fig


def trajectory_plot(scene, truth, pred, path, title: str | None = None) -> Path:
    """:func:`trajectory_figure` written to ``path`` (PNG)."""
    return save_figure(trajectory_figure(scene, truth, pred, title), path)


def spin_segments(positions, radii, angles) -> np.ndarray:
    """Each disk's radius line at its angle: (N, 2, 2) as [[centre], [rim point]] per disk, the rim point
    at centre + r (cos θ, sin θ). positions (N, 2) m, radii (N,) m, angles (N,) rad."""
    pos, theta = np.asarray(positions, dtype=float), np.asarray(angles, dtype=float)
    rim = pos + np.asarray(radii, dtype=float)[:, None] * np.stack([np.cos(theta), np.sin(theta)], axis=-1)
    return np.stack([pos, rim], axis=1)


def _spin_lines(ax, traj, radii, colors, **style) -> list:
    """One radius line per disk for a rough trajectory (it has ``angles``), none for a smooth one."""
    if getattr(traj, "angles", None) is None:
        return []
    return [ax.plot([], [], color=c, solid_capstyle="round", **style)[0] for c in colors]


def _move_spin_lines(lines, traj, k: int, radii) -> None:
    """Put each of ``lines`` at frame ``k`` of ``traj`` (hidden where the frame is not finite)."""
    if not lines:
        return
    segments = spin_segments(traj.positions[k], radii, traj.angles[k])
    for line, seg in zip(lines, segments):
        if np.isfinite(seg).all():
            line.set_data(seg[:, 0], seg[:, 1])
        else:
            line.set_data([], [])


def rollout_gif(scene, truth, pred, path, px_per_m: float = 20.0, max_frames: int = 60,
                fps: int = 10) -> Path:
    """Animated GIF of a rollout: truth filled, prediction as dashed rings (pillow writer); a rough
    rollout's disks carry their radius line (truth solid and dark, prediction in the disk's colour).

    About ``px_per_m`` pixels per metre (100 px per 5 m); at most ``max_frames`` frames,
    evenly subsampled from the T+1 of the rollout.
    """
    from matplotlib.animation import FuncAnimation, PillowWriter

    P, Ph, r = np.asarray(truth.positions), np.asarray(pred.positions), scene.radii
    frames = np.unique(np.linspace(0, len(P) - 1, min(max_frames, len(P))).round().astype(int))
    lo, hi, _ = _view(P, Ph, r, scene.box, reach=0.25)  # a runaway prediction must not make a huge GIF
    size = np.maximum((hi - lo) * px_per_m, 60.0)
    fig = Figure(figsize=tuple(size / 50.0), dpi=50)
    FigureCanvasAgg(fig)
    ax = fig.add_axes((0, 0, 1, 1))
    ax.set(xlim=(lo[0], hi[0]), ylim=(lo[1], hi[1]), aspect="equal")
    ax.axis("off")
    _draw_box(ax, scene.box)
    colors = _colors(scene.n)
    true_disks = [ax.add_patch(Circle(P[0, i], r[i], color=c, alpha=0.6)) for i, c in enumerate(colors)]
    pred_disks = [ax.add_patch(Circle(Ph[0, i], r[i], fill=False, color=c, lw=1.5, ls="--"))
                  for i, c in enumerate(colors)]
    true_lines = _spin_lines(ax, truth, r, ["0.1"] * scene.n, lw=2.0)
    pred_lines = _spin_lines(ax, pred, r, colors, lw=2.0, ls="--")
    label = ax.text(lo[0], hi[1], "", va="top", fontsize=8)

    def draw(k):
        for i in range(scene.n):
            true_disks[i].center = P[k, i]
            pred_disks[i].center = Ph[k, i] if np.isfinite(Ph[k, i]).all() else (np.nan, np.nan)
        _move_spin_lines(true_lines, truth, k, r)
        _move_spin_lines(pred_lines, pred, k, r)
        label.set_text(f" t = {k * truth.dt:.1f} s")
        return true_disks + pred_disks + true_lines + pred_lines + [label]

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    FuncAnimation(fig, draw, frames=frames, blit=False).save(path, writer=PillowWriter(fps=fps), dpi=50)
    return path


def side_by_side_gif(scene, rollouts: dict, path, px_per_m: float = 14.0, max_frames: int = 51,
                     fps: int = 8) -> Path:
    """Animated GIF of one scene rolled out by several methods, one panel each, same view and clock:
    ``rollouts`` maps a panel title to a Trajectory. The overlap of the deepest pair is in each title,
    red past PENETRATION_TOL, so a method that lets disks pass through each other shows it at once; a
    rough rollout's disks carry their radius line."""
    from matplotlib.animation import FuncAnimation, PillowWriter

    from ..physics.quantities import penetration

    names = list(rollouts)
    paths = [np.asarray(rollouts[n].positions) for n in names]
    r = scene.radii
    lo, hi, _ = _view(paths[0], np.concatenate(paths, axis=1), np.tile(r, len(paths)), scene.box, reach=0.25)
    size = np.maximum((hi - lo) * px_per_m, 60.0)
    fig = Figure(figsize=(len(names) * size[0] / 50.0, size[1] / 50.0 + 0.4), dpi=50)
    FigureCanvasAgg(fig)
    colors = _colors(scene.n)
    frames = np.unique(np.linspace(0, len(paths[0]) - 1, min(max_frames, len(paths[0]))).round().astype(int))
    panels = []
    for k, (name, P) in enumerate(zip(names, paths)):
        ax = fig.add_axes((k / len(names), 0, 1 / len(names), size[1] / (size[1] + 20)))
        ax.set(xlim=(lo[0], hi[0]), ylim=(lo[1], hi[1]), aspect="equal")
        ax.axis("off")
        _draw_box(ax, scene.box)
        disks = [ax.add_patch(Circle(P[0, i], r[i], color=c, alpha=0.7)) for i, c in enumerate(colors)]
        lines = _spin_lines(ax, rollouts[name], r, ["0.1"] * scene.n, lw=2)
        title = ax.set_title(name, fontsize=16)
        panels.append((P, disks, lines, title, name))

    def draw(f):
        out = []
        for P, disks, lines, title, name in panels:
            for i, d in enumerate(disks):
                d.center = P[f, i] if np.isfinite(P[f, i]).all() else (np.nan, np.nan)
            _move_spin_lines(lines, rollouts[name], f, r)
            depth = float(penetration(P[f], r))
            title.set_text(f"{name}\nt = {f * scene.dt:.1f} s, overlap {depth:.2f} r")
            title.set_color("red" if depth > PENETRATION_TOL else "black")
            out += disks + lines + [title]
        return out

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    FuncAnimation(fig, draw, frames=frames, blit=False).save(path, writer=PillowWriter(fps=fps), dpi=50)
    return path


# --- many scenes ----------------------------------------------------------------
def _band(ax, x, values_by_k, color, label):
    """Median line and 5–95 % band of a ragged list of per-frame samples."""
    q = np.array([np.percentile(v, [5, 50, 95]) if len(v) else [np.nan] * 3 for v in values_by_k])
    ax.fill_between(x, q[:, 0], q[:, 2], color=color, alpha=0.25, lw=0, label=f"{label}: 90 % band")
    ax.plot(x, q[:, 1], color=color, lw=1.8, label=f"{label}: median")


def _per_frame(errors: list[dict], key: str, floor: float | None = None):
    """Frame index k = 1..T_max and, per k, the pooled samples of ``key`` over scenes (and bodies)."""
    t_max = max(len(e[key]) for e in errors)
    samples = [np.concatenate([np.ravel(e[key][k]) for e in errors if k < len(e[key])]) for k in range(t_max)]
    if floor is not None:
        samples = [np.clip(np.where(np.isfinite(s), s, np.nan), floor, None) for s in samples]
        samples = [s[np.isfinite(s)] for s in samples]
    return np.arange(1, t_max + 1), samples


def conservation_plot(scenes, truths, preds, path) -> Path:
    """ε_E(k) and ε_P(k) over the rollout: median and 90 % band over scenes, tolerance line."""
    errors = [scene_errors(*a) for a in zip(*_as_lists(scenes, truths, preds))]
    fig = new_figure(8.0, 3.6)
    axes = fig.subplots(1, 2, sharey=True)
    for ax, key, name, c in zip(axes, ("energy_error", "momentum_error"), ("energy ε_E", "momentum ε_P"),
                                ("tab:red", "tab:blue")):
        k, samples = _per_frame(errors, key, floor=LOG_FLOOR)
        _band(ax, k, samples, c, name)
        ax.axhline(CONSERVATION_TOL, color="k", ls=":", lw=1, label=f"tolerance {CONSERVATION_TOL:g}")
        ax.set(yscale="log", xlabel="frame k", title=f"{name} over the rollout ({len(errors)} scenes)")
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=7)
    axes[0].set_ylabel("relative error")
    return save_figure(fig, path)


def error_growth_plot(scenes, truths, preds, path) -> Path:
    """Position error err/r per frame, pooled over bodies and scenes: median and 90 % band."""
    errors = [scene_errors(*a) for a in zip(*_as_lists(scenes, truths, preds))]
    k, samples = _per_frame(errors, "err_over_r", floor=1e-6)
    fig = new_figure(6.4, 4.0)
    ax = fig.add_subplot()
    _band(ax, k, samples, "tab:purple", "err / r")
    for tau in ACCURACY_TAUS:
        bold = tau == HEADLINE_TAU
        ax.axhline(tau, color="k", ls="-" if bold else ":", lw=1.2 if bold else 0.8)
        ax.annotate(f"{tau:g} r" + (" (accuracy)" if bold else ""), (k[0], tau), fontsize=7,
                    xytext=(2, 2), textcoords="offset points")
    ax.set(yscale="log", xlabel="frame k", ylabel="err / r",
           title=f"Error growth over the rollout ({len(errors)} scenes)")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8, loc="lower right")
    return save_figure(fig, path)


def error_histogram(scenes, truths, preds, path) -> Path:
    """Distribution of the final-frame error err_i(T) / r_i over all bodies, with the τ lines."""
    errors = [scene_errors(*a) for a in zip(*_as_lists(scenes, truths, preds))]
    final = np.concatenate([e["err_over_r"][-1] for e in errors])
    n_bad = int((~np.isfinite(final)).sum())
    final = np.clip(final[np.isfinite(final)], 1e-4, None)
    fig = new_figure(6.4, 4.0)
    ax = fig.add_subplot()
    if final.size:
        bins = np.logspace(np.log10(final.min()) - 0.05, np.log10(final.max()) + 0.05, 40)
        ax.hist(final, bins=bins, color="tab:gray", edgecolor="white")
    for tau in ACCURACY_TAUS:
        share = float((final <= tau).sum()) / max(len(final) + n_bad, 1)
        ax.axvline(tau, color="k", ls="-" if tau == HEADLINE_TAU else ":", lw=1)
        ax.annotate(f"≤{tau:g} r: {share:.0%}", (tau, 1), xycoords=("data", "axes fraction"),
                    rotation=90, va="top", ha="right", fontsize=7)
    extra = f", {n_bad} non-finite" if n_bad else ""
    ax.set(xscale="log", xlabel="final-frame err / r", ylabel="bodies",
           title=f"Final error distribution ({len(final) + n_bad} bodies{extra})")
    return save_figure(fig, path)


# --- summaries ------------------------------------------------------------------
def accuracy_by_bodies_plot(metrics: Mapping[str, float], path,
                            reference: Mapping[int, float] | None = None) -> Path:
    """Bars of ``accuracy_{n}body`` (err ≤ 0.5 r) per body count; ticks for τ = 0.25 and 1.0.

    ``reference``: optional {n: accuracy} drawn as markers (e.g. a paper's undefined figures).
    """
    counts = sorted(int(k[len("accuracy_"):-len("body")]) for k in metrics
                    if k.startswith("accuracy_") and k.endswith("body"))
    x = np.arange(len(counts))
    fig = new_figure(6.4, 4.2)
    ax = fig.add_subplot()
    acc = [metrics[f"accuracy_{n}body"] for n in counts]
    bars = ax.bar(x, acc, color="tab:green", width=0.6, label=f"accuracy (err ≤ {HEADLINE_TAU:g} r)")
    ax.bar_label(bars, labels=[f"{a:.1%}" for a in acc], fontsize=9, label_type="center", color="white")
    for tau, marker in ((0.25, "v"), (1.0, "^")):
        vals = [metrics.get(f"accuracy@{tau}_{n}body", np.nan) for n in counts]
        ax.plot(x, vals, marker, color="0.25", ls="none", label=f"err ≤ {tau:g} r")
    if reference:
        ax.plot([i for i, n in enumerate(counts) if n in reference],
                [reference[n] for n in counts if n in reference], "D", color="tab:red", ls="none",
                label="reference")
    ax.axhline(metrics.get("accuracy", np.nan), color="tab:green", ls="--", lw=1)
    ax.annotate(f"all scenes: {metrics.get('accuracy', np.nan):.1%} of body-frames within {HEADLINE_TAU:g} r",
                (0.01, 0.02), xycoords="axes fraction", fontsize=8)
    ax.set(xticks=x, xticklabels=[str(n) for n in counts], ylim=(0, 1.3), xlabel="bodies per scene",
           ylabel="share of body-frames", title="Accuracy against body count")
    ax.set_yticks(np.linspace(0, 1, 6))
    ax.legend(fontsize=7, loc="upper center", ncol=2)
    return save_figure(fig, path)


def loss_curves_plot(history: Mapping[str, Sequence[tuple[float, float]]], path, xlabel: str = "step") -> Path:
    """Each loss component against the training step; history: name -> [(step, value), ...]."""
    fig = new_figure(6.4, 4.0)
    ax = fig.add_subplot()
    positive = True
    for name, points in history.items():
        pts = np.asarray(points, dtype=float).reshape(-1, 2)
        if len(pts):
            ax.plot(pts[:, 0], pts[:, 1], lw=1.4, label=name, marker="." if len(pts) < 30 else None)
            positive &= bool((pts[:, 1] > 0).all())
    if positive and history:
        ax.set_yscale("log")
    ax.set(xlabel=xlabel, ylabel="loss", title="Loss components during training")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    return save_figure(fig, path)


def attention_plot(scene, positions, edges, alpha, path, title: str | None = None) -> Path:
    """The bodies at one frame and the attention each directed edge got (mean over heads):
    an arrow from source to target, darker and wider for more weight. positions (N, 2);
    edges (2, E) over bodies (wall-ghost edges, index ≥ N, are left out); alpha (E, heads)."""
    fig = new_figure(6.4, 6.4)
    ax = fig.add_subplot()
    pos = np.asarray(positions)
    for i, (p, r) in enumerate(zip(pos, scene.radii)):
        ax.add_patch(Circle(p, r, fill=False, lw=1.2, color=_colors(scene.n)[i]))
        ax.annotate(str(i), p, ha="center", va="center", fontsize=8)
    _draw_box(ax, scene.box)
    e = np.asarray(edges)
    a = np.asarray(alpha).mean(axis=1) if len(alpha) else np.zeros(0)
    body = (e[0] < scene.n) & (e[1] < scene.n) if e.size else np.zeros(0, bool)
    for (src, dst), w in zip(e[:, body].T, a[body]):
        start, end = pos[src], pos[dst]
        ax.annotate("", xy=start + 0.8 * (end - start), xytext=start + 0.2 * (end - start),
                    arrowprops={"arrowstyle": "->", "lw": 0.5 + 3 * w, "color": (0.1, 0.2, 0.6, 0.2 + 0.8 * w)})
    lo, hi = pos.min(0) - scene.radii.max() - 0.5, pos.max(0) + scene.radii.max() + 0.5
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(title or f"attention, last layer ({int(body.sum())} body edges)")
    return save_figure(fig, path)


def parameter_counts_plot(module, path) -> Path:
    """Horizontal bars of parameter counts (trainable or not) per top-level child of a torch module."""
    rows = [(name, sum(p.numel() for p in child.parameters())) for name, child in module.named_children()]
    own = sum(p.numel() for p in module.parameters(recurse=False))
    if own:
        rows.append(("(own)", own))
    total = sum(n for _, n in rows)
    fig = new_figure(6.4, max(2.0, 0.45 * len(rows) + 1.2))
    ax = fig.add_subplot()
    y = np.arange(len(rows))
    bars = ax.barh(y, [n for _, n in rows], color="tab:blue")
    ax.bar_label(bars, labels=[f"{n:,} ({n / max(total, 1):.0%})" for _, n in rows], fontsize=8, padding=2)
    ax.set(yticks=y, yticklabels=[name for name, _ in rows], xlabel="parameters",
           title=f"{type(module).__name__}: {total:,} parameters")
    ax.invert_yaxis()
    ax.margins(x=0.25)
    return save_figure(fig, path)


def pareto_plot(rows: Sequence[Mapping], path) -> Path:
    """Speed against accuracy; rows of {name, frames_per_s, accuracy}; log x; Pareto front joined.
    Rows that also hold a ``spin_accuracy`` (rough scenes) get a second panel: speed against it."""
    spin = [r for r in rows if r.get("spin_accuracy") is not None]
    fig = new_figure(12.0 if spin else 6.4, 4.4)
    panels = [("accuracy", f"accuracy (err ≤ {HEADLINE_TAU:g} r)", rows, "Speed against accuracy")]
    if spin:
        panels.append(("spin_accuracy", f"spin accuracy (rim-speed error ≤ {SPIN_TOL:g} m/s)", spin,
                       "Speed against spin accuracy"))
    for k, (key, label, these, title) in enumerate(panels):
        ax = fig.add_subplot(1, len(panels), k + 1)
        _pareto_panel(ax, [(float(r["frames_per_s"]), float(r[key]), str(r["name"])) for r in these])
        ax.set(xscale="log", xlabel="scene-frames per second", ylabel=label, title=title)
        ax.grid(alpha=0.3, which="both")
    return save_figure(fig, path)


def _pareto_panel(ax, pts) -> None:
    """(speed, score, name) points, each labelled, the Pareto front joined."""
    for fps, acc, name in pts:
        ax.plot(fps, acc, "o", ms=7)
        ax.annotate(name, (fps, acc), xytext=(4, 4), textcoords="offset points", fontsize=8)
    # a point is on the front when nothing is both faster and more accurate
    front = sorted((p for p in pts if not any(q[0] >= p[0] and q[1] >= p[1] and q != p for q in pts)),
                   key=lambda p: p[0])
    if len(front) > 1:
        ax.step([p[0] for p in front], [p[1] for p in front], where="pre", color="0.4", ls="--",
                lw=1, label="Pareto front")
        ax.legend(fontsize=8)


ROUGH_BARS = (("accuracy", "model: accuracy", "tab:green", None),
              ("spin_accuracy", "model: spin accuracy", "tab:orange", None),
              ("pymunk100_accuracy", "pymunk 100: accuracy", "tab:green", "//"),
              ("pymunk100_spin_accuracy", "pymunk 100: spin accuracy", "tab:orange", "//"))


def rough_suites_plot(rows: Sequence[Mapping], spin_errors: Mapping[str, Sequence[np.ndarray]], path) -> Path:
    """Rough suites at a glance. Left: per suite (the rows with a ``spin_accuracy``) bars of the model's
    accuracy and spin accuracy, and corrected pymunk at 100 substeps' (hatched) where the row holds them.
    Right: the model's rim-speed error |ω̂ − ω| r over the rollout per suite, median (solid) and 90th
    percentile (dotted) over body-frames, with the SPIN_TOL line. spin_errors: suite -> [(T, N) m/s]."""
    rough = [r for r in rows if r.get("spin_accuracy") is not None]
    bars = [b for b in ROUGH_BARS if any(r.get(b[0]) is not None for r in rough)]
    fig = new_figure(12.0, 4.4)
    left, right = fig.subplots(1, 2)
    x, width = np.arange(len(rough)), 0.8 / max(len(bars), 1)
    for j, (key, label, color, hatch) in enumerate(bars):
        values = [np.nan if r.get(key) is None else r[key] for r in rough]
        drawn = left.bar(x + (j - (len(bars) - 1) / 2) * width, values, width, color=color, label=label,
                         alpha=0.55 if hatch else 0.9, hatch=hatch, edgecolor="white" if hatch is None else "0.3")
        left.bar_label(drawn, labels=["" if np.isnan(v) else f"{v:.0%}" for v in values], fontsize=7,
                       rotation=90, padding=2)
    left.set(xticks=x, ylim=(0, 1.25), ylabel="share of body-frames",
             title=f"Rough suites: err ≤ {HEADLINE_TAU:g} r and rim-speed error ≤ {SPIN_TOL:g} m/s")
    left.set_xticklabels([r["suite"] for r in rough], rotation=20, ha="right", fontsize=8)
    left.set_yticks(np.linspace(0, 1, 6))
    left.legend(fontsize=7, loc="upper center", ncol=2)
    for c, (name, errors) in zip(_colors(len(spin_errors)), spin_errors.items()):
        if not errors:
            continue
        k, samples = _per_frame([{"spin_err": e} for e in errors], "spin_err")
        samples = [v[np.isfinite(v)] for v in samples]  # a diverged rollout's inf: counted in spin_accuracy
        q = np.array([np.percentile(v, [50, 90]) if len(v) else [np.nan] * 2 for v in samples])
        right.plot(k, q[:, 0], color=c, lw=1.8, label=f"{name}: median")
        right.plot(k, q[:, 1], color=c, lw=1.0, ls=":", label=f"{name}: 90th percentile")
    right.axhline(SPIN_TOL, color="k", lw=1.2)
    right.annotate(f"{SPIN_TOL:g} m/s (spin accuracy)", (1, SPIN_TOL), fontsize=7, xytext=(2, 2),
                   textcoords="offset points")
    right.set(xlabel="frame k", ylabel="rim-speed error |ω̂ − ω| r (m/s)", ylim=(0, None),
              title="The model's rim-speed error over the rollout")
    right.grid(alpha=0.3, which="both")
    right.legend(fontsize=6, ncol=2)
    return save_figure(fig, path)

"""A run's ``report.md`` and ``metrics.json`` (DESIGN §7), both written atomically."""
from __future__ import annotations

import json
import math
import os
import re
from pathlib import Path
from typing import Mapping, Sequence

from ..metrics.scores import ACCURACY_TAUS, CONSERVATION_TOL, HEADLINE_TAU, PENETRATION_TOL, SPIN_TOL, VALID_TAU
from ..physics.scene import atomic_write_text

# accuracy_se and compliance_se are of the whole set only: the other rows show '—'
ACCURACY_COLUMNS = (("n_scenes", "accuracy", "accuracy_se")
                    + tuple(f"accuracy@{t}" for t in ACCURACY_TAUS if t != HEADLINE_TAU)
                    + ("ade_over_r", "fde_over_r", "valid_time", "n_diverged"))
PHYSICS_COLUMNS = ("n_scenes", "compliance", "compliance_se", "energy_rate", "energy_error", "energy_error_max",
                   "momentum_rate", "momentum_error", "momentum_error_max", "penetration_mean",
                   "penetration_max")


def _fmt(value) -> str:
    if value is None:
        return "—"
    if isinstance(value, bool):
        return str(value)
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return str(int(value)) if value.is_integer() and abs(value) >= 1 else f"{value:.4g}"
    return str(value).replace("|", "\\|").replace("\n", " ")


def markdown_table(rows: Sequence[Mapping], columns: Sequence) -> str:
    """A GitHub markdown table; columns are keys or (key, header) pairs; missing cells show '—'."""
    cols = [(c, c) if isinstance(c, str) else tuple(c) for c in columns]
    lines = ["| " + " | ".join(_fmt(h) for _, h in cols) + " |",
             "|" + "|".join("---" for _ in cols) + "|"]
    for row in rows:
        lines.append("| " + " | ".join(_fmt(row.get(k)) for k, _ in cols) + " |")
    return "\n".join(lines) + "\n"


def metric_groups(metrics: Mapping[str, float]) -> list[tuple[str, str]]:
    """(suffix, label) of every scene group in ``metrics``: all, per body count, elastic, … box."""
    counts = sorted(int(m.group(1)) for k in metrics if (m := re.fullmatch(r"n_scenes_(\d+)body", k)))
    groups = [("", "all")] + [(f"_{n}body", f"{n} bodies") for n in counts]
    groups += [(f"_{g}", g) for g in ("elastic", "inelastic", "free", "box") if f"n_scenes_{g}" in metrics]
    return groups


def _group_rows(metrics: Mapping[str, float], columns) -> list[dict]:
    rows = []
    for suffix, label in metric_groups(metrics):
        row = {"scenes": label}
        row.update({c: metrics.get(c + suffix) for c in columns})
        rows.append(row)
    return rows


def definitions_markdown() -> str:
    """DESIGN §6 in a few lines, with the thresholds read from :mod:`pignn.metrics.scores`."""
    taus = ", ".join(f"{t:g}" for t in ACCURACY_TAUS)
    return f"""\
For a test scene with truth P(k), V(k) and prediction P̂(k), V̂(k), k = 1..T, err_i(k) = |P̂_i(k) − P_i(k)|
(`pignn/metrics/scores.py`, DESIGN §6).

- `accuracy@τ`: share of body-frames with err_i(k) ≤ τ r_i, pooled over all body-frames of the
  group's scenes, τ ∈ {{{taus}}}; `accuracy` is τ = {HEADLINE_TAU:g}.
- `ade_over_r`, `fde_over_r`: mean err/r over all body-frames, and over the bodies at k = T.
- `energy_error`: ε_E(k) = |E(V̂(k)) − E(V(k))| / E(V(0)), E = ½ Σ m|v|²; mean and max over scene-frames.
- `momentum_error`: ε_P(k) = |Σ m V̂(k) − Σ m V(k)| / Σ m_i |v_i(0)|; mean and max over scene-frames.
- `penetration`: δ(k) = max over pairs of (r_i + r_j − d_ij) / min(r_i, r_j) ≥ 0 of the prediction
  (walls included in a box, depth / r_i); mean and max over scene-frames.
- `energy_rate`, `momentum_rate`: share of scene-frames with ε ≤ {CONSERVATION_TOL:g}.
- `compliance`: share of scene-frames with ε_E ≤ {CONSERVATION_TOL:g}, ε_P ≤ {CONSERVATION_TOL:g}
  and δ ≤ {PENETRATION_TOL:g}.
- `valid_time`: k*/T with k* the first frame where any body's err > {VALID_TAU:g} r (1.0 if none),
  averaged over scenes.
- `n_diverged`: rollouts flagged diverged or holding non-finite values (their errors count as inf).
- Rough scenes (friction and spin, DESIGN §1): E includes ½ Σ I ω² (I = ½ m r²); `spin_accuracy`: share of
  body-frames whose rim-speed error |ω̂_i(k) − ω_i(k)| r_i is ≤ {SPIN_TOL:g} m/s (`spin_error`: its mean, m/s);
  `angular_momentum_error`: ε_L(k) = |L̂(k) − L(k)| / (Σ m_i |p_i(0) × v_i(0)| + Σ I_i |ω_i(0)|), free space only,
  `angular_momentum_rate` the share of its frames with ε_L ≤ {CONSERVATION_TOL:g}.
"""


def _relative(path, run_dir: Path) -> str:
    return Path(os.path.relpath(Path(path).resolve(), run_dir.resolve())).as_posix()


def write_report(run_dir, metrics: Mapping[str, float], figures: Mapping[str, str | Path] | None,
                 title: str, extra_sections: Mapping[str, str] | None = None) -> Path:
    """Write ``run_dir/report.md``: metric tables per scene group, figures, extra sections, definitions.

    figures: caption -> image path (PNG or GIF), embedded relative to ``run_dir``.
    extra_sections: heading -> markdown body, placed after the figures. Returns the report's path.
    """
    run_dir = Path(run_dir)
    n, n_div = metrics.get("n_scenes"), metrics.get("n_diverged")
    parts = [f"# {title}\n",
             f"{_fmt(n)} test scenes, {_fmt(n_div)} diverged. Metric names and definitions: "
             "[DESIGN §6](#definitions).\n",
             "## Accuracy (err ≤ τ r)\n", markdown_table(_group_rows(metrics, ACCURACY_COLUMNS),
                                                      ("scenes",) + ACCURACY_COLUMNS),
             "## Physics\n", markdown_table(_group_rows(metrics, PHYSICS_COLUMNS[1:]),
                                            ("scenes",) + PHYSICS_COLUMNS[1:])]
    if figures:
        parts.append("## Figures\n")
        for caption, path in figures.items():
            parts.append(f"### {caption}\n\n![{caption}]({_relative(path, run_dir)})\n")
    for heading, body in (extra_sections or {}).items():
        parts.append(f"## {heading}\n\n{body.rstrip()}\n")
    parts.append("## Definitions\n\n" + definitions_markdown())
    path = run_dir / "report.md"
    atomic_write_text(path, "\n".join(parts))
    return path


def jsonable(value):
    """``value`` as strict JSON types: numpy/torch scalars as numbers, inf and NaN as null, mappings and
    sequences element by element, anything else as its string."""
    if isinstance(value, bool) or value is None or isinstance(value, str):
        return value
    if hasattr(value, "item"):  # numpy or torch scalar
        value = value.item()
    if isinstance(value, int):
        return value
    if isinstance(value, float):
        return value if math.isfinite(value) else None  # strict JSON has no inf or NaN
    if isinstance(value, Mapping):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    return str(value)


def write_metrics_json(run_dir, metrics: Mapping[str, float]) -> Path:
    """Write ``run_dir/metrics.json`` atomically, keys sorted; inf and NaN become null (strict JSON)."""
    path = Path(run_dir) / "metrics.json"
    atomic_write_text(path, json.dumps(jsonable(dict(metrics)), indent=2, sort_keys=True, allow_nan=False) + "\n")
    return path

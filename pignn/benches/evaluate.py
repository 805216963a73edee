"""Evaluate a checkpoint on its test split and on harder suites; collect a sweep into one table.

Suites (``conf/evaluate.yaml``, DESIGN §6) are scene distributions rolled out with the exact
engine as truth: free space, pile-ups, boxes, inelastic. Beside the model each suite gets its
baselines: corrected pymunk at 100 and 1,000 substeps (on the suite's first ``baseline_scenes``
scenes: 1,000 substeps cost ~1 ms per 20-disk frame) and the chaos floor, the exact engine
started 1e-6 m off and scored like a prediction (all the suite's scenes: the exact engine is cheap).
Rough suites (friction and spin, DESIGN §1) are scored the same way, their truth the exact engine with
friction and their pymunk the corrected engine (√μ per shape), and also by spin accuracy: they get a
table and a figure of their own. Pile-ups of one family (``pileup_8/10/20``, ``rough_pileup_8/10/20``)
are also pooled into one row, ``pileup_pooled`` and ``rough_pileup_pooled`` (DESIGN §6: "pooled, and
20 alone").
"""
from __future__ import annotations

import json
import logging
import math
import re
import time
from dataclasses import fields
from pathlib import Path

import numpy as np

from ..data.sampler import SamplerConfig, sample_scenes
from ..metrics.figures import rough_suites_plot, side_by_side_gif
from ..metrics.horizon import one_step_predictions
from ..metrics.scores import SPIN_TOL, aggregate, scene_errors
from ..physics.engines import simulate
from ..reports.report import markdown_table, write_metrics_json, write_report

log = logging.getLogger(__name__)
CHAOS_OFFSET = 1e-6  # m: the perturbation that defines the chaos floor
NUDGE_TRIES = 20  # a nudge that makes disks overlap is re-drawn this often before the scene is kept as is
SUITE_COLUMNS = ("suite", "n_scenes", "accuracy", "accuracy_se", "spin_accuracy", "compliance", "energy_rate",
                 "momentum_error_max", "penetration_max", "valid_time", "chaos_floor_accuracy", "chaos_floor_valid_time",
                 "baseline_scenes", "baseline_model_accuracy", "pymunk100_accuracy", "pymunk1000_accuracy",
                 "n_diverged")
ROUGH_COLUMNS = ("suite", "n_scenes", "accuracy", "spin_accuracy", "spin_accuracy_se", "spin_error",
                 "energy_rate", "angular_momentum_error", "angular_momentum_rate", "chaos_floor_spin_accuracy",
                 "baseline_scenes", "baseline_model_accuracy", "baseline_model_spin_accuracy",
                 "pymunk100_accuracy", "pymunk100_spin_accuracy", "pymunk1000_accuracy", "pymunk1000_spin_accuracy")
ROW_KEYS = tuple(dict.fromkeys(SUITE_COLUMNS[1:] + ROUGH_COLUMNS[1:]))  # a suite row's cells, both tables
POOLED = re.compile(r"((?:rough_)?pileup)_\d+")  # pileup_8/10/20 pool into pileup_pooled, rough ones apart
# suite keys handed to SamplerConfig as they are (any field); the rest come from the model's data or the defaults
SENSITIVITY_KEYS = ("offset_", "one_step_error")  # prefixes of suite_sensitivity's columns
SAMPLER_KEYS = frozenset(f.name for f in fields(SamplerConfig))
SUITE_OWN_KEYS = frozenset({"n_scenes", "baseline_scenes", "stream"})
SUITE_STREAM = 7  # the suites' seed stream, unless a suite names its own (``stream``: the rough suites)


def suite_scenes(model_cfg: dict, suite: dict, n_scenes: int, seed: int, name: str = "suite") -> list:
    """Scenes of a suite: the model's data ranges (mass, radius, speed, restitution, body counts,
    steps, dt) in free space, each overridden by the suite's own SamplerConfig keys (``radius``,
    ``restitution``, ``box``, ``layout``, ``aim`` ...)."""
    unknown = sorted(set(suite) - SAMPLER_KEYS - SUITE_OWN_KEYS)
    if unknown:
        known = ", ".join(sorted(SAMPLER_KEYS | SUITE_OWN_KEYS))
        raise ValueError(f"suites.{name}: unknown key '{unknown[0]}' (known: {known})")
    d = model_cfg["data"]
    base = {k: d[k] for k in ("n_bodies", "mass", "radius", "speed", "restitution", "steps", "dt")}
    spec = {**base, **{k: v for k, v in suite.items() if k in SAMPLER_KEYS}}
    spec = {k: tuple(v) if isinstance(v, list) else v for k, v in spec.items()}
    return sample_scenes(SamplerConfig(**spec), n_scenes, [seed, int(suite.get("stream", SUITE_STREAM))])


def chaos_floor(scenes, truths, offset: float = CHAOS_OFFSET) -> dict:
    """§6 metrics (``accuracy``, ``valid_time`` ...) of the exact engine started ``offset`` m off (each
    coordinate N(0, offset²)): at CHAOS_OFFSET, the best any approximate method can do."""
    rng = np.random.default_rng(0)
    nudged = []
    for s in scenes:
        for _ in range(NUDGE_TRIES):
            try:
                nudged.append(s.with_state(s.positions + rng.normal(0, offset, s.positions.shape),
                                             s.velocities))
                break
            except ValueError:
                continue
        else:
            nudged.append(s)
    return aggregate(scenes, truths, simulate(nudged, None, "exact"))


def suite_baselines(scenes, truths, preds, n_baseline: int, substeps: tuple) -> dict:
    """The chaos floor on every scene; corrected pymunk at each ``substeps`` (and the model again,
    for a like-for-like column) on the first ``n_baseline`` scenes."""
    floor = chaos_floor(scenes, truths)
    out = {"chaos_floor_accuracy": floor["accuracy"], "chaos_floor_valid_time": floor["valid_time"]}
    head, head_truths = scenes[:n_baseline], truths[:n_baseline]
    out["baseline_scenes"] = len(head)
    scores = {"chaos_floor": floor, "baseline_model": aggregate(head, head_truths, preds[:n_baseline])}
    out["baseline_model_accuracy"] = scores["baseline_model"]["accuracy"]
    for k in substeps:  # the corrected engine: a rough scene's μ goes to its shapes as √μ (pymunk multiplies)
        scores[f"pymunk{int(k)}"] = aggregate(head, head_truths, simulate(head, None, "pymunk", substeps=int(k)))
        out[f"pymunk{int(k)}_accuracy"] = scores[f"pymunk{int(k)}"]["accuracy"]
    out.update({f"{name}_spin_accuracy": m["spin_accuracy"] for name, m in scores.items() if "spin_accuracy" in m})
    return out


def suite_sensitivity(model, scenes, truths, offsets: tuple) -> dict:
    """How much error a suite forgives, beside how much the model makes: the exact engine started δ m off
    for each δ of ``offsets`` (``offset_δ_accuracy``), and the model's position error one step from the
    true state, over every frame (``one_step_error_{median,mean,p90}_mm``)."""
    out = {f"offset_{delta:g}_accuracy": chaos_floor(scenes, truths, delta)["accuracy"] for delta in offsets}
    errors = [np.linalg.norm(p.positions[1] - t.positions[k + 1], axis=-1)
              for k, preds in one_step_predictions(model, scenes, truths, len(truths[0].positions) - 1)
              for t, p in zip(truths, preds)]
    errors = 1e3 * np.concatenate(errors)
    out.update({"one_step_error_median_mm": float(np.median(errors)), "one_step_error_mean_mm": float(errors.mean()),
                "one_step_error_p90_mm": float(np.percentile(errors, 90))})
    return out


def evaluate_suites(model, model_cfg: dict, suites: dict, n_scenes: int, seed: int, baselines: bool = True,
                    baseline_scenes: int = 50, baseline_substeps: tuple = (100, 1000),
                    figures: dict | None = None, run_dir: Path | None = None,
                    sensitivity: tuple = ()) -> tuple[dict, list]:
    """Every suite against the exact engine, then each pile-up family pooled (``pileup_pooled/*``,
    ``rough_pileup_pooled/*``); with ``figures`` and ``run_dir``, the first scene of the largest
    pile-up suite, smooth and rough, animated side by side (exact | model | pymunk 100) and the rough
    suites drawn (:func:`pignn.metrics.figures.rough_suites_plot`) into ``figures``; with
    ``sensitivity`` offsets (m), :func:`suite_sensitivity` too."""
    metrics, rows, pools, spin_errors = {}, [], {}, {}
    drawing = figures is not None and run_dir is not None
    animate = animated_suites(suites) if drawing else set()
    for name, suite in suites.items():
        t0 = time.perf_counter()
        suite = suite or {}
        scenes = suite_scenes(model_cfg, suite, int(suite.get("n_scenes", n_scenes)), seed, name)
        truths = simulate(scenes, None, "exact")
        preds = model.rollout(scenes)
        m = aggregate(scenes, truths, preds)
        if baselines:
            m.update(suite_baselines(scenes, truths, preds, int(suite.get("baseline_scenes", baseline_scenes)),
                                     tuple(baseline_substeps)))
        if sensitivity:
            m.update(suite_sensitivity(model, scenes, truths, tuple(sensitivity)))
        metrics.update({f"{name}/{k}": v for k, v in m.items()})
        if family := POOLED.fullmatch(name):
            pools.setdefault(family.group(1), []).append((scenes, truths, preds))
        if "spin_accuracy" in m:  # rough: the rim-speed error |ω̂ − ω| r (T, N) of each rough scene, for the figure
            errors = (scene_errors(*a).get("spin_err") for a in zip(scenes, truths, preds))
            spin_errors[name] = [e for e in errors if e is not None]
        if name in animate:
            figures.update(animate_suite(name, scenes[0], truths[0], preds[0], Path(run_dir)))
        rows.append({"suite": name, **{k: m.get(k) for k in ROW_KEYS},
                     **{k: v for k, v in m.items() if k.startswith(SENSITIVITY_KEYS)}})
        spin = f", spin accuracy {m['spin_accuracy']:.4f}" if "spin_accuracy" in m else ""
        log.info("suite %s: accuracy %.4f%s (%.1f s)", name, m["accuracy"], spin, time.perf_counter() - t0)
    for family, parts in sorted(pools.items()):
        if len(parts) > 1:
            scenes, truths, preds = ([x for part in parts for x in part[k]] for k in range(3))
            m = aggregate(scenes, truths, preds)
            metrics.update({f"{family}_pooled/{k}": v for k, v in m.items()})
            rows.append({"suite": f"{family}_pooled", **{k: m.get(k) for k in ROW_KEYS}})
    if drawing and spin_errors:
        figures["Rough suites: accuracy and spin accuracy per suite, rim-speed error over the rollout"] = \
            rough_suites_plot(rows, spin_errors, Path(run_dir) / "figures" / "rough_suites.png")
    return metrics, rows


def animated_suites(suites: dict) -> set:
    """The pile-up suite with the most bodies, smooth (``pileup*``) and rough (``rough_pileup*``): the
    ones :func:`animate_suite` draws."""
    chosen = set()
    for prefix in ("pileup", "rough_pileup"):
        piles = [n for n in suites if n.startswith(prefix)]
        if piles:
            chosen.add(max(piles, key=lambda n: max((suites[n] or {}).get("n_bodies", [0]))))
    return chosen


def animate_suite(name: str, scene, truth, pred, run_dir: Path) -> dict:
    """{caption: GIF} of one suite scene side by side: exact | model | corrected pymunk at 100 substeps;
    in a rough scene each disk's radius line turns with its angle."""
    rough = truth.angular_velocities is not None
    caption = (f"{'Rough pile-up' if rough else 'Pile-up'} ({name}, scene 0): exact engine, this model, "
               "pymunk at 100 substeps" + ("; each disk's radius line turns with its spin" if rough else ""))
    rollouts = {"exact engine": truth, "this model": pred, "pymunk, 100 substeps": simulate(scene, None, "pymunk")}
    return {caption: side_by_side_gif(scene, rollouts, run_dir / "figures" / f"{name}.gif")}


def suites_section(rows: list, baselines: bool) -> str:
    """The suite table, with a line that says which scenes each baseline column was scored on, and
    the sensitivity table where there is one."""
    note = ("\n`chaos_floor_*`: the exact engine started 1e-6 m off, on all the suite's scenes. "
            "`pymunk*_accuracy` (corrected pymunk at that many substeps per frame) and "
            "`baseline_model_accuracy` (the model again) are scored on the suite's first "
            "`baseline_scenes` scenes only.\n") if baselines else ""
    if any(r["suite"].endswith("_pooled") for r in rows):
        note += ("\n`pileup_pooled` (`rough_pileup_pooled`): the smooth (rough) pile-up suites' scenes pooled, "
                 "every body-frame counted once; no baselines.\n")
    extra = [k for k in (rows[0] if rows else {}) if k.startswith(SENSITIVITY_KEYS)]
    if extra:
        note += ("\nSensitivity: `offset_δ_accuracy` is the exact engine started δ m off (each coordinate "
                 "N(0, δ²)); `one_step_error_*` the model's position error one step from the true state, "
                 "over every frame.\n\n" + markdown_table(rows, ("suite", "accuracy", *extra)) + "\n")
    return markdown_table(rows, SUITE_COLUMNS) + note


def rough_section(rows: list, baselines: bool) -> str:
    """The rough suites' table (the rows with a ``spin_accuracy``), or "" where there are none."""
    rough = [r for r in rows if r.get("spin_accuracy") is not None]
    if not rough:
        return ""
    columns = [c for c in ROUGH_COLUMNS if baselines or not c.startswith(("chaos_floor", "baseline", "pymunk"))]
    note = (f"\nRough disks (DESIGN §1): friction μ and spin ω; truth is the exact engine with friction. "
            f"`spin_accuracy`: share of body-frames whose rim-speed error |ω̂ − ω| r is ≤ {SPIN_TOL:g} m/s "
            "(`spin_error`: its mean, m/s); `angular_momentum_*`: ε_L, free-space scenes only.")
    if baselines:
        note += (" pymunk is the corrected engine (each shape's friction √μ, since pymunk multiplies the two), "
                 "scored on the suite's first `baseline_scenes` scenes like the model's `baseline_model_*`.")
    return markdown_table(rough, columns) + note + "\n"


def evaluate_checkpoint(checkpoint, run_dir: Path, suites: dict, n_scenes: int, seed: int,
                        test_split: bool = True, correction: bool | None = None, baselines: bool = True,
                        baseline_scenes: int = 50, baseline_substeps: tuple = (100, 1000),
                        test_data: dict | None = None, horizon: bool = False,
                        observed: dict | None = None, sensitivity: tuple = ()) -> dict:
    """The checkpoint's test split and suites (and, with ``observed`` = {methods, scenes}, the observed suite
    of pignn.identify, which does not use the checkpoint); metrics.json and report.md in ``run_dir``."""
    from ..model.checkpoint import load_model

    if baselines and (isinstance(baseline_scenes, bool) or int(baseline_scenes) < 1):
        raise ValueError(f"evaluate: 'baseline_scenes' must be a positive integer, got {baseline_scenes!r}")
    if any(isinstance(d, bool) or not isinstance(d, (int, float)) or not d > 0 for d in sensitivity):
        raise ValueError(f"evaluate: 'sensitivity' must be a list of offsets > 0 m, got {list(sensitivity)!r}")
    model = load_model(checkpoint, correction=correction)  # None: as the checkpoint says
    cfg = model.config
    metrics, figures, sections = {}, {}, {}
    if test_split:
        metrics.update(_test_split_metrics(model, cfg, run_dir, figures, sections, test_data, horizon))
    suite_metrics, rows = evaluate_suites(model, cfg, suites, n_scenes, seed, baselines, baseline_scenes,
                                          baseline_substeps, figures, run_dir, sensitivity)
    metrics.update(suite_metrics)
    if suites:
        sections["Suites (exact engine as truth)"] = suites_section(rows, baselines)
        if rough := rough_section(rows, baselines):
            sections["Rough suites (friction and spin, exact engine as truth)"] = rough
    if observed is not None:
        observed_metrics, sections["Observed suite (pignn.identify.evaluate)"] = observed_suite(observed, run_dir)
        metrics.update(observed_metrics)
    metrics["checkpoint"] = str(model.path)
    metrics["correction"] = bool(model.simulator.correction)
    write_metrics_json(run_dir, metrics)
    write_report(run_dir, metrics, figures, f"pignn evaluation: {Path(model.path).name}", sections)
    return metrics


def observed_suite(options: dict, run_dir: Path) -> tuple[dict, str]:
    """The observed suite's table (DESIGN §6 "observed") as metrics ``observed/METHOD/sigmaS/NAME`` and
    markdown, also written to ``observed.md``; the learned rows use the shipped identify checkpoint."""
    from ..identify.evaluate import evaluate as evaluate_observed, markdown as observed_markdown
    from ..physics.scene import atomic_write_text

    table = evaluate_observed(options["methods"], options.get("scenes"))
    text = observed_markdown(table)
    atomic_write_text(Path(run_dir) / "observed.md", text + "\n")
    metrics = {f"observed/{method}/sigma{sigma:g}/{name}": value for method, row in table.items()
               for sigma, cell in row.items() for name, value in cell.items()}
    return metrics, text


def _test_split_metrics(model, cfg, run_dir, figures, sections, test_data: dict | None = None,
                        horizon: bool = False) -> dict:
    """The checkpoint's own test split, or another (``test_data``: overrides of its data config);
    generated if the cache is not there. ``horizon``: also the rates by rollout frame and one step
    from the truth (metrics/horizon.py)."""
    from ..data.dataset import RENAMED_KEYS, RolloutDataset, data_to_scene, data_to_truth, ensure_dataset
    from ..metrics.figures import accuracy_by_bodies_plot, conservation_plot, error_growth_plot, error_histogram
    from .baselines import baseline_rows

    # a checkpoint's worker counts change nothing here, and older ones name them the old way (no warning)
    data_cfg = {k: v for k, v in {**cfg["data"], **(test_data or {})}.items() if k not in RENAMED_KEYS}
    folder = ensure_dataset(data_cfg)
    data = list(RolloutDataset(folder, "test"))
    dt = float(cfg["data"]["dt"])
    scenes = [data_to_scene(d, dt, source=f"test[{k}]") for k, d in enumerate(data)]
    truths = [data_to_truth(d, dt) for d in data]
    t0 = time.perf_counter()
    preds = model.rollout(scenes)
    seconds = time.perf_counter() - t0
    m = aggregate(scenes, truths, preds)
    fig = Path(run_dir) / "figures"
    fig.mkdir(parents=True, exist_ok=True)
    figures["Accuracy by body count"] = accuracy_by_bodies_plot(m, fig / "accuracy_by_bodies.png")
    figures["Energy and momentum error"] = conservation_plot(scenes, truths, preds, fig / "conservation.png")
    figures["Error growth"] = error_growth_plot(scenes, truths, preds, fig / "error_growth.png")
    figures["Final error distribution"] = error_histogram(scenes, truths, preds, fig / "error_hist.png")
    sections["Against baselines (test split)"] = markdown_table(
        baseline_rows(scenes, truths, preds, seconds, model.simulator),
        ("method", "accuracy", "compliance", "energy_rate", "momentum_error", "ms_per_scene"))
    if horizon:
        from ..metrics.horizon import horizon_metrics, horizon_section

        by_horizon = horizon_metrics(model, scenes, truths, preds)
        sections["Physics rates by horizon (test split)"] = horizon_section(by_horizon)
        m = {**m, **by_horizon}
    return m


# --- sweeps ------------------------------------------------------------------------------

SWEEP_METRICS = ("accuracy", "spin_accuracy", "compliance", "energy_rate", "momentum_error", "accuracy_5body")
# per suite of sweep_suites, as SUITE/accuracy ...; a column no job has (spins of smooth runs) is left out
SWEEP_SUITE_METRICS = ("accuracy", "spin_accuracy", "compliance")
SWEEP_CACHE = "sweep_suites.json"  # a job's suite scores, beside its metrics.json


def job_checkpoint(job: Path) -> Path:
    """The checkpoint a training job tested (checkpoints/best-*.ckpt), else its last.ckpt."""
    best = sorted((job / "checkpoints").glob("best-*.ckpt"))
    path = best[-1] if best else job / "checkpoints" / "last.ckpt"
    if not path.is_file():
        raise ValueError(f"sweep: job {job} holds no checkpoint to score on the suites (checkpoints/)")
    return path


def job_suite_metrics(job: Path, suites: dict, n_scenes: int, seed: int) -> dict:
    """``SUITE/metric`` of the job's checkpoint on each suite (exact engine, no baselines), cached in
    the job folder under a key of everything the numbers depend on (rewritten atomically)."""
    from ..model.checkpoint import load_model
    from ..physics.scene import atomic_write_text

    ckpt = job_checkpoint(job)
    key = {"suites": suites, "n_scenes": n_scenes, "seed": seed, "checkpoint": ckpt.name,
           "checkpoint_mtime_ns": ckpt.stat().st_mtime_ns}
    cache = job / SWEEP_CACHE
    if cache.is_file():
        try:
            saved = json.loads(cache.read_text())
            if saved.get("key") == key:
                return saved["metrics"]
        except (ValueError, KeyError, TypeError):
            pass  # unreadable or stale: score again
    model = load_model(ckpt)
    metrics, _ = evaluate_suites(model, model.config, suites, n_scenes, seed, baselines=False)
    atomic_write_text(cache, json.dumps({"key": key, "metrics": metrics}, indent=1))
    return metrics


def _job_order(metrics_path: Path) -> tuple:
    """Hydra's numbered job folders in launch order (2 before 10), other names after, by name."""
    name = metrics_path.parent.name
    return (0, int(name), "") if name.isdigit() else (1, 0, name)


def collect_sweep(sweep_dirs, run_dir: Path, suites: dict | None = None, n_scenes: int = 100,
                  seed: int = 0) -> list[dict]:
    """One row per variant of one or more multirun folders (jobs that differ only in seed are pooled).

    With ``suites`` every job's tested checkpoint is also scored on each suite against the exact
    engine (pile-ups: where the ablations can matter), ``n_scenes`` scenes each."""
    import yaml

    dirs = [sweep_dirs] if isinstance(sweep_dirs, (str, Path)) else list(sweep_dirs)
    suites = suites or {}
    jobs = []
    for sweep_dir in dirs:
        if not Path(sweep_dir).is_dir():
            raise ValueError(f"sweep={sweep_dir}: no such folder")
        for metrics_path in sorted(Path(sweep_dir).glob("*/metrics.json"), key=_job_order):
            job = metrics_path.parent
            overrides_file = job / ".hydra" / "overrides.yaml"
            overrides = yaml.safe_load(overrides_file.read_text()) if overrides_file.exists() else [job.name]
            overrides = [o for o in overrides if not o.startswith(("seed=", "hydra", "name="))]
            metrics = json.loads(metrics_path.read_text())
            if suites:
                metrics.update(job_suite_metrics(job, suites, n_scenes, seed))
            jobs.append((overrides, metrics))
    common = set.intersection(*(set(o) for o, _ in jobs)) if len(jobs) > 1 else set()
    groups: dict[str, list[dict]] = {}
    for overrides, metrics in jobs:  # a variant is named by what sets it apart from the rest
        variant = ", ".join(o for o in overrides if o not in common) or "default"
        groups.setdefault(variant, []).append(metrics)
    if not groups:
        raise ValueError(f"sweep={', '.join(map(str, dirs))}: holds no job folder with a metrics.json")
    columns = SWEEP_METRICS + tuple(f"{name}/{k}" for name in suites for k in SWEEP_SUITE_METRICS)
    rows = []
    for variant, runs in groups.items():
        row = {"variant": variant, "seeds": len(runs)}
        for key in columns:
            values = [r[key] for r in runs if isinstance(r.get(key), (int, float))]
            if values:
                mean, spread = float(np.mean(values)), float(np.std(values))
                row[key] = f"{mean:.4g} ± {spread:.2g}" if len(values) > 1 else f"{mean:.4g}"
                row[f"_{key}"] = (mean, spread)
        rows.append(row)
    columns = tuple(key for key in columns if any(key in row for row in rows))
    _sweep_chart(rows, list(suites), Path(run_dir) / "sweep.png")
    table = markdown_table(rows, ("variant", "seeds") + columns)
    where = ", ".join(map(str, dirs))
    note = (f"\n`SUITE/*`: each job's tested checkpoint on {n_scenes} scenes of the suite, exact engine "
            "as truth.\n") if suites else ""
    (Path(run_dir) / "sweep.md").write_text(f"# Sweep {where}\n\n{table}\n{note}\n![accuracy](sweep.png)\n")
    return rows


def _sweep_chart(rows, suite_names, path):
    """Accuracy (test split, then each suite) and compliance per variant: mean ± std over seeds as a
    point with a bar, each panel zoomed to its data (ablations differ by 0.01, not by 0.5)."""
    from matplotlib.figure import Figure
    from matplotlib.ticker import MaxNLocator

    panels = [("accuracy", "test accuracy@0.5r")] + [(f"{n}/accuracy", f"{n} accuracy@0.5r (exact)")
                                                      for n in suite_names]
    panels.append(("compliance", "test physics compliance"))
    fig = Figure(figsize=(3.2 * len(panels) + 2.5, 0.8 + 0.45 * len(rows)))
    names = [r["variant"] for r in rows]
    for k, (key, label) in enumerate(panels):
        ax = fig.add_subplot(1, len(panels), k + 1)
        means = np.array([r.get(f"_{key}", (math.nan, 0))[0] for r in rows])
        spreads = np.array([r.get(f"_{key}", (math.nan, 0))[1] for r in rows])
        ax.errorbar(means, range(len(rows)), xerr=spreads, fmt="o", color=f"C{k}", capsize=3)
        ax.set_yticks(range(len(rows)), names if k == 0 else [""] * len(rows))
        ax.set_xlabel(label)
        ax.set_ylim(len(rows) - 0.5, -0.5)
        ax.grid(axis="x", alpha=0.3)
        ax.xaxis.set_major_locator(MaxNLocator(4))
        if np.isfinite(means).any():
            lo, hi = np.nanmin(means - spreads), np.nanmax(means + spreads)
            pad = max(0.1 * (hi - lo), 0.005)
            ax.set_xlim(max(0.0, lo - pad), min(1.0, hi + pad))
    fig.tight_layout()
    fig.savefig(path, dpi=120)

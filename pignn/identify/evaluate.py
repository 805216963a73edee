"""usage: python -m pignn.identify.evaluate [scenes=K] [seed=S] [methods=naive,true_fd,true_line,fit,bound] [out=R.md]
                                        [figures=DIR]
                                        [screen=K] [starts=K] [iterations=K]

The table of issue 18 on the held-out observed suite (``conf/identify.yaml`` suite: 2, 3, 5 disks,
H = 10, every disk colliding in the window, 40 forecast frames, σ = 0 / 0.005 / 0.01 / 0.02 m):
one row per method, and per σ the forecast accuracy, the mean |e error|, the share of colliding
pairs with their mass ratio within 5 %, and the time per scene (in-process, one scene at a time).

  scenes=   scenes per body count (default: the config's scenes_per_count)
  seed=     another draw of the suite (default: the held-out seed of conf/identify.yaml)
  methods=  comma-separated rows (default: all)
  out=      also write the table (markdown) to this file
  figures=  also draw estimated against true mass ratio (fit, bound) and the error in e against σ here
"""
from __future__ import annotations

import sys
import time
from pathlib import Path

import torch

from pignn.cli.args import cli_main, parse_kv, positive_int
from pignn.physics.scene import atomic_write_text

from . import baselines
from .bound import bound_estimate
from .config import load
from .estimate import from_fit
from .fit import fit
from .score import score, summarise
from .suite import observe, observed_suite

METHODS = {  # (observation, case, index, steps, fit config) -> Estimate; the true_* rows and bound read the case
    "naive": lambda obs, case, k, steps, cfg: baselines.naive(obs, steps),
    "true_fd": lambda obs, case, k, steps, cfg: baselines.true_fd(obs, steps, case.scene.masses,
                                                                  case.scene.restitution),
    "true_line": lambda obs, case, k, steps, cfg: baselines.true_line(obs, steps, case.scene.masses,
                                                                      case.scene.restitution),
    "fit": lambda obs, case, k, steps, cfg: from_fit(obs, fit(obs, cfg), steps),
    "bound": lambda obs, case, k, steps, cfg: bound_estimate(obs, case, steps, cfg.seed, k),
}
LABELS = {"naive": "finite-difference velocity, m ∝ r², e = 1",
          "true_fd": "true m and e, finite-difference velocity",
          "true_line": "true m and e, line through the last contact-free frames",
          "fit": "fit (LM, Jacobian through resolve_frame)",
          "bound": "linearised Cramér–Rao draw (reads the truth: a reference)"}


def evaluate(methods=tuple(METHODS), scenes: int | None = None, progress: bool = False, seed: int | None = None,
             rows: dict | None = None, **fit_settings) -> dict:
    """{method: {σ: {accuracy, e_error, pairs_within_5pct, seconds_per_scene}}} on the held-out suite
    (or, with ``seed``, another draw of it: tune there, report on the held-out one). A ``rows`` dict
    is filled with the per-case scores, {method: {σ: [row, ...]}}, for the figures."""
    from tqdm import tqdm

    changes = {k: v for k, v in (("scenes_per_count", scenes), ("seed", seed)) if v is not None}
    suite_cfg = load("suite", **changes)
    fit_cfg = load("fit", **fit_settings)
    cases = observed_suite(suite_cfg)
    table = {m: {} for m in methods}
    for sigma in suite_cfg.noise:
        observations = [observe(c, sigma, suite_cfg.seed, k) for k, c in enumerate(cases)]
        for method in methods:
            start, kept = time.perf_counter(), []
            for k, (obs, case) in enumerate(tqdm(list(zip(observations, cases)), desc=f"{method} σ={sigma:g}",
                                                 disable=not progress, file=sys.stderr)):
                kept.append(score(case, METHODS[method](obs, case, k, suite_cfg.steps, fit_cfg), suite_cfg.steps))
            table[method][sigma] = {**summarise(kept), "seconds_per_scene": (time.perf_counter() - start) / len(cases)}
            if rows is not None:
                rows.setdefault(method, {})[sigma] = kept
    return table


def markdown(table: dict) -> str:
    """Rows = methods; per σ one cell 'accuracy / e error / pairs within 5 % / ms per scene'."""
    sigmas = list(next(iter(table.values())))
    head = "| method | " + " | ".join(f"σ = {s:g} m" for s in sigmas) + " |"
    lines = [head, "|---" * (len(sigmas) + 1) + "|"]
    for method, row in table.items():
        cells = [f"{c['accuracy']:.3f} / {c['e_error']:.3f} / {100 * c['pairs_within_5pct']:.0f} % / "
                 f"{1e3 * c['seconds_per_scene']:.0f} ms" for c in row.values()]
        lines.append(f"| {LABELS.get(method, method)} | " + " | ".join(cells) + " |")
    return "\n".join(lines + ["", "cell: forecast accuracy / mean |e error| / colliding pairs with mass ratio within "
                              "5 % / time per scene (in-process, one scene at a time)"])


def _methods(raw: str) -> tuple:
    names = tuple(raw.split(","))
    unknown = [m for m in names if m not in METHODS]
    if unknown:
        raise ValueError(f"unknown method {unknown[0]!r} (methods: {', '.join(METHODS)})")
    return names


@cli_main(prog="pignn.identify.evaluate")
def main(argv: list[str]) -> int:
    args = parse_kv(argv, {"scenes": positive_int, "methods": _methods, "out": Path, "figures": Path, "seed": int,
                           "screen": positive_int, "starts": positive_int, "iterations": positive_int})
    torch.set_num_threads(1)  # small tensors: threads only add contention
    budget = {k: args[k] for k in ("screen", "starts", "iterations") if k in args}
    rows: dict = {}
    table = evaluate(args.get("methods", tuple(METHODS)), args.get("scenes"), sys.stderr.isatty(), args.get("seed"),
                     rows, **budget)
    text = markdown(table)
    print(text)
    if "out" in args:
        atomic_write_text(args["out"], text + "\n")
    if "figures" in args:
        from .figures import e_error_plot, mass_ratio_plot

        for method in [m for m in ("fit", "bound") if m in rows]:
            mass_ratio_plot(rows[method], args["figures"] / f"mass_ratio_{method}.png", method)
        e_error_plot({m: rows[m] for m in rows if m in ("naive", "fit", "bound")},
                     args["figures"] / "e_error.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())

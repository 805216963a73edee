"""usage: python -m pignn.identify.evaluate [scenes=K] [seed=S] [methods=[naive,...,bound]] [out=R.md]
                                        [figures=DIR] [checkpoint=PATH] [refine=K] [rotations=K]
                                        [screen=K] [starts=K] [iterations=K]

The observed-scene table on the held-out observed suite (``conf/identify.yaml`` suite: 2, 3, 5 disks,
H = 10, every disk colliding in the window, 40 forecast frames, σ = 0 / 0.005 / 0.01 / 0.02 m):
one row per method, and per σ the forecast accuracy, the mean |e error|, the share of colliding
pairs with their mass ratio within 5 %, and the time per scene in-process (the learned rows read every
scene of a σ in one batched call, timed as the best of 3 runs; the others run one scene at a time, once).

  scenes=   scenes per body count (default: the config's scenes_per_count)
  seed=     another draw of the suite (default: the held-out seed of conf/identify.yaml)
  methods=  a list of rows, methods=[naive,fit] (default: all): naive, true_fd, true_line, learned,
            learned_refine, fit, bound
  out=      also write the table (markdown) to this file
  figures=  also draw estimated against true mass ratio (learned, learned_refine, fit, bound), the error
            in e against σ, and (with the learned row) forecast.gif: one 3-disk scene at σ = 0.01 m
  checkpoint=  the identify checkpoint of the learned rows (default: pignn/pretrained/identify.ckpt)
  refine=   LM iterations of the learned_refine row (default DEFAULT_REFINE = 2)
  rotations=   the learned rows' looks a pass (default: conf/identify.yaml's learned.rotations)
  screen=, starts=, iterations=   the fit row's budget (default: conf/identify.yaml)

Arguments follow Hydra's override grammar (conf/cli/identify_evaluate.yaml); no run folder is written.
"""
from __future__ import annotations

import sys
import time
from pathlib import Path

import torch

from pignn.cli import values
from pignn.cli.hydra_app import command
from pignn.physics.scene import atomic_write_text

from . import baselines
from .bound import bound_estimate
from .config import load
from .estimate import from_fit
from .fit import fit
from .score import score, summarise
from .suite import observe, observed_suite

PER_SCENE = {  # (observation, case, index, steps, fit config) -> Estimate; the true_* rows and bound read the case
    "naive": lambda obs, case, k, steps, cfg: baselines.naive(obs, steps),
    "true_fd": lambda obs, case, k, steps, cfg: baselines.true_fd(obs, steps, case.scene.masses,
                                                                  case.scene.restitution),
    "true_line": lambda obs, case, k, steps, cfg: baselines.true_line(obs, steps, case.scene.masses,
                                                                      case.scene.restitution),
    "fit": lambda obs, case, k, steps, cfg: from_fit(obs, fit(obs, cfg), steps),
    "bound": lambda obs, case, k, steps, cfg: bound_estimate(obs, case, steps, cfg.seed, k),
}
BATCHED = ("learned", "learned_refine")  # every window of a σ in one call (the network reads them in one pass)
BATCHED_REPEATS = 3  # a batched row is timed as the best of this many runs (a few seconds each; one run is
# at the mercy of a shared machine: 4.4 to 9.7 ms a scene for the learned row in one run, 4.0 to 5.0 at best of 3)
METHODS = ("naive", "true_fd", "true_line", "learned", "learned_refine", "fit", "bound")
# LM iterations of the learned_refine row. Dev draw seed=2000 (σ = 0 / 0.005 / 0.01 / 0.02), against the fit's
# 0.977 / 0.933 / 0.889 / 0.727 at 772–904 ms a scene: K = 2 0.970 / 0.932 / 0.891 / 0.777 at 19–24 ms, K = 5
# 0.977 / 0.939 / 0.901 / 0.770 at 29–37 ms; both within 0.01 of the fit at every σ, K = 2 the faster
DEFAULT_REFINE = 2
LABELS = {"naive": "finite-difference velocity, m ∝ r², e = 1",
          "true_fd": "true m and e, finite-difference velocity",
          "true_line": "true m and e, the state read off the window (starts.last_state)",
          "learned": "learned (GNN passes, each one batched call)",
          "learned_refine": "learned + refine (LM from the learned guess, batched; restarts and gate)",
          "fit": "fit (LM, Jacobian through resolve_frame)",
          "bound": "linearised Cramér–Rao draw (reads the truth: a reference)"}


def _run_method(method: str, observations, cases, steps: int, cfg, learned: dict, progress: bool) -> list:
    """The estimates of one row for every window of one σ."""
    if method in BATCHED:
        from .learned import learned_estimates

        k = learned["refine"] if method == "learned_refine" else 0
        return learned_estimates(observations, steps, refine_iterations=k, net=learned["net"], tol=cfg.tol,
                                 rotations=learned["rotations"])
    from tqdm import tqdm

    pairs = list(zip(observations, cases))
    return [PER_SCENE[method](obs, case, k, steps, cfg)
            for k, (obs, case) in enumerate(tqdm(pairs, desc=method, disable=not progress, file=sys.stderr))]


def evaluate(methods=METHODS, scenes: int | None = None, progress: bool = False, seed: int | None = None,
             rows: dict | None = None, checkpoint=None, refine: int = DEFAULT_REFINE, rotations: int | None = None,
             **fit_settings) -> dict:
    """{method: {σ: {accuracy, e_error, pairs_within_5pct, seconds_per_scene}}} on the held-out suite
    (or, with ``seed``, another draw of it: tune there, report on the held-out one). A ``rows`` dict
    is filled with the per-case scores, {method: {σ: [row, ...]}}, for the figures."""
    changes = {k: v for k, v in (("scenes_per_count", scenes), ("seed", seed)) if v is not None}
    suite_cfg = load("suite", **changes)
    fit_cfg = load("fit", **fit_settings)
    learned = {"refine": refine, "net": None, "rotations": rotations}
    if any(m in BATCHED for m in methods):
        from .learned import load_identifier

        learned["net"] = load_identifier(checkpoint)  # loaded once, outside the timed rows
    cases = observed_suite(suite_cfg)
    table = {m: {} for m in methods}
    for sigma in suite_cfg.noise:
        observations = [observe(c, sigma, suite_cfg.seed, k) for k, c in enumerate(cases)]
        for method in methods:
            seconds = float("inf")
            for _ in range(BATCHED_REPEATS if method in BATCHED else 1):  # deterministic: the same estimates
                start = time.perf_counter()
                estimates = _run_method(method, observations, cases, suite_cfg.steps, fit_cfg, learned, progress)
                seconds = min(seconds, (time.perf_counter() - start) / len(cases))
            kept = [score(case, est, suite_cfg.steps) for case, est in zip(cases, estimates)]
            table[method][sigma] = {**summarise(kept), "seconds_per_scene": seconds}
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
                 f"{_ms(c['seconds_per_scene'])} ms" for c in row.values()]
        lines.append(f"| {LABELS.get(method, method)} | " + " | ".join(cells) + " |")
    return "\n".join(lines + ["", "cell: forecast accuracy / mean |e error| / colliding pairs with mass ratio within "
                              "5 % / time per scene in-process (learned rows: every scene of a σ in one batched "
                              f"call, best of {BATCHED_REPEATS} runs; the others one scene at a time, one run)"])


def _ms(seconds: float) -> str:
    ms = 1e3 * seconds
    return f"{ms:.1f}" if ms < 10 else f"{ms:.0f}"


def _methods(value) -> tuple:
    """``methods=[naive,fit]`` (or one name); None: every method."""
    if value is None:
        return METHODS
    names = tuple(value) if isinstance(value, list) else (value,)
    unknown = [m for m in names if m not in METHODS]
    if unknown or not names:
        raise ValueError(f"methods: unknown method {unknown[0] if unknown else '[]'!r} (methods: {', '.join(METHODS)})")
    return names


@command("pignn.identify.evaluate", "identify_evaluate", usage=__doc__)
def main(args: dict) -> None:
    counts = {k: values.positive_int(k, args[k]) for k in ("scenes", "refine", "rotations", "screen", "starts",
                                                           "iterations")}
    methods, seed = _methods(args["methods"]), values.integer("seed", args["seed"])
    out, figures, checkpoint = (values.path(k, args[k]) for k in ("out", "figures", "checkpoint"))
    torch.set_num_threads(1)  # small tensors: threads only add contention
    budget = {k: counts[k] for k in ("screen", "starts", "iterations") if counts[k] is not None}
    refine = DEFAULT_REFINE if counts["refine"] is None else counts["refine"]
    rows: dict = {}
    table = evaluate(methods, counts["scenes"], sys.stderr.isatty(), seed, rows, checkpoint, refine,
                     counts["rotations"], **budget)
    text = markdown(table)
    print(text)
    if out is not None:
        atomic_write_text(out, text + "\n")
    if figures is not None:
        draw_figures(rows, figures, checkpoint, seed)


GIF_CASE, GIF_SIGMA = 20, 0.01  # the first 3-disk case of the suite, at the middle noise


def draw_figures(rows: dict, folder: Path, checkpoint=None, seed: int | None = None) -> None:
    """Mass-ratio scatter per method, e error against σ, and (with the learned row) its forecast GIF of GIF_CASE."""
    from .figures import e_error_plot, forecast_gif, mass_ratio_plot
    from .learned import learned_estimates

    for method in [m for m in ("learned", "learned_refine", "fit", "bound") if m in rows]:
        mass_ratio_plot(rows[method], folder / f"mass_ratio_{method}.png", method)
    e_error_plot({m: rows[m] for m in rows if m != "true_fd" and m != "true_line"}, folder / "e_error.png")
    if "learned" not in rows:
        return
    suite_cfg = load("suite", **({} if seed is None else {"seed": seed}))
    cases = observed_suite(suite_cfg)
    k = min(GIF_CASE, len(cases) - 1)
    obs = observe(cases[k], GIF_SIGMA, suite_cfg.seed, k)
    forecast_gif(cases[k], obs, learned_estimates([obs], suite_cfg.steps, checkpoint)[0], folder / "forecast.gif")


if __name__ == "__main__":
    sys.exit(main())

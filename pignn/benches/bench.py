"""Speed against error (DESIGN §6 "speed"): every method on the same seeded scenes, side by side.

``run_bench(cfg, out_dir)`` takes the plain dict of ``conf/bench.yaml`` and writes
``bench.md`` (table + a verdict computed from the numbers), ``bench.json`` and ``pareto.png``.

- truth: the exact engine on the bench scenes; ``accuracy`` is DESIGN §6 accuracy@0.5 via
  :func:`pignn.metrics.scores.aggregate`, over all ``n_scenes`` scenes; on rough scenes (friction
  and spin: ``bench_scenes=rough_aimed|rough_pileup|rough_box``) every row also has its
  ``spin_accuracy`` (rim-speed error ≤ SPIN_TOL), and pymunk gets the scene's friction;
- scene-frames/s: scenes × steps / wall time. Batched methods (the GNN, the frame solver, constant velocity):
  one call on B scenes (bench scenes replicated past ``n_scenes``), best of ``repeats`` after
  a warm-up. Sequential ones (the engines, and every batch-1 row): each scene rolled alone,
  best of ``repeats`` per scene, summed;
- latency (batch-1 rows only): that sequential wall time per frame of one scene;
- ratio: scene-frames/s over that of the fastest corrected-pymunk row whose accuracy is at
  least this row's (— where none is that accurate).
Wall times are end to end: scene → trajectory, graph building and array conversion included.
"""
from __future__ import annotations

import json
import time
import warnings
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from ..data.sampler import SamplerConfig, sample_scenes
from ..metrics.scores import HEADLINE_TAU, SPIN_TOL, aggregate
from ..physics.engines import engine_runner, simulate
from ..physics.scene import atomic_write_text


@dataclass
class Variant:
    """One GNN to bench: ``sim`` a LearnedSimulator; ``info`` what it is (path, config)."""

    name: str
    sim: object
    trained: bool
    info: dict = field(default_factory=dict)


def run_bench(cfg: dict, out_dir, variants: list[Variant] | None = None) -> dict:
    """Run the speed suite of ``cfg`` and write its files into ``out_dir``; returns the result dict.

    ``variants``: GNNs to bench instead of those the config names (tests pass a tiny one).
    """
    _check(cfg)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    threads = torch.get_num_threads()
    torch.set_num_threads(int(cfg["threads"]))
    try:
        skipped: list[str] = []
        if variants is None:
            variants, skipped = load_variants(cfg)
        scenes = bench_scenes(cfg)
        exact = engine_runner({"engine": "exact"})
        truths = [exact(s, int(cfg["steps"])) for s in scenes]
        rows = []
        for name, spec in cfg["engines"].items():
            rows.append(measure_engine(name, spec, scenes, truths, cfg))
            if spec["engine"] == "solver":  # a batched engine: one call on B scenes too
                rows += measure_solver_batches(rows[-1], scenes, cfg)
        rows += measure_constant_velocity(scenes, truths, cfg)
        devices, not_measured = gnn_devices(cfg)
        for v in variants:
            for device in devices:
                rows += measure_gnn(v, device, scenes, truths, cfg)
        add_ratios(rows)
    finally:
        torch.set_num_threads(threads)
    verdict, targets = summarise(rows, variants, cfg)
    result = {"config": cfg, "rows": rows, "targets": targets, "verdict": verdict,
              "variants": [_variant_info(v) for v in variants],
              "not_measured": not_measured + skipped, "markdown_table": markdown(rows)}
    _write(result, out_dir)
    return result


def _check(cfg: dict) -> None:
    for key in ("seed", "n_scenes", "n_bodies", "steps", "batch_sizes", "repeats", "engines", "device"):
        if key not in cfg:
            raise ValueError(f"bench config: missing key '{key}'")
    for key in ("n_scenes", "steps", "repeats", "latency_scenes", "timing_scenes"):
        if int(cfg.get(key, 1)) < 1:
            raise ValueError(f"bench config: '{key}' must be >= 1, got {cfg[key]}")
    if not cfg["batch_sizes"] or any(int(b) < 1 for b in cfg["batch_sizes"]):
        raise ValueError(f"bench config: 'batch_sizes' must be positive integers, got {cfg['batch_sizes']}")
    if cfg["device"] not in ("cpu", "cuda"):
        raise ValueError(f"bench config: 'device' must be cpu or cuda, got {cfg['device']!r}")
    if cfg["device"] == "cuda" and not torch.cuda.is_available():
        raise ValueError("bench config: device=cuda but no CUDA device is available")
    for name, spec in cfg["engines"].items():
        if spec.get("engine") not in ENGINE_KINDS:
            raise ValueError(f"bench config: engines.{name}.engine must be one of {', '.join(ENGINE_KINDS)}")


ENGINE_KINDS = ("exact", "solver", "pymunk")
EXACT_ENGINES = ("exact", "solver")  # the truth, and the frame solver that equals it to round-off: no approximations
SUITE_ONLY = ("n_bodies", "n_scenes", "baseline_scenes", "stream")  # a suite's keys that the bench sets itself


def bench_scenes(cfg: dict) -> list:
    """The seeded bench scenes: the sampler of DESIGN §1 with ``n_bodies`` bodies and the scene
    set's overrides (``sampler``: layout, box, radius, restitution, aim, friction, spin, mixture;
    conf/bench_scenes/). A suite's ``stream`` is no sampler field: the scenes come from
    ``[seed, stream]`` then, as pignn.evaluate draws that suite (else from ``seed``)."""
    d = cfg.get("data", {})
    ranges = {key: d.get(key, getattr(SamplerConfig, key)) for key in ("mass", "radius", "speed")}
    sampler = cfg.get("sampler") or {}
    over = {k: tuple(v) if isinstance(v, list) else v for k, v in sampler.items() if k not in SUITE_ONLY}
    config = SamplerConfig(n_bodies=tuple(cfg["n_bodies"]), steps=int(cfg["steps"]), dt=float(d.get("dt", 0.1)),
                           **{k: tuple(v) for k, v in ranges.items()} | over)
    seed = int(cfg["seed"]) if sampler.get("stream") is None else [int(cfg["seed"]), int(sampler["stream"])]
    return sample_scenes(config, int(cfg["n_scenes"]), seed=seed)


def scene_set_label(cfg: dict) -> str:
    over = cfg.get("sampler") or {}
    kind = {"pileup": "pile-up", "aimed": "aimed"}.get(over.get("layout"), "boxed" if over.get("box") else "free-space")
    rough = "rough " if over.get("friction") is not None or over.get("spin") else ""
    extra = ", ".join(_label_part(k, v) for k, v in over.items() if k != "layout" and k not in SUITE_ONLY)
    stream = f", seed stream {over['stream']}" if over.get("stream") is not None else ""
    return (f"{rough}{kind} scenes of {'/'.join(map(str, cfg['n_bodies']))} bodies"
            + (f" ({extra}{stream})" if extra or stream else ""))


def _label_part(key: str, value) -> str:
    """``key value``; a mixture as its components, ``40 %: restitution [1.0, 1.0]``."""
    if key != "mixture":
        return f"{key} {value}"
    parts = [f"{100 * float(c['share']):g} %: " + " ".join(f"{k} {v}" for k, v in c.items() if k != "share")
             if isinstance(c, dict) else str(c) for c in value]
    return f"mixture ({'; '.join(parts)})"


# --- the GNN variants -------------------------------------------------------------------
def load_variants(cfg: dict) -> tuple[list[Variant], list[str]]:
    """The checkpoints of ``cfg`` (and the shipped one); an untrained model from conf if none loads.

    Returns (variants, notes on checkpoints that could not be loaded).
    """
    from ..model.checkpoint import SHIPPED, load_model, simulator_from_config, without_correction

    paths = [Path(p) for p in cfg.get("checkpoints") or []]
    if cfg.get("shipped", True) and SHIPPED.is_file() and SHIPPED.resolve() not in [p.resolve() for p in paths]:
        paths.insert(0, SHIPPED)
    variants, skipped = [], []
    for path in paths:
        try:
            model = load_model(path)
        except Exception as err:  # a missing, foreign or stale checkpoint must not sink the bench
            why = str(err).splitlines()[0][:160]
            if isinstance(err, RuntimeError) and "state_dict" in why:
                why = "its weights do not fit the current LearnedSimulator (a checkpoint of older code?)"
            skipped.append(f"checkpoint {path}: not loaded ({type(err).__name__}: {why})")
            continue
        variants.append(Variant(_variant_name(path), model.simulator, True,
                                {"checkpoint": str(path), **_describe(model.config)}))
        if cfg.get("prior_alone", True) and model.simulator.prior and model.simulator.correction:
            alone = without_correction(model).simulator
            variants.append(Variant(_variant_name(path) + " prior alone", alone, True,
                                    {"checkpoint": f"{path} (correction=false)", **_describe(model.config)}))
    if not variants:
        torch.manual_seed(int(cfg["seed"]))
        sim = simulator_from_config(cfg)
        variants.append(Variant("gnn (untrained)", sim, False, {"checkpoint": None, **_describe(cfg)}))
        skipped.append("no checkpoint loaded: the GNN rows use random weights (untrained); their accuracy means "
                       "nothing, their speed is that of the configured architecture")
    return variants, skipped


def _variant_name(path: Path) -> str:
    run = path.parent.parent.name if path.parent.name == "checkpoints" else path.parent.name
    return f"gnn {run}/{path.stem}"


def _describe(cfg: dict) -> dict:
    m, g = cfg.get("model", {}), cfg.get("graph", {})
    return {"graph": g.get("kind"), "attention": m.get("attention"), "decoder": m.get("decoder"),
            "hidden": m.get("hidden"), "layers": m.get("layers"), "heads": m.get("heads")}


def _variant_info(v: Variant) -> dict:
    c = getattr(v.sim, "config", {})
    info = {"name": v.name, "trained": v.trained, "checkpoint": None, "graph": c.get("graph_kind"),
            **{k: c.get(k) for k in ("attention", "decoder", "hidden", "layers", "heads")}}
    info.update(v.info)
    return info


def gnn_devices(cfg: dict) -> tuple[list[str], list[str]]:
    """Devices of the GNN rows, and a note for the GPU when it was not measured."""
    devices = [cfg["device"]]
    if cfg["device"] == "cpu" and str(cfg.get("gpu", "auto")).lower() not in ("false", "0", "no", "off"):
        if torch.cuda.is_available():
            devices.append("cuda")
    if "cuda" not in devices:
        why = "no CUDA device on this machine" if not torch.cuda.is_available() else "gpu=false"
        return devices, [f"GNN on GPU: not measured ({why})"]
    return devices, []


# --- measurements ----------------------------------------------------------------------------
def _best(fn, repeats: int) -> float:
    """Best wall time (s) of ``repeats`` calls of ``fn``."""
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def _sequential(roll, scenes, repeats: int) -> float:
    """Sum over scenes of the best-of-``repeats`` wall time of rolling each scene alone (s)."""
    roll(scenes[0])  # warm-up: imports, caches, allocator
    return float(sum(_best(lambda s=s: roll(s), repeats) for s in scenes))


def _row(method, kind, device, batch, frames, seconds, scores: dict, **extra) -> dict:
    """One table row; ``scores`` the aggregate of the method's rollouts: its accuracy, and its
    spin_accuracy where the scenes are rough (no such key for smooth scenes)."""
    row = {"method": method, "kind": kind, "device": device, "batch": batch,
           "scene_frames_per_s": frames / seconds, "latency_ms": None, "accuracy": scores["accuracy"]}
    if "spin_accuracy" in scores:
        row["spin_accuracy"] = scores["spin_accuracy"]
    if batch == 1:
        row["latency_ms"] = seconds / frames * 1e3
    row.update(extra)
    return row


def measure_engine(name: str, spec: dict, scenes, truths, cfg: dict) -> dict:
    """One row: accuracy over every scene, speed from a sequential loop over ``timing_scenes``."""
    steps, run = int(cfg["steps"]), engine_runner(spec)
    if spec["engine"] == "exact":
        preds = truths
    elif spec["engine"] == "solver":  # the same frames as one scene at a time, in one batched call
        preds = simulate(scenes, steps, "solver")
    else:
        preds = [run(s, steps) for s in scenes]
    timed = scenes[: int(cfg.get("timing_scenes", len(scenes)))]
    seconds = _sequential(lambda s: run(s, steps), timed, int(cfg["repeats"]))
    return _row(name, "engine", "cpu", 1, len(timed) * steps, seconds, aggregate(scenes, truths, preds),
                engine=spec["engine"], preset=spec.get("preset"), substeps=spec.get("substeps"))


def measure_solver_batches(one: dict, scenes, cfg: dict) -> list[dict]:
    """The frame solver batched (``simulate(..., "solver")`` on B scenes, one call): a row per batch
    size > 1, with the accuracy of its batch-1 row ``one`` (the same frames)."""
    steps, repeats = int(cfg["steps"]), int(cfg["repeats"])
    scores = {k: one[k] for k in ("accuracy", "spin_accuracy") if k in one}
    rows = []
    for b in (int(b) for b in cfg["batch_sizes"] if int(b) > 1):
        batch = _replicate(scenes, b)
        simulate(batch, min(steps, 2), "solver")  # warm-up at this size
        seconds = _best(lambda: simulate(batch, steps, "solver"), repeats)
        rows.append(_row(one["method"], "engine", "cpu", b, b * steps, seconds, scores, engine="solver"))
    return rows


def measure_constant_velocity(scenes, truths, cfg: dict) -> list[dict]:
    from .baselines import constant_velocity

    steps, repeats = int(cfg["steps"]), int(cfg["repeats"])
    acc = aggregate(scenes, truths, constant_velocity(scenes, steps))  # ω held too, on rough scenes
    rows = []
    for b in cfg["batch_sizes"]:
        b = int(b)
        if b == 1:
            timed = scenes[: int(cfg.get("latency_scenes", len(scenes)))]
            seconds, frames = _sequential(lambda s: constant_velocity(s, steps), timed, repeats), len(timed) * steps
        else:
            batch = _replicate(scenes, b)
            constant_velocity(batch, steps)
            seconds, frames = _best(lambda: constant_velocity(batch, steps), repeats), b * steps
        rows.append(_row("constant velocity", "baseline", "cpu", b, frames, seconds, acc))
    return rows


def _replicate(scenes, b: int) -> list:
    return [scenes[i % len(scenes)] for i in range(b)]


def measure_gnn(v: Variant, device: str, scenes, truths, cfg: dict) -> list[dict]:
    """One row per batch size; accuracy from one batched rollout of every scene on ``device``."""
    from ..model.api import PretrainedModel

    model = PretrainedModel.from_simulator(v.sim, device=device)
    steps, repeats = int(cfg["steps"]), int(cfg["repeats"])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # untrained rollouts diverge; aggregate counts them
        metrics = aggregate(scenes, truths, model.rollout(scenes, steps))
        rows = []
        for b in cfg["batch_sizes"]:
            b = int(b)
            if b == 1:
                timed = scenes[: int(cfg.get("latency_scenes", len(scenes)))]
                seconds = _sequential(lambda s: model.rollout(s, steps), timed, repeats)
                frames = len(timed) * steps
            else:
                batch = _replicate(scenes, b)
                model.rollout(batch, min(steps, 2))  # warm-up at this size
                seconds, frames = _best(lambda: model.rollout(batch, steps), repeats), b * steps
            extra = _time_split(v.sim, lambda: model.rollout(batch, steps)) if b > 1 and device == "cpu" else {}
            rows.append(_row(v.name, "gnn", device, b, frames, seconds, metrics, trained=v.trained,
                             n_diverged=metrics["n_diverged"], **extra))
    v.sim.to("cpu")
    return rows


@contextmanager
def _time_inside(module: torch.nn.Module):
    """Seconds spent inside ``module``'s forward calls during the block, as ``spent[0]`` (CPU: synchronous)."""
    spent, start = [0.0], [0.0]
    pre = module.register_forward_pre_hook(lambda m, args: start.__setitem__(0, time.perf_counter()))
    post = module.register_forward_hook(
        lambda m, args, out: spent.__setitem__(0, spent[0] + time.perf_counter() - start[0]))
    try:
        yield spent
    finally:
        pre.remove()
        post.remove()


def _time_split(sim, run) -> dict:
    """Where a learned rollout's time goes, from one more (hooked) run: the shares of message passing
    (the graph network) and of the decoder (the contact response), and the scene-frames/s the rollout
    would reach if message passing were its only cost (``network_floor_ratio`` × the row's speed)."""
    with _time_inside(sim.network) as network, _time_inside(sim.decoder) as decoder:
        t0 = time.perf_counter()
        run()
        total = time.perf_counter() - t0
    return {"network_share": network[0] / total, "decoder_share": decoder[0] / total,
            "network_floor_ratio": total / max(network[0], 1e-12)}


def add_ratios(rows: list[dict]) -> None:
    """``ratio``: speed over that of the fastest corrected-pymunk row at least as accurate."""
    refs = [r for r in rows if r["kind"] == "engine" and r.get("preset") == "corrected"]
    for row in rows:
        able = [r for r in refs if r["accuracy"] >= row["accuracy"]]
        ref = max(able, key=lambda r: r["scene_frames_per_s"]) if able else None
        row["ratio_vs"] = ref["method"] if ref else None
        row["ratio"] = row["scene_frames_per_s"] / ref["scene_frames_per_s"] if ref else None


# --- verdict ---------------------------------------------------------------------------------
def summarise(rows: list[dict], variants: list[Variant], cfg: dict) -> tuple[str, dict]:
    """A paragraph computed from the rows (who wins where), and the two targets (met or not, by how much)."""
    parts, targets = overview(rows), {}
    for v in variants:
        text, t = _variant_verdict(v, rows, cfg)
        parts += text
        targets.update(t)
    return " ".join(parts), targets


def _label(r: dict) -> str:
    return f"{r['method']} ({r['device']}, batch {r['batch']})"


def overview(rows: list[dict]) -> list[str]:
    """Where each method wins: raw speed, speed among contact-aware methods, accuracy, the front."""
    fastest = max(rows, key=lambda r: r["scene_frames_per_s"])
    fast_model = max((r for r in rows if r["kind"] != "baseline"), key=lambda r: r["scene_frames_per_s"])
    approx = [r for r in rows if r.get("engine") not in EXACT_ENGINES] or rows
    best_approx = max(approx, key=lambda r: (r["accuracy"], r["scene_frames_per_s"]))
    parts = [f"Speed: {_label(fastest)} wins at {_sf(fastest['scene_frames_per_s'])} scene-frames/s, with accuracy "
             f"{fastest['accuracy']:.3f}" + (" (it ignores every contact)." if fastest["kind"] == "baseline" else "."),
             f"Among methods that model contacts the fastest is {_label(fast_model)} at "
             f"{_sf(fast_model['scene_frames_per_s'])} scene-frames/s, accuracy {fast_model['accuracy']:.3f}.",
             f"Accuracy: the exact engine is the truth (1 by definition); the most accurate approximation is "
             f"{_label(best_approx)} at {best_approx['accuracy']:.3f}."]
    exact = next((r for r in rows if r["method"] == "exact"), None)
    if exact is not None and best_approx["kind"] == "engine":
        q = exact["scene_frames_per_s"] / best_approx["scene_frames_per_s"]
        parts.append(f"The exact engine runs at {q:.2f}× the speed of {best_approx['method']} on these scenes.")
    solver = [r for r in rows if r.get("engine") == "solver"]
    if solver:
        top = max(solver, key=lambda r: r["scene_frames_per_s"])
        parts.append(f"The frame solver (the exact engine's physics in batched torch) scores {top['accuracy']:.3f}, "
                     f"at {_sf(top['scene_frames_per_s'])} scene-frames/s at best (batch {top['batch']}).")
    parts.append("Pareto front (nothing both faster and more accurate): "
                 + ", ".join(_label(r) for r in pareto_front(rows)) + ".")
    if _is_rough(rows):
        parts.append(spin_overview(rows))
    return parts


def spin_overview(rows: list[dict]) -> str:
    """Rough scenes: each method's spin accuracy (its best row: spin accuracy does not depend on the batch)."""
    best = {}
    for r in rows:
        if r.get("spin_accuracy") is not None and r["method"] not in best:
            best[r["method"]] = r["spin_accuracy"]
    ranked = sorted(best.items(), key=lambda kv: -kv[1])
    return (f"Spin accuracy (rim-speed error ≤ {SPIN_TOL:g} m/s): "
            + ", ".join(f"{name} {value:.3f}" for name, value in ranked) + ".")


def _variant_verdict(v: Variant, rows: list[dict], cfg: dict) -> tuple[list[str], dict]:
    tcfg = cfg.get("targets", {})
    mine = [r for r in rows if r["method"] == v.name and r["device"] == "cpu"]
    parts, targets = [], {}
    one = next((r for r in mine if r["batch"] == 1), None)
    if one is not None:
        sec, goal = one["latency_ms"] * 1e-3 * 50, float(tcfg.get("scene_seconds", 0.1))
        targets[f"{v.name}: one scene, 50 frames"] = {"seconds": sec, "target": goal, "met": sec < goal,
                                                      "factor": goal / sec}
        parts.append(f"{v.name}: one {'/'.join(map(str, cfg['n_bodies']))}-body scene, 50 frames, takes {sec:.3f} s on "
                     f"{cfg['threads']} thread(s) ({5.0 / sec:.0f}× real time): the {goal:g} s target is "
                     f"{'met' if sec < goal else 'missed'} by {max(goal / sec, sec / goal):.2f}×.")
    batched = [r for r in mine if r["batch"] > 1]
    if batched:
        top = max(batched, key=lambda r: r["scene_frames_per_s"])
        goal = float(tcfg.get("speedup", 5.0))
        met = top["ratio"] is not None and top["ratio"] >= goal
        targets[f"{v.name}: batched CPU vs corrected pymunk"] = {
            "ratio": top["ratio"], "versus": top["ratio_vs"], "batch": top["batch"], "target": goal, "met": met}
        if top["ratio"] is None:
            parts.append(f"Its accuracy {top['accuracy']:.3f} beats every corrected pymunk configuration, so the "
                         f"{goal:g}× throughput target has no reference.")
        else:
            parts.append(f"Batched on CPU (batch {top['batch']}, {_sf(top['scene_frames_per_s'])} scene-frames/s) it "
                         f"runs at {top['ratio']:.2f}× {top['ratio_vs']}, the fastest corrected pymunk at least as "
                         f"accurate ({top['accuracy']:.3f}): the {goal:g}× target is {'met' if met else 'missed'}"
                         + ("." if met else f" (it needs {goal / top['ratio']:.1f}× more speed)."))
        exact = next((r for r in rows if r["method"] == "exact"), None)
        if exact is not None:
            q = top["scene_frames_per_s"] / exact["scene_frames_per_s"]
            parts.append(f"Against the exact engine run one scene at a time it is {q:.2f}× as fast.")
        beaten = [r for r in rows if r["scene_frames_per_s"] >= top["scene_frames_per_s"]
                  and r["accuracy"] >= top["accuracy"] and r is not top and r["method"] != v.name]
        if beaten:
            parts.append(f"So it is off the Pareto front here: {', '.join(_label(r) for r in beaten)} is both at "
                         "least as fast and at least as accurate.")
        else:
            parts.append("Nothing else here is both as fast and as accurate: it is on the Pareto front.")
    if not v.trained:
        parts.append(f"{v.name} has random weights: its accuracy means nothing, and so its ratio compares it with "
                     "the fastest corrected pymunk that is at least that (in)accurate; only its speed carries over "
                     "to a trained model of the same architecture.")
        if batched:
            refs = sorted((r for r in rows if r["kind"] == "engine" and r.get("preset") == "corrected"),
                          key=lambda r: r["accuracy"])
            what = "; ".join(f"accuracy up to {r['accuracy']:.3f}: {r['method']}, "
                             f"{top['scene_frames_per_s'] / r['scene_frames_per_s']:.2f}×" for r in refs)
            parts.append(f"Trained to a given accuracy, that speed would compare as follows ({what}).")
    return parts, targets


def pareto_front(rows: list[dict]) -> list[dict]:
    pts = [(r["scene_frames_per_s"], r["accuracy"]) for r in rows]
    keep = [r for r, p in zip(rows, pts)
            if not any(q[0] >= p[0] and q[1] >= p[1] and q != p for q in pts)]
    return sorted(keep, key=lambda r: -r["scene_frames_per_s"])


# --- files -----------------------------------------------------------------------------------
def _sf(x: float) -> str:
    return f"{x:,.0f}" if x >= 100 else f"{x:.3g}"


COLUMNS = ("method", "device", "batch", "scene-frames/s", "latency ms/frame", "accuracy", "vs corrected pymunk")
SPIN_COLUMN = "spin accuracy"  # after accuracy, where the scenes are rough


def _is_rough(rows: list[dict]) -> bool:
    return any("spin_accuracy" in r for r in rows)


def markdown(rows: list[dict]) -> str:
    rough = _is_rough(rows)
    columns = COLUMNS[:6] + (SPIN_COLUMN,) * rough + COLUMNS[6:]
    lines = ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    for r in rows:
        name = r["method"] + ("" if r.get("trained", True) or "untrained" in r["method"] else " *untrained*")
        ratio = "—" if r["ratio"] is None else f"{r['ratio']:.2f}× {r['ratio_vs'].removeprefix('pymunk-')}"
        lat = "—" if r["latency_ms"] is None else f"{r['latency_ms']:.3g}"
        spin = (f" {r['spin_accuracy']:.3f} |" if r.get("spin_accuracy") is not None else " — |") if rough else ""
        lines.append(f"| {name} | {r['device']} | {r['batch']} | {_sf(r['scene_frames_per_s'])} | {lat} | "
                     f"{r['accuracy']:.3f} |{spin} {ratio} |")
    return "\n".join(lines) + "\n"


def _time_split_lines(rows: list[dict]) -> str:
    """Where each batched CPU GNN row's time goes (``_time_split``), as a short list; empty if none."""
    lines = [f"- {r['method']}, batch {r['batch']}: message passing {100 * r['network_share']:.0f} %, the "
             f"contact response {100 * r['decoder_share']:.0f} %, the rest (graph building, kinematics) "
             f"{100 * (1 - r['network_share'] - r['decoder_share']):.0f} %; with message passing its only cost "
             f"it would run at {_sf(r['scene_frames_per_s'] * r['network_floor_ratio'])} scene-frames/s"
             for r in rows if "network_share" in r]
    if not lines:
        return ""
    return ("\nWhere the learned model's time goes (one more run of the batched rollout with timing hooks "
            "on the network and the decoder):\n\n" + "\n".join(lines) + "\n")


def _plot_points(rows: list[dict]) -> list[dict]:
    """Per method and device its fastest row, and for the GNN its batch-1 row too (same accuracy:
    more points would only pile their labels up)."""
    keep = {}
    for r in rows:
        key = (r["method"], r["device"])
        if key not in keep or r["scene_frames_per_s"] > keep[key]["scene_frames_per_s"]:
            keep[key] = r
    pts = list(keep.values()) + [r for r in rows if r["kind"] == "gnn" and r["batch"] == 1]
    return [{"name": f"{r['method'].removeprefix('pymunk-')} b{r['batch']}"
                     + ("" if r["device"] == "cpu" else f" {r['device']}"),
             "frames_per_s": r["scene_frames_per_s"], "accuracy": r["accuracy"],
             "spin_accuracy": r.get("spin_accuracy")}
            for r in {id(r): r for r in pts}.values()]


def _write(result: dict, out_dir: Path) -> None:
    from ..metrics.figures import pareto_plot
    from ..reports.report import jsonable

    cfg = result["config"]
    pareto_plot(_plot_points(result["rows"]), out_dir / "pareto.png")
    models = "\n".join(f"- `{v['name']}`: " + ", ".join(f"{k} {v[k]}" for k in ("checkpoint", "graph", "attention",
                                                                                 "decoder", "hidden", "layers", "heads"))
                       + ("" if v["trained"] else " — **untrained (random weights)**") for v in result["variants"])
    left = "\n".join(f"- {x}" for x in result["not_measured"]) or "- nothing"
    spin = (f"\nRough disks (friction and spin, DESIGN §1): spin accuracy is the share of body-frames whose "
            f"rim-speed error |ω̂ − ω| r is ≤ {SPIN_TOL:g} m/s; pymunk gets each scene's friction (corrected: √μ per "
            "shape, since pymunk multiplies the two; naive: μ per shape, so μ² per contact); constant velocity "
            "holds ω.") if _is_rough(result["rows"]) else ""
    text = f"""# Speed against error

{cfg['n_scenes']} seeded {scene_set_label(cfg)}, {cfg['steps']} frames
of dt, seed {cfg['seed']}; truth: the exact engine; torch threads: {cfg['threads']}.
Accuracy: share of body-frames with err ≤ {HEADLINE_TAU:g} r (DESIGN §6), over all {cfg['n_scenes']} scenes.{spin}
Batch 1 = one scene at a time ({cfg.get('latency_scenes')} scenes for the GNN and the baseline,
{cfg.get('timing_scenes')} for the engines, best of {cfg['repeats']} per scene); latency = that wall time per frame.
Batched rows: one call on B scenes, best of {cfg['repeats']}. "vs corrected pymunk": scene-frames/s over those of the
fastest corrected pymunk configuration at least as accurate as the row (— where none is).

{result['markdown_table']}{_time_split_lines(result['rows'])}
## Verdict

{result['verdict']}

## Models

{models}

## Not measured

{left}

![speed against accuracy](pareto.png)
"""
    atomic_write_text(out_dir / "bench.md", text)
    atomic_write_text(out_dir / "bench.json", json.dumps(jsonable({k: v for k, v in result.items()}), indent=2)
                      + "\n")

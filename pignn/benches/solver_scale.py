"""The frame solver at scale: one big scene, beside the exact engine and pymunk-100.

``run_solver_scale(cfg, out_dir)`` takes the plain dict of ``conf/bench.yaml`` (its ``scale.solver``
block, ``seed``, ``threads``) and writes ``solver_scale.md``, ``solver_scale.json`` and
``solver_scale.png``. Scenes: a jittered lattice (``pignn.data.lattice``), r U[0.2, 0.4] m,
m U[0.5, 5] kg, v N(0, 1) m/s per axis, at packing 0.3 in the box that just encloses it
(*crowded*) or at packing 0.05 in free space (*sparse*). What is measured, per engine and scene,
each in a forked child (``measuring.in_child``) after a one-frame warm-up there on the same scenes:

- ``seconds``: wall time of ``frames`` frames, best of ``repeats`` (one run past ``long_s``);
- ``peak_mb``: the child's peak resident memory (VmHWM), the interpreter and torch included;
- ``accuracy``: share of body-frames within 0.5 r of the exact engine (``metrics.HEADLINE_TAU``),
  ``max_err`` the largest distance (m), ``penetration`` the deepest overlap / min r over frames.

Rows: the three scale scenes (1,000 and 3,000 crowded disks, 10,000 sparse: solver, exact, pymunk-100,
the hybrid model); the N sweep,
crowded and sparse (solver, exact), with the exponent of a least-squares fit of log time on log N;
the 100,000-disk sparse scene (solver, exact); and the per-body reference, ``small_scenes`` scenes
of ``small_n`` sparse disks in one solver batch, against the 1,000-disk sparse scene.

The compiled path's rows (``compiled``): ``solver`` is the engine as it runs (the compiled path where numba is
installed), ``solver-torch`` the torch frame solver (``solver_engine.rollout(compiled=False)``).
*paired*: the three scenes again, ``paired_engines`` measured round-robin in one child (each round runs
every engine once; best of ``repeats`` rounds), so that a ratio of two of them shares the machine's
state; their peak RSS is the child's, shared, so it is left out. *aimed*: a batch of ``aimed_scenes``
aimed ``aimed_n``-disk scenes for ``aimed_frames`` frames, scene-frames/s, the same way (pymunk-100,
one scene at a time, on the first ``aimed_pymunk_scenes`` of them).
"""
from __future__ import annotations

import json
import logging
import math
import time
from pathlib import Path

import numpy as np

from ..data.lattice import lattice_scene
from ..metrics.scores import HEADLINE_TAU
from ..physics.scene import Scene, atomic_write_text
from .measuring import in_child, memory_mb, torch_threads

log = logging.getLogger(__name__)

COLORS = {"solver": "C0", "exact": "C3", "pymunk-100": "C2", "hybrid": "C1", "solver-torch": "C4"}
PAIRED = ("paired", "aimed")  # the sweeps of the side-by-side rows (compiled, torch, pymunk-100)


def scale_scene(n: int, kind: str, sc: dict, seed: int) -> Scene:
    """The scale scene of ``n`` disks; ``kind`` crowded (boxed, packing 0.3) or sparse (free, 0.05)."""
    packing = float(sc["crowded_packing"] if kind == "crowded" else sc["sparse_packing"])
    rng = np.random.default_rng([seed, n, kind == "crowded"])
    return lattice_scene(n, packing, rng, radius=tuple(sc["radius"]), mass=tuple(sc["mass"]),
                         velocity_sigma=float(sc["velocity_sigma"]), boxed=kind == "crowded")


def _runner(engine: str, sc: dict):
    """``run(scenes, frames) -> list[Trajectory]`` for an engine name of the table."""
    from ..physics.engines import simulate

    if engine == "solver":
        return lambda scenes, frames: simulate(scenes, steps=frames, engine="solver")
    if engine == "solver-torch":
        from ..physics.solver_engine import rollout

        return lambda scenes, frames: rollout(scenes, [frames] * len(scenes), compiled=False)
    if engine == "exact":
        return lambda scenes, frames: simulate(scenes, steps=frames, engine="exact")
    if engine == "pymunk-100":
        k = int(sc["pymunk_substeps"])
        return lambda scenes, frames: simulate(scenes, steps=frames, engine="pymunk", substeps=k)
    if engine == "hybrid":
        from ..model.checkpoint import load_model

        model = load_model(Path(__file__).resolve().parents[1] / "pretrained" / "hybrid.ckpt")
        return lambda scenes, frames: model.rollout(scenes, steps=frames)
    raise ValueError(f"scale.solver: unknown engine {engine!r}")


def measure(engine: str, scenes: list[Scene], truths: list, sc: dict) -> dict:
    """One engine on one batch of scenes, in a forked child: time, peak RSS, agreement with the truths."""
    frames, repeats, long_s = int(sc["frames"]), int(sc["repeats"]), float(sc["long_s"])

    def work():
        run = _runner(engine, sc)
        run(scenes, 1)  # warm-up on the scenes measured: their own code paths, lazy imports, first kernels
        best, trajs = math.inf, None
        for _ in range(repeats):
            t0 = time.perf_counter()
            trajs = run(scenes, frames)
            best = min(best, time.perf_counter() - t0)
            if best > long_s:
                break
        return {"seconds": best, "peak_mb": memory_mb("VmHWM"), **score(trajs, truths, scenes)}

    n = sum(s.n for s in scenes)
    log.info("solver scale: %s, %d scene(s), %d bodies", engine, len(scenes), n)
    return {"engine": engine, "bodies": n, "scenes": len(scenes), "frames": frames, **in_child(work),
            "contacts_per_frame": sum(t.collisions + (t.wall_collisions or 0) for t in truths) / frames}


def measure_paired(engines, scenes: list[Scene], truths: list, sc: dict, frames: int,
                   subsets: dict | None = None) -> list[dict]:
    """Several engines on one batch in one forked child, round-robin (see the module docstring); an
    engine in ``subsets`` runs on that many of the scenes only. One row per engine, with scene-frames/s."""
    repeats, long_s, subsets = int(sc["repeats"]), float(sc["long_s"]), subsets or {}

    def work():
        runs = {e: _runner(e, sc) for e in engines}
        mine = {e: scenes[: subsets.get(e, len(scenes))] for e in engines}
        for e, run in runs.items():
            run(mine[e][:1], 1)  # warm-up: lazy imports, the compiled path's cache, first kernels
        best, trajs = {e: math.inf for e in engines}, {}
        for _ in range(repeats):
            for e, run in runs.items():
                if e in trajs and best[e] > long_s:
                    continue  # one run past long_s is enough
                t0 = time.perf_counter()
                trajs[e] = run(mine[e], frames)
                best[e] = min(best[e], time.perf_counter() - t0)
        return {e: {"seconds": best[e], "scenes": len(mine[e]), **score(trajs[e], truths, mine[e])} for e in engines}

    n = sum(s.n for s in scenes)
    log.info("solver scale: %s side by side, %d scene(s), %d bodies", ", ".join(engines), len(scenes), n)
    out = in_child(work)
    return [{"engine": e, "bodies": sum(s.n for s in scenes[: r["scenes"]]), "frames": frames, "peak_mb": None, **r,
             "scene_frames_per_s": r["scenes"] * frames / r["seconds"],
             "contacts_per_frame": sum(t.collisions + (t.wall_collisions or 0) for t in truths[: r["scenes"]]) / frames}
            for e, r in out.items()]


def score(trajs, truths, scenes) -> dict:
    """Accuracy@HEADLINE_TAU, largest error (m) and deepest penetration (/ min r) over frames 1..T."""
    from ..physics.quantities import penetration

    hits = total = 0
    worst = pen = 0.0
    for traj, truth, s in zip(trajs, truths, scenes):
        err = np.linalg.norm(traj.positions[1:] - truth.positions[1:], axis=-1)
        hits, total = hits + int((err <= HEADLINE_TAU * s.radii).sum()), total + err.size
        worst = max(worst, float(err.max()))
        pen = max(pen, float(penetration(traj.positions[1:], s.radii).max()))
    return {"accuracy": hits / total, "max_err": worst, "penetration": pen}


def fitted_exponent(rows: list[dict]) -> float | None:
    """Slope of log seconds on log bodies (least squares), or None with fewer than two sizes."""
    if len({r["bodies"] for r in rows}) < 2:
        return None
    x, y = np.log([r["bodies"] for r in rows]), np.log([r["seconds"] for r in rows])
    return float(np.polyfit(x, y, 1)[0])


def run_solver_scale(cfg: dict, out_dir) -> dict:
    """The rows, fits and targets of the module docstring; writes the three files into ``out_dir``."""
    sc, seed = cfg["scale"]["solver"], int(cfg["seed"])
    with torch_threads(cfg.get("threads", 1)):
        rows = _measure(sc, seed)
    result = {"config": sc, "rows": rows, "fits": _fits(rows)}
    result["targets"] = targets(result, sc)
    result["markdown"] = markdown(result, sc)
    _write(result, Path(out_dir))
    return result


def _measure(sc: dict, seed: int) -> list[dict]:
    from ..physics.exact import rollout

    frames, rows, done = int(sc["frames"]), [], {}

    def point(sweep: str, n: int, kind: str, engines, scenes=None):
        scenes = scenes or [scale_scene(n, kind, sc, seed)]
        truths = [rollout(s, frames) for s in scenes]
        for engine in engines:
            key = (engine, n, kind, len(scenes))
            if key not in done:  # a size of the sweep may be one of the three scenes: measured once
                done[key] = {"sweep": sweep, "kind": kind, "n": n, **measure(engine, scenes, truths, sc)}
                rows.append(done[key])
            elif sweep not in done[key]["sweep"]:
                done[key]["sweep"] += f",{sweep}"

    for n, kind in sc["scenes"]:
        point("scenes", int(n), kind, sc["scene_engines"])
    for kind in ("crowded", "sparse"):
        for n in sc["sweep_n"]:
            point("sweep", int(n), kind, sc["sweep_engines"])
    point("peak", int(sc["peak_n"]), "sparse", sc["sweep_engines"])
    small = [scale_scene(int(sc["small_n"]), "sparse", sc, seed + 1 + k) for k in range(int(sc["small_scenes"]))]
    point("reference", int(sc["small_n"]), "sparse", ["solver"], small)
    if "compiled" in sc:
        rows += _compiled_rows(sc, seed)
    return rows


def _compiled_rows(sc: dict, seed: int) -> list[dict]:
    """The compiled path's rows: the three scenes paired, and the batch of aimed scenes (module docstring)."""
    from ..data.sampler import SamplerConfig, sample_scenes
    from ..physics.exact import rollout

    cc, frames, rows = sc["compiled"], int(sc["frames"]), []
    for n, kind in sc["scenes"]:
        scenes = [scale_scene(int(n), kind, sc, seed)]
        rows += [{"sweep": "paired", "kind": kind, "n": int(n), **r}
                 for r in measure_paired(cc["paired_engines"], scenes, [rollout(scenes[0], frames)], sc, frames)]
    count, n, aimed_frames = int(cc["aimed_scenes"]), int(cc["aimed_n"]), int(cc["aimed_frames"])
    if count:
        scenes = sample_scenes(SamplerConfig(n_bodies=[n], layout="aimed"), count, seed)
        truths = [rollout(s, aimed_frames) for s in scenes]
        rows += [{"sweep": "aimed", "kind": "aimed", "n": n, **r}
                 for r in measure_paired(cc["aimed_engines"], scenes, truths, sc, aimed_frames,
                                         {"pymunk-100": int(cc["aimed_pymunk_scenes"])})]
    return rows


def _fits(rows: list[dict]) -> dict:
    fits = {}
    for engine in dict.fromkeys(r["engine"] for r in rows):
        for kind in ("crowded", "sparse"):
            mine = [r for r in rows if "sweep" in r["sweep"] and r["engine"] == engine and r["kind"] == kind]
            fits[f"{engine} {kind}"] = fitted_exponent(mine)
    return fits


def _row(rows, engine, n, kind, scenes=1, sweep=None):
    """The row of ``engine`` on the scene; ``sweep``: one of PAIRED's (None: any other)."""
    return next((r for r in rows if r["engine"] == engine and r["n"] == n and r["kind"] == kind
                 and r["scenes"] == scenes and (r["sweep"] == sweep if sweep else r["sweep"] not in PAIRED)), None)


def targets(result: dict, sc: dict) -> list[dict]:
    """The scale targets (time against exact and pymunk-100, accuracy, exponent, memory), each with the measured value and met / missed."""
    rows, out = result["rows"], []
    for n, kind in sc["scenes"]:
        mine = _row(rows, "solver", int(n), kind)
        for other in ("exact", "pymunk-100"):
            them = _row(rows, other, int(n), kind)
            if mine and them:
                q = mine["seconds"] / them["seconds"]
                out.append({"target": f"{n} {kind}: solver time ≤ {other}", "value": q, "unit": "× its time",
                            "met": q <= 1.0})
        if mine:
            out.append({"target": f"{n} {kind}: accuracy ≥ 0.999, penetration ≤ 1e-9 r",
                        "value": mine["accuracy"], "unit": f"accuracy (penetration {mine['penetration']:.2g} r)",
                        "met": mine["accuracy"] >= 0.999 and mine["penetration"] <= 1e-9})
    for kind in ("crowded", "sparse"):
        k = result["fits"].get(f"solver {kind}")
        if k is not None:
            out.append({"target": f"solver exponent, {kind}, ≤ {sc['max_exponent']}", "value": k, "unit": "",
                        "met": k <= float(sc["max_exponent"])})
    peak = _row(rows, "solver", int(sc["peak_n"]), "sparse")
    if peak:
        out.append({"target": f"{sc['peak_n']} sparse: peak RSS < {sc['max_rss_mb']} MB", "value": peak["peak_mb"],
                    "unit": "MB", "met": peak["peak_mb"] < float(sc["max_rss_mb"])})
    big, ref = _row(rows, "solver", 1000, "sparse"), _row(rows, "solver", int(sc["small_n"]), "sparse",
                                                        int(sc["small_scenes"]))
    if big and ref:
        q = (big["seconds"] / big["bodies"]) / (ref["seconds"] / ref["bodies"])
        goal = f"1000 sparse per body ≤ {sc['target_ratio']}× {sc['small_scenes']} × {sc['small_n']}"
        out.append({"target": goal, "value": q, "unit": "×", "met": q <= float(sc["target_ratio"])})
    return out + (compiled_targets(rows, sc) if "compiled" in sc else [])


def compiled_targets(rows: list[dict], sc: dict) -> list[dict]:
    """The compiled path's targets from the paired and aimed rows: the solver's time against pymunk-100's on each
    scene, and the aimed batch's scene-frames/s (the torch path beside it, for the record)."""
    cc, out = sc["compiled"], []
    for n, kind, goal in cc["ratio_targets"]:
        mine, them = (_row(rows, e, int(n), kind, sweep="paired") for e in ("solver", "pymunk-100"))
        if mine and them:
            q = mine["seconds"] / them["seconds"]
            out.append({"target": f"{n} {kind}: solver ≤ {goal}× pymunk-100, side by side", "value": q,
                        "unit": "× its time", "met": q <= float(goal)})
    count = int(cc["aimed_scenes"])
    for engine in ("solver", "solver-torch"):
        r = _row(rows, engine, int(cc["aimed_n"]), "aimed", count, sweep="aimed")
        if r:
            goal = float(cc["aimed_target"])
            out.append({"target": f"{engine}, {count} aimed {cc['aimed_n']}-disk scenes × {cc['aimed_frames']} "
                                  f"frames ≥ {goal:,.0f} scene-frames/s", "value": r["scene_frames_per_s"],
                        "unit": "scene-frames/s", "met": r["scene_frames_per_s"] >= goal})
    return out


def _f(x) -> str:
    return "—" if x is None else f"{x:,.0f}" if abs(x) >= 1000 else f"{x:.3g}"


def markdown(result: dict, sc: dict) -> str:
    head = ["sweep", "scene", "engine", "bodies", f"s / {sc['frames']} frames", "accuracy", "max err m",
            "penetration / r", "peak RSS MB", "contacts / frame"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in result["rows"]:
        scene = f"{r['scenes']} × {r['n']} {r['kind']}" if r["scenes"] > 1 else f"{r['n']} {r['kind']}"
        if r["frames"] != int(sc["frames"]):
            scene += f" ({r['frames']} frames)"
        lines.append(f"| {r['sweep']} | {scene} | {r['engine']} | {r['bodies']} | {_f(r['seconds'])} | "
                     f"{r['accuracy']:.4f} | {r['max_err']:.2g} | {r['penetration']:.2g} | {_f(r['peak_mb'])} | "
                     f"{_f(r['contacts_per_frame'])} |")
    fits = ", ".join(f"{k} {v:.2f}" for k, v in result["fits"].items() if v is not None)
    goals = "\n".join(f"- {t['target']}: {t['value']:.3g} {t['unit']} — {'met' if t['met'] else 'missed'}"
                      for t in result["targets"])
    return "\n".join(lines) + f"\n\nFitted exponents (time ∝ N^k over the sweep): {fits}.\n\n{goals}\n"


def _write(result: dict, out_dir: Path) -> None:
    from ..metrics.figures import new_figure, save_figure
    from ..reports.report import jsonable

    out_dir.mkdir(parents=True, exist_ok=True)
    fig = new_figure(7.0, 5.0)
    ax = fig.subplots()
    for key, k in result["fits"].items():
        engine, kind = key.split(" ")
        pts = sorted((r for r in result["rows"] if "sweep" in r["sweep"] and r["engine"] == engine
                      and r["kind"] == kind), key=lambda r: r["bodies"])
        if pts:
            ax.plot([r["bodies"] for r in pts], [r["seconds"] for r in pts], "o-" if kind == "crowded" else "s--",
                    color=COLORS.get(engine), label=f"{key}: N^{k:.2f}" if k is not None else key)
    ax.set(xscale="log", yscale="log", xlabel="bodies N", ylabel=f"seconds for {result['config']['frames']} frames")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    save_figure(fig, out_dir / "solver_scale.png")
    text = (f"# The frame solver at scale\n\nOne thread, each measurement in a forked child; see "
            f"`pignn/benches/solver_scale.py`.\n\n{result['markdown']}\n![time against N](solver_scale.png)\n")
    atomic_write_text(out_dir / "solver_scale.md", text)
    atomic_write_text(out_dir / "solver_scale.json", json.dumps(jsonable(result), indent=2) + "\n")

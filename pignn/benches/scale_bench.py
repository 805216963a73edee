"""Cost at scale: "model only what a scene needs" measured for the contact, radius and full graphs.

``run_scale_bench(cfg, out_dir)`` takes the plain dict of ``conf/bench.yaml`` (its ``scale``
block, ``model``, ``graph``, ``data``, ``seed``, ``threads``) and writes ``scale.md``,
``scale.json`` and ``scale.png``. What is measured, per graph kind and scene:

- ``edges_per_body``: directed body–body edges of the builder / N (each pair counts twice);
- ``ms_per_frame``: one ``LearnedSimulator`` forward (graph, features, network, decoder,
  integration), no grad, best of ``repeats`` (and of at least ``MIN_TIMING_S`` of runs) after a
  warm-up, in this process; ``graph_ms`` the builder alone;
- ``peak_mb``: growth of resident memory during the first forward at this size, VmHWM − VmRSS
  before it, in a forked child whose high-water mark is reset first (``/proc/self/clear_refs``)
  after warm-up forwards on small scenes (code pages, lazy initialisation) and with glibc told
  to return freed large blocks at once: the graph, features and activations as the OS sees
  them, allocator overhead included; the weights and the input state, resident before, are not;
- the exact engine: ms per frame over ``exact_steps`` frames (wall time incl. set-up) and its
  memory growth the same way.

Scenes are built at a fixed packing fraction φ = Σ π r² / area on a jittered square lattice
(``pignn.data.lattice``).
"""
from __future__ import annotations

import json
import logging
import math
import time
from pathlib import Path

import numpy as np
import torch

from ..data.lattice import lattice_scene
from ..data.sampler import SamplerConfig
from ..physics.scene import Scene, atomic_write_text
from .measuring import peak_memory, torch_threads

log = logging.getLogger(__name__)

KIND_COLORS = {"contact": "C0", "radius": "C1", "full": "C2", "exact": "C3"}  # the same in every panel
EDGES_LINTHRESH = 0.01  # edges per body; the plot is linear below this (0 has no logarithm)
MIN_TIMING_S = 1.0  # s; each measurement is repeated for this long at least (the machine may be shared)


def _best(fn, repeats: int, min_seconds: float = MIN_TIMING_S, max_repeats: int = 50) -> float:
    """Best wall time (s) of at least ``repeats`` calls, more while they add up to < ``min_seconds``."""
    best, total, k = math.inf, 0.0, 0
    while k < repeats or (total < min_seconds and k < max_repeats):
        t0 = time.perf_counter()
        fn()
        dt = time.perf_counter() - t0
        best, total, k = min(best, dt), total + dt, k + 1
    return best


def _warm_scenes() -> list[list[Scene]]:
    """Small batches that run every code path once (dense and k-d tree searches) before memory is read."""
    rng = np.random.default_rng(0)
    small = (0.3, 0.5)  # m: any radii do for a warm-up
    return [[lattice_scene(5, 0.1, rng, small) for _ in range(2)], [lattice_scene(300, 0.1, rng, small)]]


def measure_gnn(sim, scenes: list, repeats: int) -> dict:
    """One forward of ``sim`` on the batch of ``scenes``: edges, ms per frame (this process), peak memory."""
    from ..model.api import state_from_scenes
    from ..model.frame_graph import graph_edges

    def forward(state):
        with torch.no_grad():
            return sim(state)

    state = state_from_scenes(scenes)  # before the fork: resident, so not counted
    peak = peak_memory(lambda: forward(state), lambda: [forward(state_from_scenes(w)) for w in _warm_scenes()])
    out = forward(state)  # warm-up at this size
    ms = _best(lambda: forward(state), repeats) * 1e3
    graph = lambda: graph_edges(sim.spec, state)  # the simulator's own edge step (its builder options, walls)
    graph_ms = _best(graph, repeats) * 1e3
    n = len(state.pos)
    return {"bodies": n, "edges": out.num_edges, "edges_per_body": out.num_edges / n, "ms_per_frame": ms,
            "graph_ms": graph_ms, "us_per_body": ms * 1e3 / n, "peak_mb": peak}


def measure_exact(scene: Scene, steps: int, repeats: int) -> dict:
    """The exact engine for ``steps`` frames: ms per frame (set-up included), peak memory, contacts."""
    from ..physics.exact import rollout

    peak = peak_memory(lambda: rollout(scene, steps), lambda: [rollout(w[0], 1) for w in _warm_scenes()])
    traj = rollout(scene, steps)
    sec = _best(lambda: rollout(scene, steps), repeats)
    return {"bodies": scene.n, "ms_per_frame": sec / steps * 1e3, "us_per_body": sec / steps * 1e6 / scene.n,
            "peak_mb": peak, "contacts_per_frame": traj.collisions / steps}


def _sim(cfg: dict, kind: str):
    from ..model.checkpoint import simulator_from_config

    torch.manual_seed(int(cfg["seed"]))
    return simulator_from_config({**cfg, "graph": {**cfg["graph"], "kind": kind}}).eval()


def _full_edges(n_per_scene: int, scenes: int = 1) -> int:
    return scenes * n_per_scene * (n_per_scene - 1)


SCALE_PARTS = ("graphs", "solver")  # scale.parts: the graph kinds' cost, and the frame solver at scale


def run_scale_bench(cfg: dict, out_dir) -> dict:
    """The scale suite of ``cfg``: ``scale.parts`` graphs (scale.md, scale.json, scale.png) and solver
    (``solver_scale``: solver_scale.md, .json, .png), into ``out_dir``; ``written`` lists the files."""
    sc = cfg["scale"]
    parts = list(sc.get("parts", SCALE_PARTS))
    bad = [p for p in parts if p not in SCALE_PARTS]
    if bad:
        raise ValueError(f"scale.parts: unknown part {bad[0]!r}; choose from {', '.join(SCALE_PARTS)}")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    result = {"markdown": "", "verdict": "", "written": []}
    if "graphs" in parts:
        with torch_threads(cfg.get("threads", 1)):
            result = _measure_all(cfg, sc)
        result["markdown"] = markdown(result, sc)
        _write(result, out_dir)
        result["written"] = [out_dir / name for name in ("scale.md", "scale.json", "scale.png")]
    if "solver" in parts:
        from .solver_scale import run_solver_scale

        solver = run_solver_scale(cfg, out_dir)
        result["solver"] = solver
        result["markdown"] += "\n### The frame solver at scale\n\n" + solver["markdown"]
        result["written"] += [out_dir / name for name in ("solver_scale.md", "solver_scale.json", "solver_scale.png")]
    return result


def _measure_all(cfg: dict, sc: dict) -> dict:
    d = cfg.get("data", {})
    ranges = dict(radius=tuple(sc["radius"]), mass=tuple(d.get("mass", SamplerConfig.mass)),
                  speed=tuple(d.get("speed", SamplerConfig.speed)))
    kinds = list(sc["kinds"])
    sims = {k: _sim(cfg, k) for k in dict.fromkeys(kinds + list(sc.get("density_kinds", [])))}
    m = _Measurer(sims, int(cfg["seed"]), int(sc.get("repeats", 3)), float(sc["max_full_edges"]),
                  int(sc["exact_steps"]), ranges)
    phi = float(sc["packing"])
    for n in sc["n_bodies"]:
        m.point("n", int(n), phi, kinds, exact=True)
    refs = {row["kind"]: row for row in m.point("reference", int(sc["small_n"]), phi, kinds,
                                                scenes=int(sc["small_scenes"]))}
    for p in sc["packings"]:
        m.point("density", int(sc["density_n"]), float(p), sc.get("density_kinds", ["contact", "radius"]), exact=True)
    targets = per_body_targets(m.rows, refs, int(sc["target_n"]), float(sc["target_ratio"]))
    return {"config": cfg, "rows": m.rows, "targets": targets, "skipped": m.skipped,
            "contact_chain": getattr(sims.get("contact"), "contact_chain", None),
            "memory": "peak MB: resident-memory growth (VmHWM − VmRSS before) of one forward in a forked child, "
                      "weights and input state excluded; resolution a few hundred kB (the kernel batches RSS "
                      "counter updates), so 0 means 'below that'"}


class _Measurer:
    """Collects rows: each ``point`` is one batch of lattice scenes measured for some graph kinds."""

    def __init__(self, sims, seed, repeats, max_full_edges, exact_steps, ranges):
        self.sims, self.seed, self.repeats, self.limit = sims, seed, repeats, max_full_edges
        self.exact_steps, self.ranges = exact_steps, ranges
        self.rows, self.skipped = [], []

    def point(self, sweep: str, n: int, packing: float, kinds, scenes: int = 1, exact: bool = False) -> list:
        batch = [lattice_scene(n, packing, np.random.default_rng([self.seed, n, round(packing * 1e4), k]),
                               **self.ranges) for k in range(scenes)]
        new = []
        for kind in kinds:
            if kind == "full" and _full_edges(n, scenes) > self.limit:
                self.skipped.append(f"full graph, {scenes} × N = {n} at φ = {packing:g}: "
                                    f"{_full_edges(n, scenes):.3g} edges > max_full_edges {self.limit:g}")
                continue
            log.info("scale bench: %s, %d × N = %d, φ = %g", kind, scenes, n, packing)
            new.append({"sweep": sweep, "kind": kind, "n": n, "scenes": scenes, "packing": packing,
                        **measure_gnn(self.sims[kind], batch, self.repeats)})
        if exact:
            new.append({"sweep": sweep, "kind": "exact", "n": n, "scenes": 1, "packing": packing,
                        **measure_exact(batch[0], self.exact_steps, self.repeats)})
        self.rows += new
        return new


def per_body_targets(rows, refs, target_n: int, ratio: float) -> dict:
    """Per-body cost at N = target_n over that of the batch of small scenes, per kind."""
    out = {}
    for kind, ref in refs.items():
        big = next((r for r in rows if r["sweep"] == "n" and r["kind"] == kind and r["n"] == target_n), None)
        if big is None:
            out[kind] = {"ratio": None, "met": None, "note": f"not measured at N = {target_n}"}
            continue
        q = big["us_per_body"] / ref["us_per_body"]
        out[kind] = {"ratio": q, "met": q <= ratio, "target": ratio, "us_per_body": big["us_per_body"],
                     "reference_us_per_body": ref["us_per_body"]}
    return out


# --- files -----------------------------------------------------------------------------------
def _f(x, digits=3) -> str:
    if x is None:
        return "—"
    if x == 0:
        return "0"
    return f"{x:,.0f}" if abs(x) >= 1000 else f"{x:.{digits}g}"


def _table(rows, first: str) -> str:
    head = [first, "kind", "edges / body", "ms / frame", "graph ms", "µs / body", "peak MB", "contacts / frame"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        key = r["n"] if first == "N" else r["packing"]
        lines.append(f"| {key} | {r['kind']} | {_f(r.get('edges_per_body'))} | {_f(r['ms_per_frame'])} | "
                     f"{_f(r.get('graph_ms'))} | {_f(r['us_per_body'])} | {_f(r['peak_mb'])} | "
                     f"{_f(r.get('contacts_per_frame'))} |")
    return "\n".join(lines) + "\n"


def markdown(result: dict, sc: dict) -> str:
    rows = result["rows"]
    parts = [f"### Against body count (packing {sc['packing']:g})\n", _table([r for r in rows if r["sweep"] == "n"], "N"),
             f"### Against density (N = {sc['density_n']})\n",
             _table([r for r in rows if r["sweep"] == "density"], "packing")]
    ref = [r for r in rows if r["sweep"] == "reference"]
    if ref:
        parts += [f"### Reference: {sc['small_scenes']} scenes of {sc['small_n']} bodies in one batch\n",
                  _table(ref, "N")]
    return "\n".join(parts)


def verdict(result: dict, sc: dict) -> str:
    rows = result["rows"]
    parts = []
    for kind, t in result["targets"].items():
        if t["ratio"] is None:
            parts.append(f"{kind}: {t['note']}.")
            continue
        parts.append(f"{kind}: {t['us_per_body']:.3g} µs per body per frame at N = {sc['target_n']} against "
                     f"{t['reference_us_per_body']:.3g} for {sc['small_scenes']} scenes of {sc['small_n']}: "
                     f"{t['ratio']:.2f}×, target ≤ {t['target']:g}× {'met' if t['met'] else 'missed'}.")
    for kind in dict.fromkeys(r["kind"] for r in rows if r["sweep"] == "n" and "edges_per_body" in r):
        mine = sorted((r for r in rows if r["sweep"] == "n" and r["kind"] == kind), key=lambda r: r["n"])
        if len(mine) > 1:
            a, b = mine[0], mine[-1]
            parts.append(f"{kind}: from N = {a['n']} to {b['n']}, edges per body {a['edges_per_body']:.3g} → "
                         f"{b['edges_per_body']:.3g}, ms per frame {a['ms_per_frame']:.3g} → {b['ms_per_frame']:.3g}.")
    exact = {r["n"]: r for r in rows if r["sweep"] == "n" and r["kind"] == "exact"}
    for kind in ("contact",):
        mine = {r["n"]: r for r in rows if r["sweep"] == "n" and r["kind"] == kind}
        both = sorted(set(mine) & set(exact))
        if both:
            cheaper = [n for n in both if exact[n]["ms_per_frame"] < mine[n]["ms_per_frame"]]
            where = ("every N measured" if len(cheaper) == len(both) else
                     "no N measured" if not cheaper else "N = " + ", ".join(map(str, cheaper)))
            q = [mine[n]["ms_per_frame"] / exact[n]["ms_per_frame"] for n in both]
            parts.append(f"One exact-engine frame is cheaper than one {kind}-graph GNN frame at {where} "
                         f"(the GNN frame costs {min(q):.2g}–{max(q):.2g}× the exact one over N = {both[0]} … "
                         f"{both[-1]}).")
    dens = [r for r in rows if r["sweep"] == "density"]
    for kind in dict.fromkeys(r["kind"] for r in dens):
        mine = sorted((r for r in dens if r["kind"] == kind), key=lambda r: r["packing"])
        if len(mine) > 1:
            a, b = mine[0], mine[-1]
            edges = (f"edges per body {a['edges_per_body']:.3g} → {b['edges_per_body']:.3g}, "
                     if "edges_per_body" in a else "")
            parts.append(f"{kind}, φ {a['packing']:g} → {b['packing']:g} at N = {a['n']}: {edges}ms per frame "
                         f"{a['ms_per_frame']:.3g} → {b['ms_per_frame']:.3g}.")
    return " ".join(parts)


def _write(result: dict, out_dir: Path) -> None:
    from ..reports.report import jsonable

    sc = result["config"]["scale"]
    result["verdict"] = verdict(result, sc)
    scale_plot(result["rows"], out_dir / "scale.png", sc)
    skipped = "\n".join(f"- {s}" for s in result["skipped"]) or "- nothing"
    m = result["config"].get("model", {})
    text = f"""# Cost at scale

One frame of the LearnedSimulator (no grad; hidden {m.get('hidden')}, {m.get('layers')} layers,
{m.get('heads')} heads, attention {m.get('attention')}, decoder {m.get('decoder')}, contact chain pass
{result.get('contact_chain')}; random weights: one frame's cost does not depend on them), torch threads
{result['config'].get('threads', 1)}, best of {sc["repeats"]} (and of ≥ {MIN_TIMING_S:g} s of runs), wall time.
Scenes: jittered square lattice at packing fraction φ, radii {sc['radius']} m, random headings.
Edges are directed (a pair counts twice). {result['memory']}. Exact engine: {sc['exact_steps']} frames,
ms per frame = wall time / frames (set-up included).

{result['markdown']}
## Verdict

{result['verdict']}

## Skipped

{skipped}

(The full graph's cost grows as N²: at hidden 128 one frame at N = 1,000, 10⁶ edges, took ~35 s and ~5 GB
on this machine's CPU; `scale.max_full_edges` sets where it stops.)

![cost at scale](scale.png)
"""
    atomic_write_text(out_dir / "scale.md", text)
    atomic_write_text(out_dir / "scale.json", json.dumps(jsonable(result), indent=2) + "\n")


def scale_plot(rows, path, sc: dict):
    """ms per frame and edges per body against N (left) and against packing (right)."""
    from ..metrics.figures import new_figure, save_figure

    fig = new_figure(10.0, 7.0)
    axes = fig.subplots(2, 2)
    for col, (sweep, x, xlabel) in enumerate((("n", "n", "bodies N"), ("density", "packing", "packing fraction φ"))):
        mine = [r for r in rows if r["sweep"] == sweep]
        for kind in dict.fromkeys(r["kind"] for r in mine):
            pts = sorted((r for r in mine if r["kind"] == kind), key=lambda r: r[x])
            xs = [r[x] for r in pts]
            style = dict(color=KIND_COLORS.get(kind), label=kind)
            axes[0, col].plot(xs, [r["ms_per_frame"] for r in pts], "o-", **style)
            if kind != "exact":
                axes[1, col].plot(xs, [r["edges_per_body"] for r in pts], "o-", **style)
        axes[0, col].set_yscale("log")
        axes[1, col].set_yscale("symlog", linthresh=EDGES_LINTHRESH)  # a scene with no edge draws at 0
        for ax, ylabel in ((axes[0, col], "ms per frame"), (axes[1, col], "edges per body (directed)")):
            ax.set(xlabel=xlabel, ylabel=ylabel)
            if sweep == "n":
                ax.set_xscale("log")
            ax.grid(alpha=0.3, which="both")
            ax.legend(fontsize=8)
    axes[0, 0].set_title(f"against N at φ = {sc['packing']:g}")
    axes[0, 1].set_title(f"against density at N = {sc['density_n']}")
    return save_figure(fig, path)

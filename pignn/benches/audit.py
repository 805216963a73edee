"""The simulator audit of DESIGN §2: every engine on the same seeded scenes, measured against the exact one.

``run_audit(cfg, out_dir)`` takes the plain dict of ``conf/audit.yaml`` and writes
``audit.md`` (tables + a paragraph computed from the numbers), ``audit.json`` and
``audit.png``. Definitions (per scene, then averaged over scenes unless said):

- energy drift: elastic conditions max_k |E(k) − E(0)| / E(0); inelastic ones
  max_k |E(k) − E_ref(k)| / E(0), E_ref from the reference (exact) engine;
- momentum drift (free space only): max_k |P(k) − P(0)| / Σ m |v(0)|;
- penetration: max over scenes and frames of the deepest pair or wall overlap / radius;
- position error at frame k: mean over bodies of |p(k) − p_ref(k)| (m);
- µs per frame: wall time of the whole rollout / steps.
"""
from __future__ import annotations

import json
import math
import time
from pathlib import Path

import numpy as np

from ..data.sampler import SamplerConfig, sample_scenes
from ..physics import quantities as q
from ..physics.engines import engine_runner
from ..physics.pymunk_engine import PRESETS
from ..physics.pymunk_engine import rollout as pymunk_rollout
from ..physics.scene import Scene, atomic_write_text, is_elastic

ERR_FLOOR = 1e-9  # m; position errors below this are drawn at the floor of the log plot
BUG_FRICTION = 0.4  # the scene's μ in the "frictions multiply" row


def run_audit(cfg: dict, out_dir) -> dict:
    """Run the audit of ``cfg`` (the dict of conf/audit.yaml) and write its files into ``out_dir``."""
    _check(cfg)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    frames = [int(k) for k in cfg["error_frames"] if 0 < int(k) <= int(cfg["steps"])]
    runners = {name: engine_runner(spec) for name, spec in cfg["engines"].items()}
    blocks = [(c, int(n)) for c in cfg["conditions"] for n in cfg["n_bodies"]]
    total = len(blocks) * int(cfg["n_scenes"]) * len(runners)
    rows, curves = [], {}
    with _progress(total, cfg.get("progress", True), "audit") as bar:
        for cond, n in blocks:
            scenes = _scenes(cfg, cond, n)
            for name, row, curve in _audit_block(cfg, cond, n, scenes, runners, frames, bar):
                rows.append(row)
                curves[f"{cond}/N={n}/{name}"] = curve
    bugs = measure_bugs(int(cfg["bugs"]["trials"]), int(cfg["seed"])) if cfg["bugs"]["enabled"] else []
    table = markdown_table(rows, frames)
    result = {"config": cfg, "rows": rows, "bugs": bugs, "curves": curves, "markdown_table": table,
              "summary": summary(rows, cfg["reference"], frames)}
    _write(result, out_dir, frames)
    return result


def _check(cfg: dict) -> None:
    for key in ("seed", "n_scenes", "n_bodies", "steps", "error_frames", "reference", "conditions", "engines"):
        if key not in cfg:
            raise ValueError(f"audit config: missing key '{key}'")
    if int(cfg["n_scenes"]) < 1 or int(cfg["steps"]) < 1:
        raise ValueError("audit config: 'n_scenes' and 'steps' must be >= 1")
    if cfg["reference"] not in cfg["engines"]:
        raise ValueError(f"audit config: reference '{cfg['reference']}' is not one of the engines")
    for name, spec in cfg["engines"].items():
        if spec.get("engine") not in ("pymunk", "exact"):
            raise ValueError(f"audit config: engines.{name}.engine must be pymunk or exact")


def _scenes(cfg: dict, cond: str, n: int) -> list:
    spec = cfg["conditions"][cond]
    e = float(spec["restitution"])
    half = float(cfg["box_spread"]) * math.sqrt(n)
    box = (-half, -half, half, half) if spec.get("box") else None
    sampler = SamplerConfig(n_bodies=(n,), restitution=(e, e), box=box, spread=float(cfg["box_spread"]),
                            steps=int(cfg["steps"]))
    return sample_scenes(sampler, int(cfg["n_scenes"]), seed=int(cfg["seed"]))


def _audit_block(cfg, cond, n, scenes, runners, frames, bar):
    """Yield (engine name, row, mean position error per frame) for one condition and body count."""
    steps, ref_name = int(cfg["steps"]), cfg["reference"]
    trajs, times = {}, {}
    for name in [ref_name] + [k for k in runners if k != ref_name]:  # reference first: others need it
        trajs[name], times[name] = [], []
        runners[name](scenes[0], 1)  # warm-up (imports, caches), kept out of the timing
        for scene in scenes:
            t0 = time.perf_counter()
            trajs[name].append(runners[name](scene, steps))
            times[name].append((time.perf_counter() - t0) / steps * 1e6)
            bar.update(1)
    for name in runners:
        per = [scene_metrics(s, t, r) for s, t, r in zip(scenes, trajs[name], trajs[ref_name])]
        err = np.mean([p["position_error"] for p in per], axis=0)  # (steps+1,)
        row = {"condition": cond, "n_bodies": n, "engine": name, "restitution": scenes[0].restitution,
               "energy_drift": float(np.mean([p["energy_drift"] for p in per])),
               "momentum_drift": None if scenes[0].box is not None else
               float(np.mean([p["momentum_drift"] for p in per])),
               "penetration": float(np.max([p["penetration"] for p in per])),
               "position_error": {str(k): float(err[k]) for k in frames},
               "collisions": float(np.mean([t.collisions for t in trajs[name]]))
               if all(t.collisions is not None for t in trajs[name]) else None,
               "us_per_frame": float(np.mean(times[name]))}
        yield name, row, err.tolist()


def scene_metrics(scene, traj, ref) -> dict:
    """Energy/momentum drift, penetration and per-frame position error of ``traj`` against ``ref``."""
    m, r = scene.masses, scene.radii
    energy = q.kinetic_energy(traj.velocities, m)
    e0 = float(energy[0])
    if is_elastic(scene.restitution):
        drift = np.abs(energy - e0) / e0
    else:
        drift = np.abs(energy - q.kinetic_energy(ref.velocities, m)) / e0
    mom = q.momentum(traj.velocities, m)
    mom_drift = np.linalg.norm(mom - mom[0], axis=-1) / q.momentum_scale(traj.velocities[0], m)
    pen = np.maximum(q.penetration(traj.positions, r), q.wall_penetration(traj.positions, r, scene.box))
    err = np.linalg.norm(traj.positions - ref.positions, axis=-1).mean(axis=-1)
    return {"energy_drift": float(drift.max()), "momentum_drift": float(mom_drift.max()),
            "penetration": float(pen.max()), "position_error": err}


def _fmt(x) -> str:
    if x is None:
        return "—"
    if x == 0:
        return "0"
    return f"{x:.2e}" if abs(x) < 1e-2 or abs(x) >= 1e4 else f"{x:.3g}"


def markdown_table(rows: list, frames: list) -> str:
    head = (["condition", "N", "engine", "energy drift", "momentum drift", "max penetration / r"]
            + [f"pos. err. @{k} (m)" for k in frames] + ["contacts / scene", "µs / frame"])
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for row in rows:
        cells = ([row["condition"], str(row["n_bodies"]), row["engine"], _fmt(row["energy_drift"]),
                  _fmt(row["momentum_drift"]), _fmt(row["penetration"])]
                 + [_fmt(row["position_error"][str(k)]) for k in frames]
                 + [_fmt(row["collisions"]), f"{row['us_per_frame']:.0f}"])
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def summary(rows: list, reference: str, frames: list) -> str:
    """'What each fix buys', computed from the rows (means over every condition and body count)."""
    def mean(engine, key, frame=None, elastic=None):
        vals = [r[key] if frame is None else r[key][str(frame)] for r in rows if r["engine"] == engine
                and (elastic is None or elastic == is_elastic(r["restitution"]))]
        vals = [v for v in vals if v is not None]
        return float(np.mean(vals)) if vals else float("nan")

    engines = list(dict.fromkeys(r["engine"] for r in rows))
    k = frames[0] if frames else None
    parts = []
    if "naive" in engines and "corrected-1" in engines:
        a, b = mean("naive", "energy_drift", elastic=True), mean("corrected-1", "energy_drift", elastic=True)
        c, d = mean("naive", "energy_drift", elastic=False), mean("corrected-1", "energy_drift", elastic=False)
        parts.append(f"The corrected settings alone (same 1 step per frame) take the mean elastic energy drift "
                     f"from {_fmt(a)} (naive) to {_fmt(b)} ({_ratio(a, b)} smaller), and the inelastic energy "
                     f"error vs {reference} from {_fmt(c)} to {_fmt(d)} ({_ratio(c, d)} smaller; what is left "
                     f"is contacts resolved up to a step late, which substeps shrink).")
    pens = ", ".join(f"{_fmt(max_of(rows, e))} ({e})" for e in engines if e != reference)
    parts.append(f"The deepest penetration (in radii) is set mostly by the step size: {pens}.")
    subs = [e for e in engines if e.startswith("corrected-")]
    if k is not None and len(subs) > 1:
        errs = ", ".join(f"{_fmt(mean(e, 'position_error', k))} m ({e.split('-')[1]} substeps, "
                         f"{mean(e, 'us_per_frame'):.0f} µs/frame)" for e in subs)
        parts.append(f"Substeps then buy accuracy: the mean position error at frame {k} vs {reference} is {errs}.")
    if k is not None and "naive" in engines and subs:
        best = min(subs, key=lambda e: mean(e, "position_error", k))
        parts.append(f"Naive pymunk is off by {_fmt(mean('naive', 'position_error', k))} m at frame {k}; "
                     f"{best} is {_ratio(mean('naive', 'position_error', k), mean(best, 'position_error', k))} "
                     f"closer to {reference}.")
    if reference in engines:
        parts.append(f"The {reference} engine costs {mean(reference, 'us_per_frame'):.0f} µs per frame.")
    return " ".join(parts)


def max_of(rows, engine) -> float:
    return max(r["penetration"] for r in rows if r["engine"] == engine)


def _ratio(a, b) -> str:
    if not (np.isfinite(a) and np.isfinite(b)):
        return "n/a"
    return f"{a / b:.3g}×" if b > 0 else "infinitely"


def _write(result: dict, out_dir: Path, frames: list) -> None:
    cfg = result["config"]
    md = ["# Simulator audit", "",
          f"{cfg['n_scenes']} seeded scenes (seed {cfg['seed']}) per condition and body count, "
          f"{cfg['steps']} frames of 0.1 s, every engine on the same scenes, compared against "
          f"`{cfg['reference']}`. Per scene, then the mean over scenes: energy drift max_k |E(k) − E(0)| / E(0) "
          f"(elastic) or max_k |E(k) − E_ref(k)| / E(0) (inelastic); momentum drift max_k |P(k) − P(0)| / "
          f"Σ m|v(0)| (free space only); position error = mean over bodies of |p(k) − p_ref(k)|. Penetration "
          f"is the maximum over scenes and frames (pairs and walls, in radii). See `pignn/benches/audit.py`.", "",
          result["markdown_table"], "", "## What each fix buys", "", result["summary"], ""]
    if result["bugs"]:
        md += ["Per bug (naive → corrected, physics in brackets): " + "; ".join(
            f"{b['bug']}: {_fmt(b['naive'])} → {_fmt(b['corrected'])} ({_fmt(b['physical'])})"
            for b in result["bugs"]) + ".", ""]
        md += ["## Simulator bugs (DESIGN §2): bug → measured effect", "", bugs_markdown(result["bugs"]), ""]
    md += ["![audit](audit.png)", ""]
    atomic_write_text(out_dir / "audit.md", "\n".join(md))
    data = {k: v for k, v in result.items() if k != "markdown_table"}
    atomic_write_text(out_dir / "audit.json", json.dumps(data, indent=1, default=float) + "\n")
    plot(result, out_dir / "audit.png")


def plot(result: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows, curves, ref = result["rows"], result["curves"], result["config"]["reference"]
    fig, (ax0, ax1) = plt.subplots(1, 2, figsize=(12, 4.5))
    first = rows[0]["condition"], rows[0]["n_bodies"]
    for key, err in curves.items():
        cond, n, engine = key.split("/")
        if (cond, int(n[2:])) == first and engine != ref:
            ax0.semilogy(np.arange(1, len(err)), np.maximum(err[1:], ERR_FLOOR), label=engine)
    ax0.set(xlabel="frame", ylabel=f"mean position error vs {ref} (m, floored at {ERR_FLOOR:g})",
            title=f"{first[0]}, N={first[1]} (mean over scenes)")
    ax0.legend()
    conds = list(dict.fromkeys((r["condition"], r["n_bodies"]) for r in rows))
    engines = list(dict.fromkeys(r["engine"] for r in rows))
    width = 0.8 / len(engines)
    for j, engine in enumerate(engines):
        vals = [next(r["energy_drift"] for r in rows if (r["condition"], r["n_bodies"]) == c and r["engine"] == engine)
                for c in conds]
        ax1.bar(np.arange(len(conds)) + j * width, np.maximum(vals, 1e-16), width, label=engine, log=True)
    ax1.set_xticks(np.arange(len(conds)) + 0.4 - width / 2, [f"{c}\nN={n}" for c, n in conds], fontsize=7,
                   rotation=30)
    ax1.set_ylim(top=100.0)  # room for the legend above the bars
    ax1.set(ylabel="energy drift (floored at 1e-16)", title="energy drift (elastic: vs E(0); inelastic: vs reference)")
    ax1.legend(fontsize=7, ncol=len(engines), loc="upper center")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


class _NoBar:
    def update(self, k):
        pass

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False


def _progress(total, enabled, desc):
    if not enabled:
        return _NoBar()
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit="rollout")


# --- the individual simulator bugs of DESIGN §2 -------------------------------------------------
# Each bug: what is measured, its physical value, the corrected setting(s) that fix it and a
# function (settings, rng, trials) -> measured value on tiny hand-built scenes.

def _effective_e_pair(settings, rng, trials):
    s = Scene([[0, 0], [3, 0]], [[1, 0], [-1, 0]], [1, 1], [0.5, 0.5], restitution=0.5)
    v = pymunk_rollout(s, 30, preset=settings).velocities[-1]
    return float(abs(v[1, 0] - v[0, 0]) / 2.0)


def _effective_e_wall(settings, rng, trials):
    s = Scene([[0, 0]], [[1, 0]], [1], [0.5], restitution=0.5, box=(-3, -3, 3, 3))
    return float(abs(pymunk_rollout(s, 40, preset=settings).velocities[-1, 0, 0]))


def _friction_loss(settings, rng, trials):
    """Energy lost in one elastic oblique hit of equal disks (impact parameter 0.1-0.9 of r1+r2)."""
    loss = []
    for b in rng.uniform(0.1, 0.9, size=max(1, trials // 4)):
        s = Scene([[0, 0], [2.5, b]], [[2, 0], [0, 0]], [1, 1], [0.5, 0.5])
        v = pymunk_rollout(s, 15, preset=settings).velocities
        loss.append(1.0 - q.kinetic_energy(v[-1], s.masses) / q.kinetic_energy(v[0], s.masses))
    return float(np.mean(loss))


def effective_friction(settings, mu: float = BUG_FRICTION) -> float:
    """The friction coefficient pymunk applies, |J_t| / J_n, in a sliding hit of a scene of friction μ.

    Two equal disks (1 kg, r = 0.5 m) meet head-on along x at ±1 m/s, both spinning at 20 rad/s: the
    normal is x exactly, and the contact points slip by 20 m/s, so the contact slides for any μ below
    1.67 (stick would take m_t |s| = 3.3 N s, μ J_n is 2 μ N s). J_n and J_t are the changes of the
    second disk's x and y momentum.
    """
    s = Scene([[0, 0], [3, 0]], [[1, 0], [-1, 0]], [1, 1], [0.5, 0.5], friction=mu, angular_velocities=[20, 20])
    v = pymunk_rollout(s, 30, preset=settings).velocities
    dv = v[-1, 1] - v[0, 1]
    return float(abs(dv[1]) / abs(dv[0]))


def _frictions_multiply(settings, rng, trials):
    return effective_friction(settings, BUG_FRICTION)


def _tunnelling(settings, rng, trials):
    """Share of head-on-ish hits of small disks (r = 0.2 m, ±3 m/s) that pymunk never sees."""
    missed = 0
    for _ in range(trials):
        s = Scene([[0, 0], [rng.uniform(1.0, 3.0), rng.uniform(-0.39, 0.39)]], [[3, 0], [-3, 0]],
                  [1, 1], [0.2, 0.2])
        missed += pymunk_rollout(s, 10, preset=settings).collisions == 0
    return missed / trials


def _wall_leak(settings, rng, trials):
    """Share of small fast disks (r = 0.2 m, 3 m/s) found wholly outside a 4 m box after 2 s.

    "Wholly outside" (centre past the wall by more than r) does not count the up to
    v·dt − r = 0.1 m a disk may overlap a thick wall for one step before it bounces.
    """
    leaked = 0
    for _ in range(trials):
        a = rng.uniform(0, 2 * np.pi)
        s = Scene([rng.uniform(-1.7, 1.7, size=2)], [[3 * np.cos(a), 3 * np.sin(a)]], [1], [0.2],
                  box=(-2, -2, 2, 2))
        leaked += bool((np.abs(pymunk_rollout(s, 20, preset=settings).positions[-1]) > 2.0 + 0.2).any())
    return leaked / trials


def _slop(settings, rng, trials):
    """Overlap / r left after a plastic (e = 0) head-on hit."""
    s = Scene([[0, 0], [3.05, 0]], [[1, 0], [-1, 0]], [1, 1], [0.5, 0.5], restitution=0.0)
    p = pymunk_rollout(s, 30, preset=settings).positions[-1]
    return float(max(0.0, 1.0 - np.linalg.norm(p[0] - p[1])) / 0.5)


def _squeeze(settings, rng, trials):
    """Energy lost when a light disk is hit from both sides at once by disks 10x heavier (e = 1)."""
    s = Scene([[0, 0], [1.05, 0], [2.1, 0]], [[2, 0], [0, 0], [-2, 0]], [10, 1, 10], [0.5] * 3)
    v = pymunk_rollout(s, 5, preset=settings).velocities
    return float(1.0 - q.kinetic_energy(v[-1], s.masses) / q.kinetic_energy(v[0], s.masses))


BUGS = [  # (bug, measured as, physical value, corrected fields it depends on, measure)
    ("elasticities multiply (pair)", "effective e of a head-on hit, e = 0.5", 0.5, ("elasticity",), _effective_e_pair),
    ("elasticities multiply (wall)", "effective e of a wall hit, e = 0.5", 0.5, ("elasticity",), _effective_e_wall),
    ("friction drains energy", "energy lost per oblique elastic hit", 0.0, ("friction", "rotation"), _friction_loss),
    ("tunnelling", "share of r = 0.2 m, ±3 m/s hits missed", 0.0, ("substeps",), _tunnelling),
    ("thin walls leak", "share of r = 0.2 m, 3 m/s disks wholly outside the box", 0.0, ("walls", "substeps"), _wall_leak),
    ("collision slop", "overlap / r left after a plastic hit", 0.0, ("collision_slop",), _slop),
    ("too few iterations", "energy lost, light disk squeezed by two 10x heavier", 0.0, ("iterations",), _squeeze),
    # last, so that the rows before keep their random trials (seeded by the row's index)
    ("frictions multiply", f"effective μ, tangential / normal impulse of a sliding hit, μ = {BUG_FRICTION:g}",
     BUG_FRICTION, ("friction_rule",), _frictions_multiply),
]


def measure_bugs(trials: int, seed: int) -> list:
    """Each bug under naive, corrected, corrected at 1 step/frame, and corrected with its fix reverted."""
    from dataclasses import replace

    naive, corrected = PRESETS["naive"], PRESETS["corrected"]
    out = []
    for k, (bug, measured, physical, fix, fn) in enumerate(BUGS):
        reverted = replace(corrected, **{f: getattr(naive, f) for f in fix})
        variants = {"naive": naive, "corrected": corrected, "corrected_1step": replace(corrected, substeps=1),
                    "reverted": reverted}
        row = {"bug": bug, "measured": measured, "physical": physical,
               "reverted_setting": ", ".join(f"{f}={getattr(naive, f)}" for f in fix)}
        for name, settings in variants.items():
            row[name] = fn(settings, np.random.default_rng([seed, k]), trials)  # same trials for every variant
        out.append(row)
    return out


def bugs_markdown(bugs: list) -> str:
    c = PRESETS["corrected"]
    head = ["bug", "measured as", "physics", "naive", f"corrected ({c.substeps} substeps)",
            "corrected, 1 step/frame", "corrected with the fix reverted"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for b in bugs:
        lines.append("| " + " | ".join([b["bug"], b["measured"], _fmt(b["physical"]), _fmt(b["naive"]),
                                         _fmt(b["corrected"]), _fmt(b["corrected_1step"]),
                                         f"{_fmt(b['reverted'])} ({b['reverted_setting']})"]) + " |")
    return "\n".join(lines)

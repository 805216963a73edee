"""The metrics of DESIGN §6: one definition, used by every report and benchmark.

For a scene with truth P(k), V(k) and prediction P̂(k), V̂(k), k = 1..T:

- err_i(k) = |P̂_i(k) − P_i(k)| (m); ``accuracy@τ`` is the share of body-frames with
  err_i(k) ≤ τ r_i, pooled over every body-frame of every scene (a 5-body scene
  weighs 2.5 times a 2-body one); ``accuracy`` is τ = HEADLINE_TAU.
- ``ade_over_r``: mean of err/r over the same pooled body-frames; ``fde_over_r``:
  mean of err/r over the bodies of every scene at its last frame k = T.
- ε_E(k) = |E(V̂(k)) − E(V(k))| / E(V(0)), ε_P(k) = |Σ m V̂(k) − Σ m V(k)| / Σ m_i |v_i(0)|.
- δ(k) = max over pairs of (r_i + r_j − d_ij) / min(r_i, r_j), ≥ 0, of the
  *prediction*; in a box the deepest wall excursion over r_i counts too (the max of both).
- ``energy_rate`` / ``momentum_rate``: share of scene-frames with ε ≤ CONSERVATION_TOL;
  ``compliance``: share with ε_E ≤ CONSERVATION_TOL, ε_P ≤ CONSERVATION_TOL and
  δ ≤ PENETRATION_TOL. Frame shares and means of ε and δ are pooled over scene-frames.
- ``accuracy_se`` / ``compliance_se`` (of the whole set, not per group): the standard error of
  ``accuracy`` / ``compliance`` with the scenes as the sampled units (:func:`pooled_share_se`): how
  far another draw of as many scenes from the same generator would move the pooled share, one
  standard deviation.
- ``valid_time``: k* / T, k* the first frame (1-based) at which any body's
  err > VALID_TAU r; T / T = 1.0 when no frame fails. A failure at frame 7 of 10
  gives 0.7, a failure at frame 1 gives 1/T. Averaged over scenes.

Rough scenes (DESIGN §1, a truth with ``angular_velocities`` ω (T+1, N)): E includes ½ Σ I ω²
(I = ½ m r², uniform disks), and three more numbers are kept, pooled over the rough scenes only:

- ``spin_accuracy``: share of body-frames whose rim-speed error |ω̂_i(k) − ω_i(k)| r_i ≤ SPIN_TOL;
  ``spin_error``: its mean (m/s).
- ε_L(k) = |L̂(k) − L(k)| / (Σ m_i |p_i(0) × v_i(0)| + Σ I_i |ω_i(0)|), L = Σ m p × v + Σ I ω about
  the origin, in free space only (walls take angular momentum): ``angular_momentum_error`` (mean),
  ``angular_momentum_error_max`` and ``angular_momentum_rate`` (share of frames with ε_L ≤ CONSERVATION_TOL).

A prediction without ω for a rough truth holds ω at its frame-0 value (what a model that ignores
spin predicts). A smooth truth (no ω) keeps every number above as it was and reports no spin metric;
a set that holds rough scenes also reports its ``_rough`` and ``_smooth`` groups.

A diverged rollout (``Trajectory.diverged`` or a non-finite prediction) counts in
``n_diverged``; its non-finite errors become +inf, so they fail every threshold.
A scene at rest (E(V(0)) = 0 or Σ m|v(0)| = 0) scores 0 where the prediction matches
and +inf elsewhere.

Every number is built from per-scene sufficient statistics (:func:`scene_stats`),
so :func:`aggregate` and :class:`RolloutMetrics` run the same reduction.
"""
from __future__ import annotations

import math
from typing import Sequence

import numpy as np
import torch
from torchmetrics import Metric
from torchmetrics.utilities import dim_zero_cat

from ..physics.quantities import kinetic_energy, momentum, momentum_scale, penetration, wall_penetration
from ..physics.scene import is_elastic

ACCURACY_TAUS = (0.1, 0.25, 0.5, 1.0)  # thresholds on err / r
HEADLINE_TAU = 0.5  # err ≤ 0.5 r: the headline "accuracy"
VALID_TAU = HEADLINE_TAU  # err > 0.5 r ends the valid prediction time
CONSERVATION_TOL = 0.01  # ε_E, ε_P at or below this count as conserved
PENETRATION_TOL = 0.05  # δ at or below this (5 % of the smaller radius) counts as no penetration
SPIN_TOL = 0.1  # m/s; a rim-speed error |ω̂ − ω| r at or below this counts as the right spin

# Per-scene sufficient statistics, one float each; sums unless listed in _MAX_STATS.
_HIT_KEYS = tuple(f"hits@{tau}" for tau in ACCURACY_TAUS)
STAT_KEYS = (("n_bodies", "elastic", "box", "body_frames") + _HIT_KEYS
             + ("sum_err_r", "final_bodies", "sum_final_err_r", "frames",
                "sum_energy", "max_energy", "sum_momentum", "max_momentum", "sum_pen", "max_pen",
                "energy_ok", "momentum_ok", "compliant", "valid_time", "scenes", "diverged",
                # rough scenes only (0 in a smooth scene's row): spin per body-frame, ε_L per free frame
                "rough", "spin_body_frames", "spin_ok", "sum_spin_err",
                "l_frames", "sum_l", "max_l", "l_ok"))
_MAX_STATS = ("max_energy", "max_momentum", "max_pen", "max_l")
_COUNT_KEYS = ("n_scenes", "n_diverged", "n_rough")  # reported as int


def _ratio(num: np.ndarray, den: float) -> np.ndarray:
    """num / den, where a zero denominator gives 0 for a zero numerator and inf otherwise."""
    if den > 0:
        return num / den
    return np.where(num == 0, 0.0, np.inf)


def _finite_or_inf(a: np.ndarray) -> np.ndarray:
    return np.where(np.isfinite(a), a, np.inf)


def disk_inertia(masses: np.ndarray, radii: np.ndarray) -> np.ndarray:
    """I = ½ m r² (N,) kg m²: uniform disks (DESIGN §1, ``Scene.inertia``)."""
    return 0.5 * masses * radii**2


def rotational_energy(spin: np.ndarray, inertia: np.ndarray) -> np.ndarray:
    """½ Σ I ω², spin (..., N) rad/s; shape (...)."""
    return 0.5 * np.einsum("n,...n->...", inertia, spin * spin)


def angular_momentum(pos: np.ndarray, vel: np.ndarray, spin: np.ndarray, masses: np.ndarray,
                     inertia: np.ndarray) -> np.ndarray:
    """L = Σ m p × v + Σ I ω about the origin; pos, vel (..., N, 2), spin (..., N); shape (...)."""
    orbital = pos[..., 0] * vel[..., 1] - pos[..., 1] * vel[..., 0]
    return np.einsum("n,...n->...", masses, orbital) + np.einsum("n,...n->...", inertia, spin)


def angular_momentum_scale(pos0: np.ndarray, vel0: np.ndarray, spin0: np.ndarray, masses: np.ndarray,
                           inertia: np.ndarray) -> float:
    """Σ m_i |p_i(0) × v_i(0)| + Σ I_i |ω_i(0)|: the denominator of ε_L (DESIGN §6)."""
    orbital = pos0[:, 0] * vel0[:, 1] - pos0[:, 1] * vel0[:, 0]
    return float(np.sum(masses * np.abs(orbital)) + np.sum(inertia * np.abs(spin0)))


def errors_from_arrays(true_pos, true_vel, pred_pos, pred_vel, masses, radii, box=None,
                       true_spin=None, pred_spin=None) -> dict:
    """Per-frame errors of one scene, k = 1..T.

    true_pos, true_vel, pred_pos, pred_vel (T+1, N, 2) with frame 0 the input state;
    masses, radii (N,); box (xmin, ymin, xmax, ymax) or None. Returns
    ``err`` (T, N) m, ``err_over_r`` (T, N), ``energy_error``, ``momentum_error``,
    ``penetration`` (T,), and booleans ``energy_ok``, ``momentum_ok``,
    ``penetration_ok``, ``compliant`` (T,).

    A rough scene gives ``true_spin`` ω (T+1, N) rad/s, and ``pred_spin`` (T+1, N) or None (ω held at
    ``true_spin[0]``): the energies then include ½ Σ I ω², and the result also holds ``spin_err``
    (T, N) m/s (the rim-speed error |ω̂ − ω| r), ``spin_ok`` (T, N) and, in free space only,
    ``angular_momentum_error`` and ``angular_momentum_ok`` (T,).
    """
    # C-contiguous float64 everywhere: numpy's reductions sum in a layout-dependent order,
    # and RolloutMetrics must reproduce aggregate() to the last bit
    P, V, Ph, Vh, m, r = (np.ascontiguousarray(a, dtype=np.float64)
                          for a in (true_pos, true_vel, pred_pos, pred_vel, masses, radii))
    if not (P.shape == V.shape == Ph.shape == Vh.shape) or P.ndim != 3 or P.shape[1:] != (len(m), 2):
        raise ValueError(f"truth and prediction must share shape (T+1, N, 2) with N = {len(m)}; got "
                         f"{P.shape}, {V.shape}, {Ph.shape}, {Vh.shape}")
    if len(P) < 2:
        raise ValueError("a rollout needs at least one predicted frame (T ≥ 1)")
    W, Wh = _spins(true_spin, pred_spin, P.shape[:2])
    with np.errstate(invalid="ignore", over="ignore"):
        err = _finite_or_inf(np.linalg.norm(Ph[1:] - P[1:], axis=-1))
        e_true, e_pred, e_zero = kinetic_energy(V[1:], m), kinetic_energy(Vh[1:], m), kinetic_energy(V[0], m)
        if W is not None:  # rough: the spin's energy counts too (a smooth scene's sums stay as they were)
            inertia = disk_inertia(m, r)
            e_true, e_pred = e_true + rotational_energy(W[1:], inertia), e_pred + rotational_energy(Wh[1:], inertia)
            e_zero = e_zero + rotational_energy(W[0], inertia)
        energy = _finite_or_inf(_ratio(np.abs(e_pred - e_true), float(e_zero)))
        dp = np.linalg.norm(momentum(Vh[1:], m) - momentum(V[1:], m), axis=-1)
        mom = _finite_or_inf(_ratio(dp, momentum_scale(V[0], m)))
        pen = np.maximum(penetration(Ph[1:], r), wall_penetration(Ph[1:], r, box))
        pen = _finite_or_inf(pen)
    energy_ok, momentum_ok = energy <= CONSERVATION_TOL, mom <= CONSERVATION_TOL
    penetration_ok = pen <= PENETRATION_TOL
    out = {"err": err, "err_over_r": err / r, "energy_error": energy, "momentum_error": mom,
           "penetration": pen, "energy_ok": energy_ok, "momentum_ok": momentum_ok,
           "penetration_ok": penetration_ok, "compliant": energy_ok & momentum_ok & penetration_ok}
    if W is not None:
        out.update(_spin_errors(P, V, W, Ph, Vh, Wh, m, r, box))
    return out


def _spins(true_spin, pred_spin, shape) -> tuple:
    """(ω, ω̂) as float64 (T+1, N), or (None, None) for a smooth truth; a missing ω̂ holds ω(0)."""
    if true_spin is None:
        return None, None
    W = np.ascontiguousarray(true_spin, dtype=np.float64)
    Wh = (np.ascontiguousarray(np.broadcast_to(W[0], W.shape)) if pred_spin is None
          else np.ascontiguousarray(pred_spin, dtype=np.float64))
    if not W.shape == Wh.shape == tuple(shape):
        raise ValueError(f"angular velocities must have shape (T+1, N) = {tuple(shape)}; got {W.shape}, {Wh.shape}")
    return W, Wh


def _spin_errors(P, V, W, Ph, Vh, Wh, m, r, box) -> dict:
    """The rough scene's extra errors (see :func:`errors_from_arrays`), k = 1..T."""
    inertia = disk_inertia(m, r)
    with np.errstate(invalid="ignore", over="ignore"):
        spin_err = _finite_or_inf(np.abs(Wh[1:] - W[1:]) * r)
        out = {"spin_err": spin_err, "spin_ok": spin_err <= SPIN_TOL}
        if box is None:  # walls take angular momentum about the origin: free space only
            dl = np.abs(angular_momentum(Ph[1:], Vh[1:], Wh[1:], m, inertia)
                        - angular_momentum(P[1:], V[1:], W[1:], m, inertia))
            eps_l = _finite_or_inf(_ratio(dl, angular_momentum_scale(P[0], V[0], W[0], m, inertia)))
            out.update(angular_momentum_error=eps_l, angular_momentum_ok=eps_l <= CONSERVATION_TOL)
    return out


def scene_errors(scene, truth, pred) -> dict:
    """Per-frame errors of one :class:`Scene` with its truth and predicted :class:`Trajectory`.

    See :func:`errors_from_arrays` for the keys; shapes (T, N) and (T,), k = 1..T.
    """
    return errors_from_arrays(truth.positions, truth.velocities, pred.positions, pred.velocities,
                              scene.masses, scene.radii, scene.box, getattr(truth, "angular_velocities", None),
                              getattr(pred, "angular_velocities", None))


def valid_time(err_over_r: np.ndarray) -> float:
    """k* / T for the first frame k* (1-based) with any err > VALID_TAU r; 1.0 if none. err_over_r (T, N)."""
    bad = np.flatnonzero((err_over_r > VALID_TAU).any(axis=1))
    T = len(err_over_r)
    return float(bad[0] + 1) / T if bad.size else 1.0


def scene_stats(errors: dict, restitution: float = 1.0, box=None, diverged: bool = False) -> np.ndarray:
    """Sufficient statistics of one scene, a float64 vector ordered as :data:`STAT_KEYS`."""
    er = errors["err_over_r"]
    T, n = er.shape
    eps_e, eps_p, pen = errors["energy_error"], errors["momentum_error"], errors["penetration"]
    spin_err = errors.get("spin_err")
    eps_l = errors.get("angular_momentum_error")
    diverged = bool(diverged) or not (np.isfinite(er).all() and np.isfinite(eps_e).all()
                                      and np.isfinite(eps_p).all()
                                      and (spin_err is None or np.isfinite(spin_err).all()))
    s = {"n_bodies": n, "elastic": float(is_elastic(restitution)), "box": float(box is not None),
         "body_frames": er.size, "sum_err_r": er.sum(), "final_bodies": n, "sum_final_err_r": er[-1].sum(),
         "frames": T, "sum_energy": eps_e.sum(), "max_energy": eps_e.max(),
         "sum_momentum": eps_p.sum(), "max_momentum": eps_p.max(), "sum_pen": pen.sum(), "max_pen": pen.max(),
         "energy_ok": errors["energy_ok"].sum(), "momentum_ok": errors["momentum_ok"].sum(),
         "compliant": errors["compliant"].sum(), "valid_time": valid_time(er), "scenes": 1,
         "diverged": float(diverged), "rough": float(spin_err is not None),
         "spin_body_frames": 0, "spin_ok": 0, "sum_spin_err": 0.0, "l_frames": 0, "sum_l": 0.0, "max_l": 0.0,
         "l_ok": 0}
    if spin_err is not None:
        s.update(spin_body_frames=spin_err.size, spin_ok=errors["spin_ok"].sum(), sum_spin_err=spin_err.sum())
    if eps_l is not None:
        s.update(l_frames=eps_l.size, sum_l=eps_l.sum(), max_l=eps_l.max(), l_ok=errors["angular_momentum_ok"].sum())
    for key, tau in zip(_HIT_KEYS, ACCURACY_TAUS):
        s[key] = (er <= tau).sum()
    return np.array([float(s[k]) for k in STAT_KEYS])


def _reduce(rows: np.ndarray) -> dict[str, float]:
    """Metrics of DESIGN §6 from stacked per-scene statistics rows (S, len(STAT_KEYS))."""
    col = {k: rows[:, i] for i, k in enumerate(STAT_KEYS)}
    tot = {k: (v.max() if k in _MAX_STATS else v.sum()) for k, v in col.items()}
    out = {}
    for key, tau in zip(_HIT_KEYS, ACCURACY_TAUS):
        out[f"accuracy@{tau}"] = tot[key] / tot["body_frames"]
    out["accuracy"] = out.pop(f"accuracy@{HEADLINE_TAU}")
    frames = tot["frames"]
    out.update({
        "ade_over_r": tot["sum_err_r"] / tot["body_frames"],
        "fde_over_r": tot["sum_final_err_r"] / tot["final_bodies"],
        "energy_error": tot["sum_energy"] / frames, "energy_error_max": tot["max_energy"],
        "momentum_error": tot["sum_momentum"] / frames, "momentum_error_max": tot["max_momentum"],
        "penetration_max": tot["max_pen"], "penetration_mean": tot["sum_pen"] / frames,
        "energy_rate": tot["energy_ok"] / frames, "momentum_rate": tot["momentum_ok"] / frames,
        "compliance": tot["compliant"] / frames, "valid_time": tot["valid_time"] / tot["scenes"],
        "n_scenes": tot["scenes"], "n_diverged": tot["diverged"]})
    if tot["spin_body_frames"] > 0:  # rough scenes among these: their spin, pooled over them alone
        out.update({"spin_accuracy": tot["spin_ok"] / tot["spin_body_frames"],
                    "spin_error": tot["sum_spin_err"] / tot["spin_body_frames"], "n_rough": tot["rough"]})
    if tot["l_frames"] > 0:  # and those of them in free space: ε_L
        out.update({"angular_momentum_error": tot["sum_l"] / tot["l_frames"],
                    "angular_momentum_error_max": tot["max_l"], "angular_momentum_rate": tot["l_ok"] / tot["l_frames"]})
    return {k: int(v) if k in _COUNT_KEYS else float(v) for k, v in out.items()}


def pooled_share_se(hits: np.ndarray, counts: np.ndarray) -> float:
    """Standard error of the pooled share Σ hits / Σ counts over S scenes, each scene one sampled
    unit (its body-frames are not independent: one bad contact spoils a scene's rest). The delta
    method for a ratio of sums, with the S / (S − 1) correction; it matches a bootstrap over scenes
    to the third decimal on the aimed suite. NaN for fewer than two scenes."""
    total = float(counts.sum())
    if len(hits) < 2 or total <= 0:
        return math.nan  # the one NaN object, so that two results of one set compare equal
    share = float(hits.sum()) / total
    return float(np.sqrt(len(hits) / (len(hits) - 1) * np.sum((hits - share * counts) ** 2)) / total)


def _groups(rows: np.ndarray) -> dict[str, np.ndarray]:
    """Key suffix -> boolean row mask: '' (all), '_{n}body', '_elastic'/'_inelastic', '_free'/'_box', and
    '_rough'/'_smooth' where a rough scene is among them (a smooth set's keys stay as they were)."""
    n = rows[:, STAT_KEYS.index("n_bodies")].astype(int)
    elastic = rows[:, STAT_KEYS.index("elastic")] > 0
    box = rows[:, STAT_KEYS.index("box")] > 0
    rough = rows[:, STAT_KEYS.index("rough")] > 0
    groups = {"": np.ones(len(rows), bool)}
    groups.update({f"_{k}body": n == k for k in sorted(set(n.tolist()))})
    groups.update({"_elastic": elastic, "_inelastic": ~elastic, "_free": ~box, "_box": box})
    if rough.any():
        groups.update({"_rough": rough, "_smooth": ~rough})
    return {k: mask for k, mask in groups.items() if mask.any()}


def reduce_stats(rows) -> dict[str, float]:
    """All metric keys, overall and per group, from per-scene statistics rows (S, len(STAT_KEYS))."""
    rows = np.asarray(rows, dtype=np.float64).reshape(-1, len(STAT_KEYS))
    if len(rows) == 0:
        return {"n_scenes": 0, "n_diverged": 0}
    out = {}
    for suffix, mask in _groups(rows).items():
        out.update({k + suffix: v for k, v in _reduce(rows[mask]).items()})
    at = STAT_KEYS.index  # the standard errors: of the whole set only
    out["accuracy_se"] = pooled_share_se(rows[:, at(f"hits@{HEADLINE_TAU}")], rows[:, at("body_frames")])
    out["compliance_se"] = pooled_share_se(rows[:, at("compliant")], rows[:, at("frames")])
    rough = rows[:, at("rough")] > 0
    if rough.any():
        out["spin_accuracy_se"] = pooled_share_se(rows[rough, at("spin_ok")], rows[rough, at("spin_body_frames")])
    return out


def aggregate(scenes: Sequence, truths: Sequence, preds: Sequence) -> dict[str, float]:
    """DESIGN §6 over a test set: ``accuracy``, ``accuracy@0.1`` …, ``compliance``, ``valid_time``,
    ``n_scenes``, ``n_diverged``, each also per body count (``accuracy_2body``), per restitution
    (``_elastic`` / ``_inelastic``) and per space (``_free`` / ``_box``) where such scenes exist.

    A truth with ``angular_velocities`` is a rough scene: ``spin_accuracy``, ``spin_error``,
    ``angular_momentum_error`` (``_max``, ``angular_momentum_rate``), ``n_rough``, and the ``_rough`` /
    ``_smooth`` groups join them; a prediction without ``angular_velocities`` holds ω(0).
    """
    if not len(scenes) == len(truths) == len(preds):
        raise ValueError(f"{len(scenes)} scenes, {len(truths)} truths and {len(preds)} predictions")
    rows = [scene_stats(scene_errors(s, t, p), s.restitution, s.box, getattr(p, "diverged", False))
            for s, t, p in zip(scenes, truths, preds)]
    return reduce_stats(np.stack(rows) if rows else np.zeros((0, len(STAT_KEYS))))


def _np(x) -> np.ndarray:
    if isinstance(x, torch.Tensor):
        return x.detach().cpu().double().numpy()
    return np.asarray(x, dtype=np.float64)


def _boxes(box, n_scenes: int) -> list:
    """One box (tuple) or None per scene, from None, one shared box, a (B, 4) array
    with non-finite (NaN or inf) rows for free scenes, or a list of boxes/None."""
    if box is None:
        return [None] * n_scenes
    if isinstance(box, (list, tuple)) and not all(np.ndim(b) == 0 and b is not None for b in box):
        entries = list(box)
    else:
        arr = _np(box)
        entries = [arr] * n_scenes if arr.ndim == 1 else list(arr)
    if len(entries) != n_scenes:
        raise ValueError(f"box: {len(entries)} entries for {n_scenes} scenes")
    out = []
    for b in entries:
        b = None if b is None else tuple(float(v) for v in _np(b).ravel())
        out.append(None if b is None or not np.isfinite(b).all() else b)
    return out


def _scalars(value, n_scenes: int, name: str, default) -> list:
    """A value shared by every scene, or one per scene."""
    if value is None:
        return [default] * n_scenes
    arr = _np(value)
    if arr.ndim == 0:
        return [arr.item()] * n_scenes
    if len(arr) != n_scenes:
        raise ValueError(f"{name}: {len(arr)} entries for {n_scenes} scenes")
    return arr.tolist()


class RolloutMetrics(Metric):
    """DESIGN §6 accumulated over batches of rollouts; ``compute()`` equals :func:`aggregate`.

    The state is one row of :data:`STAT_KEYS` per scene (concatenated across DDP
    ranks), reduced by the same code as :func:`aggregate`, so the two agree exactly.

        metric = RolloutMetrics()
        metric.update(pred_pos, pred_vel, true_pos, true_vel, mass, radius, batch, box, restitution)
        metrics = metric.compute()   # {"accuracy": ..., "accuracy_2body": ..., ...}
    """

    full_state_update = False
    higher_is_better = None
    is_differentiable = False

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.add_state("rows", default=[], dist_reduce_fx="cat")

    def update(self, pred_pos, pred_vel, true_pos, true_vel, mass, radius, batch=None,
               box=None, restitution=1.0, diverged=None, true_spin=None, pred_spin=None, rough=None) -> None:
        """Add a batch of B scenes with N bodies in all.

        pred_pos, pred_vel, true_pos, true_vel (T+1, N, 2), frame 0 the input state;
        mass, radius (N,); batch (N,) scene index 0..B-1 (None: one scene); box None,
        one (xmin, ymin, xmax, ymax) for all, (B, 4) with NaN/inf rows for free scenes, or a
        list of boxes/None; restitution a float or (B,); diverged None, a bool or (B,).
        Torch tensors or numpy arrays, on any device. Give float64 to match :func:`aggregate`
        bit for bit; float32 inputs give the same metrics to float32 precision. ``e`` within
        ``ELASTIC_TOL`` of 1 counts as elastic (``physics.scene.is_elastic``). Log with
        ``self.log_dict(metric.compute())``.

        Rough scenes: ``true_spin`` (T+1, N) rad/s the true ω, ``pred_spin`` (T+1, N) or None (ω held at
        ``true_spin[0]``), ``rough`` None (every scene rough when ``true_spin`` is given) or a bool or
        (B,) bools naming the rough scenes (the others are scored as smooth, their ω ignored).
        """
        arrays = [_np(a) for a in (pred_pos, pred_vel, true_pos, true_vel, mass, radius)]
        spins = [None if a is None else _np(a) for a in (true_spin, pred_spin)]
        n_total = len(arrays[4])
        batch = np.zeros(n_total, int) if batch is None else _np(batch).astype(int)
        scene_ids = np.unique(batch)
        n_scenes = int(batch.max()) + 1 if n_total else 0
        boxes = _boxes(box, n_scenes)
        rest = _scalars(restitution, n_scenes, "restitution", 1.0)
        div = _scalars(diverged, n_scenes, "diverged", False)
        is_rough = _scalars(rough, n_scenes, "rough", spins[0] is not None)
        if spins[0] is None and any(is_rough):
            raise ValueError("rough: a rough scene needs true_spin, its true angular velocities (T+1, N)")
        for b in scene_ids:
            idx = np.flatnonzero(batch == b)
            pp, pv, tp, tv = (a[:, idx] for a in arrays[:4])
            ts, ps = (None if a is None or not is_rough[b] else a[:, idx] for a in spins)
            errors = errors_from_arrays(tp, tv, pp, pv, arrays[4][idx], arrays[5][idx], boxes[b], ts, ps)
            row = scene_stats(errors, float(rest[b]), boxes[b], bool(div[b]))
            self.rows.append(torch.as_tensor(row, dtype=torch.float64).unsqueeze(0))

    def compute(self) -> dict[str, float]:
        if isinstance(self.rows, list) and not self.rows:
            return reduce_stats(np.zeros((0, len(STAT_KEYS))))
        return reduce_stats(dim_zero_cat(self.rows).cpu().double().numpy())

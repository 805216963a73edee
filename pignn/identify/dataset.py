"""Training windows for the learned identifier: seeded, cached, disjoint from the suites' seeds.

Each sample draws a scene as the observed suite does (``suite.draw_case``: every disk collides by
frame H), with N from ``n_bodies``, H from ``window``, e from ``restitution`` and σ from ``noise``
(a share exactly 0, and a share whose σ is not handed over: the network then reads the σ the
window shows). Sample k of a split draws from its own child stream of SeedSequence([seed, split]),
so a dataset does not depend on how many workers made it. The targets: the true state at frame H
(as a correction of the base), log m centred in each true group, e. For a later pass the base is
the estimate of the passes before it (``first_passes``, frozen), and the windows' cache is keyed
by their weights.
"""
from __future__ import annotations

import hashlib
import json
import os
from multiprocessing import get_context
from pathlib import Path

import numpy as np
import torch

from .events import contact_groups
from .features import window_features
from .learned import as_graph, features_around, passes_digest, run_passes
from .network import POS_SCALE, VEL_SCALE
from .observation import Observation
from .suite import draw_case

SPLITS = {"train": 0, "val": 1}  # the stream of each split under the run's seed
FORMAT = 7  # bump when the features or targets change: the cache key holds it


def _sample(cfg: dict, ss: np.random.SeedSequence, passes=()) -> dict:
    """One window's features and targets as NumPy arrays (plain arrays cross process boundaries cheaply;
    tensors would each hold a shared-memory file open), around the estimate of ``passes`` when given."""
    rng = np.random.default_rng(ss)
    n = int(rng.choice(cfg["n_bodies"]))
    window = int(rng.integers(cfg["window"][0], cfg["window"][1] + 1))
    case = draw_case(n, window, 0, rng, tuple(cfg["restitution"]))
    sigma = 0.0 if rng.random() < cfg["zero_noise_share"] else float(rng.uniform(*cfg["noise"]))
    frames = case.truth.positions[:window + 1]
    noisy = frames + rng.normal(0.0, sigma, frames.shape)
    known = rng.random() < cfg["noise_known_share"]
    obs = Observation.trusted(case.scene.radii, noisy, case.scene.dt, None, sigma if known else None)
    feat = _features_after(passes, obs)
    group, identified = contact_groups(n, case.contacts)
    log_m = np.log(case.scene.masses)
    for g in np.unique(group):  # only ratios within a group are identifiable: centre each group
        log_m[group == g] -= log_m[group == g].mean()
    state = np.concatenate([(case.truth.positions[window] - feat.base_pos) / POS_SCALE,
                            (case.truth.velocities[window] - feat.base_vel) / VEL_SCALE], axis=1)
    return {"features": feat, "y_state": state, "y_log_m": log_m, "group": group, "identified": identified,
            "y_e": case.scene.restitution}


def _features_after(passes, obs: Observation):
    """The features the pass after ``passes`` reads: around their estimate, or the kinematic reading."""
    if not len(passes):
        return window_features(obs)
    feats, thetas = run_passes(passes, [obs])
    return features_around([obs], feats, thetas)[0]


def _as_data(sample: dict):
    """The PyG graph of a sample: the network's inputs (``learned.as_graph``) and the targets."""
    feat = sample["features"]
    data = as_graph(feat)
    f32 = lambda a: torch.as_tensor(np.asarray(a, dtype=np.float32))  # noqa: E731
    data.y_state, data.y_log_m, data.base_log_m = f32(sample["y_state"]), f32(sample["y_log_m"]), f32(feat.base_log_m)
    data.group, data.identified = torch.as_tensor(sample["group"]), torch.as_tensor(sample["identified"])
    data.y_e, data.base_e = f32([sample["y_e"]]), f32([feat.base_e])
    return data


def _chunk(args):
    cfg, streams, passes = args
    torch.set_num_threads(1)  # the workers share the cores; a pass over one window is tiny
    return [_sample(cfg, ss, passes) for ss in streams]


def make_split(cfg: dict, split: str, count: int, passes=()) -> list:
    """``count`` samples of ``split``, made by ``cfg['workers']`` processes, around the estimate of
    ``passes`` (frozen earlier passes) when given."""
    streams = np.random.SeedSequence([cfg["seed"], SPLITS[split]]).spawn(count)
    workers = max(1, min(int(cfg["workers"]), count))
    chunks = [(cfg, streams[k::workers], passes) for k in range(workers)]
    if workers == 1:
        parts = [_chunk(chunks[0])]
    else:
        with get_context("fork").Pool(workers) as pool:
            parts = pool.map(_chunk, chunks)
    out = [None] * count
    for k, part in enumerate(parts):
        out[k::workers] = part
    return [_as_data(sample) for sample in out]


def cached_split(cfg: dict, split: str, count: int, root, passes=()) -> list:
    """The split from ``root/identify-<hash>/<split>.pt``, made (and written atomically) if missing."""
    keyed = {k: cfg[k] for k in ("seed", "n_bodies", "window", "noise", "zero_noise_share", "noise_known_share",
                                 "restitution")}
    if len(passes):
        keyed["passes"] = passes_digest(passes)
    digest = hashlib.sha256(json.dumps({**keyed, "count": count, "format": FORMAT}, sort_keys=True).encode())
    path = Path(root) / f"identify-{digest.hexdigest()[:12]}" / f"{split}.pt"
    if path.is_file():
        return torch.load(path, weights_only=False)  # our own cache, keyed by everything it depends on
    samples = make_split(cfg, split, count, passes)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(f".tmp{os.getpid()}")
    torch.save(samples, tmp)
    tmp.replace(path)
    return samples

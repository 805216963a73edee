"""Rollout datasets on disk: ``<root>/<name>-<config-hash>/``, one PyG InMemoryDataset per split.

The folder name carries a hash of the generator config and the engine
version (a hash of the engine's source files, and pymunk's version), so a changed
config or engine gets a new cache (PyG itself only warns when
``pre_transform`` changes). The folder is built in a private temporary
folder and renamed into place (atomic on one filesystem), under a file lock
so two processes of a parallel sweep do not both generate it. ``meta.json``
holds SHA-256 sums of every file; a cache whose sums do not match (truncated,
corrupted, half-copied) is moved aside and rebuilt, never loaded.
"""
from __future__ import annotations

import fcntl
import hashlib
import json
import logging
import os
import shutil
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np
import torch
from torch_geometric.data import Batch, Data, InMemoryDataset

from .generation import SplitSpec, generate_split
from .sampler import SamplerConfig

log = logging.getLogger(__name__)

FORMAT_VERSION = 1  # bump when the on-disk layout changes
SPLITS = ("train", "val", "test")
GENERATOR_KEYS = ("engine", "substeps", "seed", "n_train", "n_val", "n_test", "n_bodies", "test_n_bodies",
                  "mass", "radius", "speed", "restitution", "box", "box_share", "steps", "dt",
                  "pileup_share", "pileup_n_bodies", "layout", "mixture", "friction", "spin")
# options added after the first datasets: left out of the hash at their default, so adding
# an option does not invalidate every cache made before it
LATE_DEFAULTS = {"box_share": 1.0, "pileup_share": 0.0, "pileup_n_bodies": list(SamplerConfig.pileup_n_bodies),
                 "layout": "default",
                 "mixture": None, "friction": None, "spin": 0.0}


PACKAGE_DIR = Path(__file__).resolve().parents[1]
# The files whose text decides a dataset's content, per engine: the engine itself and the scene
# sampler, as paths under pignn/. Any edit to them (a comment too) gives a new cache folder:
# regenerating a dataset costs seconds to minutes, training on a stale one costs a wrong result (DESIGN §3).
ENGINE_SOURCES = {"exact": ("physics/exact.py", "data/sampler.py"),
                  "pymunk": ("physics/pymunk_engine.py", "data/sampler.py")}


def engine_version(engine: str) -> str:
    """A string that changes whenever an engine's output could change: a hash of its source
    files (:data:`ENGINE_SOURCES`) and, for pymunk, the installed pymunk version."""
    if engine not in ENGINE_SOURCES:
        raise ValueError(f"data.engine must be one of {', '.join(ENGINE_SOURCES)}, got {engine!r}")
    h = hashlib.sha256()
    for name in ENGINE_SOURCES[engine]:
        h.update(name.encode() + b"\0" + (PACKAGE_DIR / name).read_bytes() + b"\0")
    if engine == "pymunk":
        import pymunk

        return f"pymunk-{pymunk.version}-{h.hexdigest()[:12]}"
    return f"{engine}-{h.hexdigest()[:12]}"


# data.* keys renamed: old name -> name now. The old one is still read (configs, command lines and
# checkpoints of earlier runs), with one warning a process; conf/data/default.yaml keeps it as null.
RENAMED_KEYS = {"workers": "gen_workers", "num_workers": "loader_workers"}
_warned_renames: set[str] = set()


def data_key(data_cfg, name: str, default):
    """``data_cfg[name]``, or the value set under its old name (see :data:`RENAMED_KEYS`)."""
    old = next((k for k, new in RENAMED_KEYS.items() if new == name), None)
    if old is not None and data_cfg.get(old) is not None:
        if old not in _warned_renames:
            _warned_renames.add(old)
            warnings.warn(f"config: data.{old} is now data.{name}; the old name still works for now",
                          FutureWarning, stacklevel=2)
        return data_cfg[old]
    value = data_cfg.get(name)
    return default if value is None else value


def generator_config(data_cfg) -> dict:
    """The part of ``cfg.data`` that determines the dataset's content (plain types)."""
    d = {k: data_cfg[k] for k in GENERATOR_KEYS if k in data_cfg and data_cfg[k] != LATE_DEFAULTS.get(k, object())}
    d = json.loads(json.dumps(d, default=list))
    d["engine_version"] = engine_version(d["engine"])
    d["format"] = FORMAT_VERSION
    return d


def config_hash(gen_cfg: dict) -> str:
    return hashlib.sha256(json.dumps(gen_cfg, sort_keys=True).encode()).hexdigest()[:12]


def dataset_dir(data_cfg) -> Path:
    return Path(data_cfg["root"]) / f"{data_cfg['name']}-{config_hash(generator_config(data_cfg))}"


def sampler_config(gen: dict, split: str) -> SamplerConfig:
    counts = gen["test_n_bodies"] if split == "test" and gen.get("test_n_bodies") else gen["n_bodies"]
    return SamplerConfig(n_bodies=tuple(counts), mass=tuple(gen["mass"]), radius=tuple(gen["radius"]),
                         speed=tuple(gen["speed"]), restitution=tuple(gen["restitution"]),
                         box=None if gen["box"] is None else tuple(gen["box"]),
                         box_share=float(gen.get("box_share", 1.0)),
                         pileup_share=float(gen.get("pileup_share", 0.0)),
                         pileup_n_bodies=tuple(gen.get("pileup_n_bodies", SamplerConfig.pileup_n_bodies)),
                         layout=gen.get("layout", "default"),
                         mixture=tuple(gen.get("mixture") or ()),
                         friction=gen.get("friction"), spin=float(gen.get("spin", 0.0)),
                         steps=gen["steps"], dt=gen["dt"])


class RolloutDataset(InMemoryDataset):
    """One split of a generated dataset; each item is one scene's whole rollout.

    Data fields: pos (N, T+1, 2) and vel (N, T+1, 2) float64, mass (N,), radius (N,),
    restitution (N,) (the scene's e per body), box (1, 4) (NaN for free space), n_bodies, collisions;
    a rough split adds spin and angle (N, T+1) and friction (N,) (the scene's μ per body).
    Build the folder with :func:`ensure_dataset`; this class only reads it.
    """

    def __init__(self, root, split: str = "train"):
        if split not in SPLITS:
            raise ValueError(f"split must be one of {SPLITS}, got {split!r}")
        self.split = split
        super().__init__(str(root), log=False)
        self.load(self.processed_paths[0])

    @property
    def raw_file_names(self):
        return [f"{self.split}.npz"]

    @property
    def processed_file_names(self):
        return [f"{self.split}.pt"]

    def download(self):
        raise RuntimeError(f"{self.raw_paths[0]} is missing: build the dataset with pignn.data.ensure_dataset")

    def process(self):
        arrays = dict(np.load(self.raw_paths[0]))
        self.save(list(scenes_as_data(arrays)), self.processed_paths[0])


def scenes_as_data(a: dict):
    ptr = a["ptr"]
    for s in range(len(ptr) - 1):
        lo, hi = ptr[s], ptr[s + 1]
        n = int(hi - lo)
        rough = {} if "spin" not in a else {
            "spin": torch.from_numpy(a["spin"][lo:hi]), "angle": torch.from_numpy(a["angle"][lo:hi]),
            "friction": torch.full((n,), float(a["friction"][s]), dtype=torch.float64)}
        yield Data(pos=torch.from_numpy(a["pos"][lo:hi]), vel=torch.from_numpy(a["vel"][lo:hi]),
                   mass=torch.from_numpy(a["mass"][lo:hi]), radius=torch.from_numpy(a["radius"][lo:hi]),
                   restitution=torch.full((n,), float(a["restitution"][s]), dtype=torch.float64),
                   box=torch.from_numpy(a["box"][s:s + 1]), n_bodies=n,
                   collisions=int(a["collisions"][s]), num_nodes=n, **rough)


def data_to_scene(d, dt: float = 0.1, source: str = "dataset"):
    """The Scene at frame 0 of a dataset item, and its truth as a Trajectory."""
    from ..physics.scene import Scene

    box = d.box.numpy()[0]
    rough = {} if "spin" not in d else {"friction": float(d.friction[0]), "angular_velocities": d.spin[:, 0].numpy()}
    return Scene(d.pos[:, 0].numpy(), d.vel[:, 0].numpy(), d.mass.numpy(), d.radius.numpy(),
                 restitution=float(d.restitution[0]), box=None if not np.isfinite(box).all() else tuple(box),
                 steps=d.pos.shape[1] - 1, dt=dt, source=source, **rough)


def rough_scenes(data) -> torch.Tensor:
    """Which scenes (B,) of a dataset item or a PyG batch of them are rough, as ``Scene.is_rough`` says:
    μ > 0 or a disk spinning at frame 0 (all False for a split without spins)."""
    b = data.num_graphs if isinstance(data, Batch) else 1
    rough = torch.zeros(b, dtype=torch.bool, device=data.pos.device)
    if "spin" not in data:
        return rough
    scene = data.batch if isinstance(data, Batch) else torch.zeros(len(data.pos), dtype=torch.long, device=rough.device)
    turning = (data.spin[:, 0] != 0) | (data.friction > 0)
    return rough.index_put((scene[turning],), torch.tensor(True, device=rough.device))


def data_to_truth(d, dt: float):
    """The dataset item's frames as a Trajectory (a rough scene's with its spins and angles)."""
    from ..physics.scene import Trajectory

    rough = bool(rough_scenes(d)[0])
    return Trajectory(d.pos.transpose(0, 1).numpy(), d.vel.transpose(0, 1).numpy(), dt,
                      angular_velocities=d.spin.transpose(0, 1).numpy() if rough else None,
                      angles=d.angle.transpose(0, 1).numpy() if rough else None)


# --- the cache ---------------------------------------------------------------------

def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def verify_dataset(folder: Path, gen: dict | None = None) -> str | None:
    """None if the cache at ``folder`` is complete and intact, else the reason it is not."""
    meta_path = folder / "meta.json"
    if not meta_path.exists():
        return "meta.json is missing (an interrupted or foreign folder)"
    try:
        meta = json.loads(meta_path.read_text())
    except json.JSONDecodeError:
        return "meta.json is unreadable"
    if gen is not None and meta.get("generator") != gen:
        return "it was made by another generator config or engine version"
    for rel, digest in meta.get("files", {}).items():
        path = folder / rel
        if not path.exists():
            return f"{rel} is missing"
        if _sha256(path) != digest:
            return f"{rel} is corrupted (checksum mismatch)"
    if not meta.get("files"):
        return "meta.json lists no files"
    return None


def ensure_dataset(data_cfg, workers: int | None = None, progress: bool = True) -> Path:
    """Return the folder of a valid dataset for ``data_cfg``, generating it if needed."""
    gen = generator_config(data_cfg)
    folder = dataset_dir(data_cfg)
    folder.parent.mkdir(parents=True, exist_ok=True)
    with open(folder.parent / f".{folder.name}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)  # a parallel sweep: the second process waits, then reuses
        if folder.exists():
            problem = verify_dataset(folder, gen)
            if problem is None:
                return folder
            log.warning("dataset cache %s is not usable (%s): rebuilding it", folder, problem)
            aside = folder.with_name(f".{folder.name}.bad-{int(time.time())}")
            os.rename(folder, aside)
            shutil.rmtree(aside, ignore_errors=True)
        _build(folder, gen, data_key(data_cfg, "gen_workers", 1) if workers is None else workers, progress)
    return folder


def _build(folder: Path, gen: dict, workers: int, progress: bool) -> None:
    tmp = Path(tempfile.mkdtemp(dir=folder.parent, prefix=f".{folder.name}.tmp-"))
    try:
        (tmp / "raw").mkdir()
        stats = {}
        t0 = time.perf_counter()
        for split in SPLITS:
            spec = SplitSpec(sampler_config(gen, split), int(gen[f"n_{split}"]), int(gen["seed"]), split,
                             gen["engine"], int(gen["substeps"]))
            arrays = generate_split(spec, workers=workers, progress=progress)
            np.savez(tmp / "raw" / f"{split}.npz", **arrays)
            stats[split] = _split_stats(arrays)
        for split in SPLITS:
            RolloutDataset(tmp, split)  # processes raw -> processed/<split>.pt
        files = {str(p.relative_to(tmp)): _sha256(p) for p in sorted(tmp.rglob("*"))
                 if p.is_file() and p.suffix in (".npz", ".pt")}
        meta = {"generator": gen, "files": files, "stats": stats,
                "seconds": round(time.perf_counter() - t0, 2)}
        (tmp / "meta.json").write_text(json.dumps(meta, indent=2))
        os.rename(tmp, folder)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def _split_stats(a: dict) -> dict:
    coll = a["collisions"]
    counts = np.diff(a["ptr"])
    out = {"scenes": int(len(counts)), "bodies": {int(n): int((counts == n).sum()) for n in np.unique(counts)}}
    if (coll >= 0).all():
        out["collisions_mean"] = float(coll.mean())
        out["share_with_collision"] = float((coll > 0).mean())
    return out


def dataset_summary(folder: Path) -> dict:
    meta = json.loads((Path(folder) / "meta.json").read_text())
    size = sum(p.stat().st_size for p in Path(folder).rglob("*") if p.is_file())
    return {"folder": str(folder), "bytes": size, "seconds": meta["seconds"], **meta["stats"]}

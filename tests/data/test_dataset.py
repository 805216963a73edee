"""The dataset cache: deterministic, keyed by config, never loads a corrupted or partial folder."""
import hashlib
import warnings

import numpy as np
import pytest

from pignn.data import dataset
from pignn.data.dataset import RolloutDataset, data_key, dataset_dir, ensure_dataset, verify_dataset


def small(cfg, **changes):
    d = dict(cfg["data"], n_train=12, n_val=4, n_test=4, steps=10, engine="exact", gen_workers=1)
    d.update(changes)
    return d


def digest(folder):
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted((folder / "raw").glob("*.npz"))}


def test_same_seed_and_config_give_bit_identical_data(tiny_cfg, tmp_path):
    a = ensure_dataset(small(tiny_cfg, root=str(tmp_path / "a")), progress=False)
    b = ensure_dataset(small(tiny_cfg, root=str(tmp_path / "b"), gen_workers=2), progress=False)
    assert a.name == b.name
    assert digest(a) == digest(b)


def test_changed_config_gets_a_new_cache(tiny_cfg):
    assert dataset_dir(small(tiny_cfg)) != dataset_dir(small(tiny_cfg, speed=[0.5, 2.0]))
    assert dataset_dir(small(tiny_cfg)) != dataset_dir(small(tiny_cfg, engine="pymunk"))
    assert dataset_dir(small(tiny_cfg)) != dataset_dir(small(tiny_cfg, seed=1))


def test_dataset_holds_the_rollouts(tiny_cfg):
    folder = ensure_dataset(small(tiny_cfg), progress=False)
    train = RolloutDataset(folder, "train")
    assert len(train) == 12
    d = train[0]
    assert d.pos.shape == (d.num_nodes, 11, 2) and d.vel.shape == d.pos.shape
    assert d.pos.dtype.is_floating_point and str(d.pos.dtype) == "torch.float64"
    # momentum of an exact free-space rollout is the same at every frame
    p = (d.mass[:, None, None] * d.vel).sum(0).numpy()
    assert np.allclose(p, p[0], atol=1e-12)


@pytest.mark.parametrize("damage", ["truncate", "flip", "delete_meta"])
def test_corrupted_cache_is_detected_and_rebuilt(tiny_cfg, damage):
    cfg = small(tiny_cfg)
    folder = ensure_dataset(cfg, progress=False)
    before = digest(folder)
    target = folder / "raw" / "train.npz"
    if damage == "truncate":
        target.write_bytes(target.read_bytes()[:100])
    elif damage == "flip":
        raw = bytearray(target.read_bytes())
        raw[len(raw) // 2] ^= 0xFF
        target.write_bytes(bytes(raw))
    else:
        (folder / "meta.json").unlink()
    assert verify_dataset(folder) is not None
    again = ensure_dataset(cfg, progress=False)
    assert verify_dataset(again) is None
    assert digest(again) == before


def test_interrupted_generation_leaves_no_cache(tiny_cfg, monkeypatch):
    import pignn.data.dataset as ds

    cfg = small(tiny_cfg)

    def boom(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(ds, "generate_split", boom)
    with pytest.raises(KeyboardInterrupt):
        ensure_dataset(cfg, progress=False)
    folder = dataset_dir(cfg)
    assert not folder.exists()
    assert not [p for p in folder.parent.iterdir() if ".tmp-" in p.name]


def test_changed_engine_gets_a_new_cache(tiny_cfg, tmp_path, monkeypatch):
    """DESIGN §3: an edit to an engine's source, or another pymunk, never reuses an old dataset."""
    import shutil

    import pymunk

    import pignn.data.dataset as ds

    cfg = small(tiny_cfg)
    before = ensure_dataset(cfg, progress=False)
    pymunk_before = dataset_dir(small(tiny_cfg, engine="pymunk"))
    edited = tmp_path / "pignn"
    shutil.copytree(ds.PACKAGE_DIR, edited, ignore=shutil.ignore_patterns("pretrained", "conf"))
    with open(edited / "physics" / "exact.py", "a") as fh:
        fh.write("\n# an edit to the exact engine\n")
    monkeypatch.setattr(ds, "PACKAGE_DIR", edited)
    after = ensure_dataset(cfg, progress=False)
    assert after != before and after.is_dir() and before.is_dir()
    assert verify_dataset(after) is None
    assert dataset_dir(small(tiny_cfg, engine="pymunk")) == pymunk_before  # pymunk's sources did not change
    monkeypatch.setattr(pymunk, "version", pymunk.version + ".post1")
    assert dataset_dir(small(tiny_cfg, engine="pymunk")) != pymunk_before


def test_old_worker_keys_are_read_with_one_warning(monkeypatch):
    monkeypatch.setattr(dataset, "_warned_renames", set())
    old = {"workers": 3, "gen_workers": 2, "num_workers": None, "loader_workers": 1}
    with pytest.warns(FutureWarning, match=r"data\.workers is now data\.gen_workers"):
        assert data_key(old, "gen_workers", 1) == 3
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert data_key(old, "gen_workers", 1) == 3  # warned once
        assert data_key(old, "loader_workers", 0) == 1  # the old name unset: the new one
        assert data_key({"gen_workers": None}, "gen_workers", 1) == 1

"""Checkpoint schema versions and kinds (model/checkpoint.py).

A checkpoint carries ``ckpt["pignn"] = {"schema": N, "kind": K}``; one without it is schema 1,
written before ``model.residual`` became ``model.correction``. Reading an old one renames its keys
before filling in missing ones, so a solver-only checkpoint (``residual=false``) stays solver-only.
"""
import pytest
import torch

from pignn.model.api import state_from_scenes
from pignn.model.checkpoint import (SCHEMA_VERSION, SHIPPED, export_checkpoint, load_model, read_checkpoint,
                                    upgraded)
from pignn.physics.frame_solver import resolve_frame

from .conftest import cluster_scene

HYBRID = SHIPPED.parent / "hybrid.ckpt"
SHIPPED_NAMES = ("pignn", "hybrid", "paper", "learned")


def _rewrite(src, dst, model_keys: dict, entry=None, drop=()):
    """A copy of checkpoint ``src`` with its config's model keys changed, ``drop`` removed, and
    ``ckpt["pignn"] = entry`` (None: no entry, i.e. schema 1)."""
    ckpt = torch.load(src, weights_only=True)
    model = ckpt["hyper_parameters"]["cfg"]["model"]
    model.update(model_keys)
    for key in drop:
        model.pop(key, None)
    ckpt.pop("pignn", None)
    if entry is not None:
        ckpt["pignn"] = entry
    torch.save(ckpt, dst)
    return dst


@pytest.mark.parametrize("name", SHIPPED_NAMES)
def test_shipped_checkpoints_carry_a_known_schema_and_roll_out_the_same_once_re_exported(name, tmp_path):
    """Shipped before the schema entry (schema 1: pignn, hybrid, learned) or after it (paper, retrained):
    either way a re-export writes the current schema and rolls out bit for bit the same."""
    path = SHIPPED.parent / f"{name}.ckpt"
    entry = torch.load(path, weights_only=True).get("pignn")
    assert entry is None or entry["schema"] == SCHEMA_VERSION
    again = export_checkpoint(path, tmp_path / "again.ckpt")
    assert torch.load(again, weights_only=True)["pignn"]["schema"] == SCHEMA_VERSION
    scenes = [cluster_scene(s, n=6) for s in range(3)]
    with torch.no_grad():
        before = load_model(path).rollout(scenes, 5)
        after = load_model(again).rollout(scenes, 5)
    for a, b in zip(before, after):
        assert torch.equal(torch.as_tensor(a.positions), torch.as_tensor(b.positions))


def test_a_schema_1_solver_only_checkpoint_stays_solver_only(tmp_path, monkeypatch):
    # residual=false was "the frame solver alone": renamed, not filled with correction's default (true)
    old = _rewrite(HYBRID, tmp_path / "solver_only.ckpt", {"residual": False})
    cfg, _ = read_checkpoint(old)
    assert cfg["model"]["correction"] is False and "residual" not in cfg["model"]
    model = load_model(old)
    monkeypatch.setattr(model.simulator.network, "forward", lambda *a: pytest.fail("the network ran"))
    state = state_from_scenes([cluster_scene(2, n=7)])
    out = model.simulator(state)
    exact = resolve_frame(state.pos, state.vel, state.mass, state.radius, state.restitution, state.batch,
                          state.box, 0.1, 1)
    assert torch.allclose(out.vel, exact.vel, rtol=0, atol=1e-12)


def test_a_schema_1_checkpoint_from_before_the_key_runs_its_correction(tmp_path):
    old = _rewrite(HYBRID, tmp_path / "old.ckpt", {}, drop=("residual",))
    assert read_checkpoint(old)[0]["model"]["correction"] is True


def test_export_writes_the_kind(tmp_path):
    assert torch.load(export_checkpoint(HYBRID, tmp_path / "h.ckpt"), weights_only=True)["pignn"] == {
        "schema": SCHEMA_VERSION, "kind": "hybrid"}
    assert torch.load(export_checkpoint(SHIPPED, tmp_path / "m.ckpt"), weights_only=True)["pignn"]["kind"] == "model"


@pytest.mark.parametrize("entry, message", [
    ({"schema": SCHEMA_VERSION + 1, "kind": "model"}, "checkpoint schema 3 is not one this pignn reads"),
    ({"schema": "two"}, "checkpoint schema 'two' is not one this pignn reads"),
    ({"schema": SCHEMA_VERSION, "kind": "identify"}, "an identify checkpoint"),
])
def test_a_checkpoint_this_version_cannot_run_is_refused_by_name(entry, message, tmp_path):
    bad = _rewrite(HYBRID, tmp_path / "bad.ckpt", {}, entry=entry)
    with pytest.raises(ValueError, match=message):
        load_model(bad)


def test_renames_apply_only_to_older_schemas():
    cfg = {"model": {"residual": False, "correction": True}}
    assert upgraded(cfg, SCHEMA_VERSION)["model"]["residual"] is False  # a current config is left alone
    assert upgraded({"model": {"residual": False}}, 1)["model"] == {**upgraded({"model": {}}, 1)["model"],
                                                                   "correction": False}


def test_the_old_keyword_still_works_and_warns():
    with pytest.warns(DeprecationWarning, match="correction"):
        model = load_model(HYBRID, residual=False)
    assert model.simulator.correction is False


def test_the_shipped_identify_checkpoint_is_refused_as_a_simulator():
    with pytest.raises(ValueError, match="an identify checkpoint"):
        load_model(SHIPPED.parent / "identify.ckpt")


def test_averaging_checkpoints_gives_the_mean_of_their_weights(tmp_path):
    # two "fine-tunes" of paper.ckpt: its weights shifted by +d and -d, whose mean is paper.ckpt again
    src = SHIPPED.parent / "paper.ckpt"
    ckpt = torch.load(src, weights_only=True)
    for sign, name in ((1.0, "plus.ckpt"), (-1.0, "minus.ckpt")):
        shifted = {**ckpt, "state_dict": {k: v + sign * 0.01 * (1 + torch.arange(v.numel()).reshape(v.shape) % 7)
                                          if torch.is_floating_point(v) else v for k, v in ckpt["state_dict"].items()}}
        torch.save(shifted, tmp_path / name)
    mean = export_checkpoint([tmp_path / "plus.ckpt", tmp_path / "minus.ckpt"], tmp_path / "mean.ckpt")
    _, averaged = read_checkpoint(mean)
    _, original = read_checkpoint(src)
    assert max((averaged[k].double() - original[k].double()).abs().max().item() for k in original) < 1e-6
    assert all(averaged[k].dtype == original[k].dtype for k in original)
    _, plus = read_checkpoint(tmp_path / "plus.ckpt")
    assert max((plus[k] - original[k]).abs().max().item() for k in original
               if torch.is_floating_point(original[k])) > 0.05  # the shift was there


def test_checkpoints_of_two_architectures_are_not_averaged(tmp_path):
    with pytest.raises(ValueError, match="another architecture than .*only checkpoints of one model can be averaged"):
        export_checkpoint([SHIPPED.parent / "paper.ckpt", SHIPPED], tmp_path / "mixed.ckpt")
    assert not (tmp_path / "mixed.ckpt").exists()
    with pytest.raises(ValueError, match="no checkpoint given"):
        export_checkpoint([], tmp_path / "none.ckpt")

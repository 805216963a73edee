"""Faults: killed runs resume to the same metrics, existing checkpoints are not overwritten,
NaN/inf stops training with a clear error, NaN metrics never win, bad overrides fail at start-up.

Runs go through ``pignn.training.run.train(cfg, run_dir)`` with the TINY config (seconds per
epoch on CPU) and, for exit codes and messages, through ``python -m pignn.train``.
"""
from __future__ import annotations

import math
import os
import subprocess
import sys

import lightning as L
import pytest
import torch
from lightning.pytorch.callbacks import Callback

import pignn.training.run as run
from pignn.training import losses
from pignn.training.config import validate_config
from tests.conftest import REPO, TINY, compose

RESUME_TOL = 1e-6  # the same seed on CPU with deterministic=true reproduces to round-off (here: exactly)
TIMING_KEYS = {"fit_seconds", "data_seconds", "train_windows_per_s"}


def _cfg(tmp_path, *overrides):
    return compose(TINY + [f"data.root={tmp_path / 'data'}", *overrides])


def _same_metrics(a: dict, b: dict) -> None:
    keys = sorted(set(a) - TIMING_KEYS)
    assert keys == sorted(set(b) - TIMING_KEYS)
    for k in keys:
        if isinstance(a[k], float) and math.isfinite(a[k]):
            assert b[k] == pytest.approx(a[k], rel=RESUME_TOL, abs=RESUME_TOL), k
        else:
            assert a[k] == b[k], k


class Kill(Callback):
    """Raise, as a kill would stop the process, at the start of epoch 1 or in its second batch."""

    def __init__(self, where: str):
        self.where = where

    def on_train_epoch_start(self, trainer, pl_module):
        if self.where == "epoch_start" and trainer.current_epoch == 1:
            raise KilledError("killed at the start of epoch 1")

    def on_train_batch_start(self, trainer, pl_module, batch, batch_idx):
        if self.where == "mid_epoch" and trainer.current_epoch == 1 and batch_idx == 1:
            raise KilledError("killed in epoch 1, batch 1")


class KilledError(RuntimeError):
    pass


def _with_callback(monkeypatch, callback):
    base = L.Trainer

    class Trainer(base):
        def __init__(self, *args, callbacks=(), **kwargs):
            super().__init__(*args, callbacks=[*callbacks, callback], **kwargs)

    monkeypatch.setattr(run.L, "Trainer", Trainer)
    return base


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory):
    """The reference: 2 epochs without interruption (data shared by the resume tests)."""
    root = tmp_path_factory.mktemp("faults")
    metrics = run.train(_cfg(root, "trainer.max_epochs=2"), root / "uninterrupted")
    return root, metrics


# --- resume ---------------------------------------------------------------------------------
@pytest.mark.parametrize("where", ["epoch_start", "mid_epoch"])
def test_killed_run_resumes_to_the_same_metrics(uninterrupted, where, monkeypatch):
    root, want = uninterrupted
    run_dir = root / f"killed_{where}"
    cfg = _cfg(root, "trainer.max_epochs=2")
    base = _with_callback(monkeypatch, Kill(where))
    with pytest.raises(KilledError):
        run.train(cfg, run_dir)
    monkeypatch.setattr(run.L, "Trainer", base)
    last = run_dir / "checkpoints" / "last.ckpt"
    assert last.is_file()  # written at the end of epoch 0
    got = run.train(_cfg(root, "trainer.max_epochs=2", f"ckpt_path={last}"), run_dir)
    _same_metrics(want, got)


@pytest.mark.slow
def test_resume_with_input_noise_matches(tmp_path, monkeypatch):
    """loss.noise > 0 draws from a generator seeded by (seed, epoch), not the global RNG."""
    cfg = _cfg(tmp_path, "trainer.max_epochs=2", "loss.noise=0.01")
    want = run.train(cfg, tmp_path / "uninterrupted")
    base = _with_callback(monkeypatch, Kill("epoch_start"))
    with pytest.raises(KilledError):
        run.train(cfg, tmp_path / "killed")
    monkeypatch.setattr(run.L, "Trainer", base)
    last = tmp_path / "killed" / "checkpoints" / "last.ckpt"
    _same_metrics(want, run.train(_cfg(tmp_path, "trainer.max_epochs=2", "loss.noise=0.01", f"ckpt_path={last}"),
                                  tmp_path / "killed"))


def test_one_epoch_extended_to_two_matches_two_epochs(uninterrupted):
    """trainer.max_epochs=1, then ckpt_path= with trainer.max_epochs=2: the cosine schedule is
    a function of (epoch, max_epochs), so the second epoch runs at the uninterrupted lr."""
    root, want = uninterrupted
    run_dir = root / "extended"
    run.train(_cfg(root, "trainer.max_epochs=1"), run_dir)
    got = run.train(_cfg(root, "trainer.max_epochs=2", f"ckpt_path={run_dir / 'checkpoints' / 'last.ckpt'}"),
                    run_dir)
    _same_metrics(want, got)


def test_last_checkpoint_is_the_last_epoch_when_the_best_is_earlier(tmp_path):
    """last.ckpt holds the last epoch, not the best one: Lightning >= 2.6 writes save_last only along
    with a new best, so a run killed after an epoch that did not improve would resume from the best
    epoch and lose the rest. At lr 1e-30 no epoch beats epoch 0 (a tie is not better)."""
    run_dir = tmp_path / "run"
    run.train(_cfg(tmp_path, "trainer.max_epochs=3", "optim.lr=1e-30"), run_dir)
    ckpts = run_dir / "checkpoints"
    assert sorted(p.name for p in ckpts.iterdir()) == ["best-epoch000.ckpt", "last.ckpt"]
    last = torch.load(ckpts / "last.ckpt", map_location="cpu", weights_only=False)
    assert (last["epoch"], last["global_step"]) == (2, 3 * torch.load(
        ckpts / "best-epoch000.ckpt", map_location="cpu", weights_only=False)["global_step"])


def test_folder_with_a_checkpoint_says_how_to_resume(tmp_path):
    last = tmp_path / "run" / "checkpoints" / "last.ckpt"
    last.parent.mkdir(parents=True)
    last.write_bytes(b"")
    with pytest.raises(ValueError, match=f"ckpt_path={last}"):
        run.train(_cfg(tmp_path), tmp_path / "run")
    with pytest.raises(ValueError, match="ckpt_path names no file"):
        run.train(_cfg(tmp_path, f"ckpt_path={tmp_path / 'nope.ckpt'}"), tmp_path / "run2")


def _cli(*overrides, timeout=120):
    env = dict(os.environ, PYTHONWARNINGS="ignore")
    return subprocess.run([sys.executable, "-m", "pignn.train", *TINY, *overrides], cwd=REPO, env=env,
                          capture_output=True, text=True, timeout=timeout)


def test_cli_refuses_to_start_over_in_a_folder_with_a_checkpoint(tmp_path):
    last = tmp_path / "run" / "checkpoints" / "last.ckpt"
    last.parent.mkdir(parents=True)
    last.write_bytes(b"")
    proc = _cli(f"hydra.run.dir={tmp_path / 'run'}", f"data.root={tmp_path / 'data'}")
    assert proc.returncode == 2, proc.stderr[-2000:]
    assert f"resume with ckpt_path={last}" in proc.stderr
    assert "Traceback" not in proc.stderr
    assert not (tmp_path / "data").exists()  # it stopped before doing any work


# --- NaN / inf --------------------------------------------------------------------------------
def _poison(monkeypatch, term: str, at_call: int, value=float("nan")):
    """Make loss term ``term`` non-finite in the ``at_call``-th training call of step_terms."""
    real = losses.step_terms
    calls = {"n": 0}

    def step_terms(*args, **kwargs):
        terms = real(*args, **kwargs)
        if torch.is_grad_enabled():  # training (validation and test run without grad)
            calls["n"] += 1
            if calls["n"] == at_call:
                terms[term] = terms[term] * value
        return terms

    monkeypatch.setattr(losses, "step_terms", step_terms)


@pytest.mark.parametrize("term, value", [("energy", float("nan")), ("collision", float("inf"))])
def test_non_finite_loss_stops_training_naming_step_and_term(tmp_path, monkeypatch, term, value):
    unroll = compose(TINY)["data"]["unroll"]
    _poison(monkeypatch, term, at_call=2 * unroll + 1, value=value)  # the first frame of step 2
    with pytest.raises(FloatingPointError, match=rf"step 2: loss term '{term}' is (nan|inf)"):
        run.train(_cfg(tmp_path, "trainer.max_epochs=3"), tmp_path / "run")  # step 2 exists however small


def test_non_finite_gradient_stops_training_naming_step_and_parameter(tmp_path, monkeypatch):
    """A finite loss with a NaN gradient: sqrt(u) at u = 0 has an infinite derivative."""
    real = losses.step_terms

    def step_terms(pred_pos, pred_vel, *args, **kwargs):
        terms = real(pred_pos, pred_vel, *args, **kwargs)
        if torch.is_grad_enabled():
            terms["pred"] = terms["pred"] + torch.sqrt(((pred_vel - pred_vel.detach()) ** 2).sum())
        return terms

    monkeypatch.setattr(losses, "step_terms", step_terms)
    with pytest.raises(FloatingPointError, match=r"step 0: gradient of 'sim\..+' is not finite"):
        run.train(_cfg(tmp_path), tmp_path / "run")


def test_nan_metric_never_becomes_the_best_checkpoint(tmp_path, monkeypatch):
    """Epoch 0 scores a poor but finite accuracy, epoch 1 a NaN: the best checkpoint is epoch 0."""
    from pignn.training.module import PIGNNModule

    real = PIGNNModule.rollout_metrics
    calls = {"n": 0}

    def rollout_metrics(self, scenes, chunk=256):
        metrics = real(self, scenes, chunk)
        if self.trainer.validating:  # the epoch-end rollouts of fit; test stays real
            calls["n"] += 1
            metrics["accuracy"] = 0.01 if calls["n"] == 1 else float("nan")
        return metrics

    monkeypatch.setattr(PIGNNModule, "rollout_metrics", rollout_metrics)
    monkeypatch.setattr(L.Trainer, "__init__", _keep_checkpoint_callback(L.Trainer.__init__))
    run.train(_cfg(tmp_path, "trainer.max_epochs=2"), tmp_path / "run")
    best = [p.name for p in (tmp_path / "run" / "checkpoints").glob("best-*.ckpt")]
    assert best == ["best-epoch000.ckpt"]
    assert math.isfinite(float(_SEEN["checkpoint"].best_model_score))


_SEEN: dict = {}


def _keep_checkpoint_callback(init):
    def wrapped(self, *args, callbacks=(), **kwargs):
        from lightning.pytorch.callbacks import ModelCheckpoint

        _SEEN["checkpoint"] = next(c for c in callbacks if isinstance(c, ModelCheckpoint))
        return init(self, *args, callbacks=callbacks, **kwargs)
    return wrapped


def test_gradient_clipping_is_on_by_default():
    trainer_cfg = compose()["trainer"]
    assert trainer_cfg["gradient_clip_val"] and trainer_cfg["gradient_clip_val"] > 0
    assert trainer_cfg.get("gradient_clip_algorithm", "norm") == "norm"


# --- bad overrides ----------------------------------------------------------------------------
CLI_BAD = [
    ("data.n_trian=5", "data.n_trian"),  # unknown key (Hydra, struct mode)
    ("model.hidden=abc", "model.hidden"),  # wrong type
    ("data.restitution=[0.5,1.5]", "data.restitution"),  # out of range
]


@pytest.mark.slow
@pytest.mark.parametrize("override, key", CLI_BAD)
def test_cli_bad_override_fails_at_start_up_naming_the_key(tmp_path, override, key):
    proc = _cli(override, f"hydra.run.dir={tmp_path / 'run'}", f"data.root={tmp_path / 'data'}", timeout=60)
    assert proc.returncode != 0
    assert key in proc.stderr
    assert not (tmp_path / "data").exists()  # refused before generating anything


# Keys that YAML cannot range-check: each must name its key at start-up.
RANGE_CHECKED = [
    ("trainer.max_epochs=abc", "trainer.max_epochs"),
    ("trainer.max_epochs=-2", "trainer.max_epochs"),
    ("trainer.gradient_clip_val=-1", "trainer.gradient_clip_val"),
    ("optim.scheduler=linear", "optim.scheduler"),
    ("optim.weight_decay=-1", "optim.weight_decay"),
    ("eval.rollout_scenes=0", "eval.rollout_scenes"),
    ("data.gen_workers=0", "data.gen_workers"),
    ("data.loader_workers=-1", "data.loader_workers"),
    ("data.workers=0", "data.workers"),  # the old names still work, and are checked under their name
    ("data.num_workers=-1", "data.num_workers"),
    ("threads=-1", "threads"),
]


@pytest.mark.parametrize("override, key", RANGE_CHECKED)
def test_range_checked_keys_fail_at_start_up(override, key):
    with pytest.raises(ValueError, match=key.replace(".", r"\.")):
        validate_config(compose([override]))


# --- fine-tuning from a checkpoint's weights ---------------------------------------------------
def test_init_from_loads_the_weights_and_refuses_another_architecture(uninterrupted):
    """init_from= starts a new run from a checkpoint's weights and feature statistics (not its
    optimiser or epoch); a checkpoint of another width is refused, naming the first key that differs."""
    from pignn.training.module import PIGNNModule

    root, _ = uninterrupted
    last = root / "uninterrupted" / "checkpoints" / "last.ckpt"
    module = PIGNNModule(_cfg(root), init_from=last)
    saved = {k.removeprefix("sim."): v for k, v in torch.load(last, weights_only=True)["state_dict"].items()}
    for key, value in module.sim.state_dict().items():
        assert torch.equal(value, saved[key]), key
    with pytest.raises(ValueError, match=r"init_from=.*another architecture"):
        PIGNNModule(_cfg(root, "model.hidden=32"), init_from=last)
    with pytest.raises(ValueError, match="init_from names no file"):
        run.train(_cfg(root, f"init_from={root / 'nope.ckpt'}"), root / "none")


def test_init_from_then_one_epoch_trains_and_the_fine_tune_resumes(uninterrupted):
    """A fine-tune trains; resumed with ckpt_path= (init_from still in its config, its file gone) it
    continues from its own checkpoint and reaches the metrics of an uninterrupted fine-tune."""
    import shutil

    root, _ = uninterrupted
    start = root / "start.ckpt"
    shutil.copy(root / "uninterrupted" / "checkpoints" / "last.ckpt", start)
    want = run.train(_cfg(root, f"init_from={start}", "trainer.max_epochs=2"), root / "finetuned")
    assert want["epochs"] == 2 and math.isfinite(want["accuracy"])
    run.train(_cfg(root, f"init_from={start}", "trainer.max_epochs=1"), root / "finetune_cut")
    start.unlink()
    got = run.train(_cfg(root, f"init_from={start}", "trainer.max_epochs=2",
                         f"ckpt_path={root / 'finetune_cut' / 'checkpoints' / 'last.ckpt'}"), root / "finetune_cut")
    _same_metrics(want, got)

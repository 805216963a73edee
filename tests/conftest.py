"""Shared fixtures: the real config, composed once and shrunk to seconds."""
from __future__ import annotations

import os
from pathlib import Path

import pytest
import torch

REPO = Path(__file__).resolve().parents[1]
CONF = REPO / "conf"
SHARED = REPO.parent / "shared"

torch.set_num_threads(1)  # CI has 2 cores; tests run faster without thread contention
os.environ.setdefault("PYTHONHASHSEED", "0")


def compose(overrides=()):
    """The real config.yaml with ``overrides``, as plain containers."""
    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir
    from omegaconf import OmegaConf

    with initialize_config_dir(config_dir=str(CONF), version_base=None):
        cfg = hydra_compose("config", overrides=list(overrides))
    return OmegaConf.to_container(cfg, resolve=True)


TINY = ["data.n_train=40", "data.n_val=8", "data.n_test=8", "data.steps=20", "data.gen_workers=1",
        "data.batch_size=16", "model.hidden=16", "model.heads=2", "model.layers=1",
        "trainer.max_epochs=1", "trainer.enable_progress_bar=false", "eval.rollout_scenes=8",
        "trainer.accelerator=cpu"]  # the CPU tests stay on the CPU when the machine has a GPU


@pytest.fixture
def tiny_cfg(tmp_path):
    """A whole run config that trains in seconds, with its data under tmp_path."""
    return compose(TINY + [f"data.root={tmp_path / 'data'}"])

"""Shared glue for the Hydra entry points: plain configs, the run folder, one-line errors."""
from __future__ import annotations

import functools
import sys
from pathlib import Path

from omegaconf import DictConfig, OmegaConf


def run_dir() -> Path:
    from hydra.core.hydra_config import HydraConfig

    return Path(HydraConfig.get().runtime.output_dir)


def plain(cfg: DictConfig) -> dict:
    """Resolved plain containers: safe to pickle into checkpoints (DESIGN §10)."""
    return OmegaConf.to_container(cfg, resolve=True)


def one_line_errors(prog: str):
    """Bad input or config: one line on stderr and exit status 2, never a traceback."""
    def wrap(fn):
        @functools.wraps(fn)
        def inner(*args, **kwargs):
            try:
                return fn(*args, **kwargs)
            except ValueError as err:
                print(f"{prog}: error: {err}", file=sys.stderr)
                sys.exit(2)
        return inner
    return wrap

"""Shared glue for the Hydra entry points: plain configs, the run folder, one-line errors."""
from __future__ import annotations

import functools
import os
import sys
from pathlib import Path

from omegaconf import DictConfig, OmegaConf

from .args import EXIT_BAD_INPUT, one_line


def run_dir() -> Path:
    from hydra.core.hydra_config import HydraConfig

    return Path(HydraConfig.get().runtime.output_dir)


def plain(cfg: DictConfig) -> dict:
    """Resolved plain containers: safe to pickle into checkpoints (DESIGN §10)."""
    return OmegaConf.to_container(cfg, resolve=True)


def one_line_errors(prog: str):
    """Bad input or config: one line on stderr and exit status 2, never a traceback (the same
    line and status as the key=value CLIs of :mod:`pignn.cli.args`; ``PIGNN_TRACEBACK=1`` shows it)."""
    def wrap(fn):
        @functools.wraps(fn)
        def inner(*args, **kwargs):
            try:
                return fn(*args, **kwargs)
            except ValueError as err:
                if os.environ.get("PIGNN_TRACEBACK"):
                    raise
                print(f"{prog}: error: {one_line(err)}", file=sys.stderr)
                sys.exit(EXIT_BAD_INPUT)
        return inner
    return wrap

"""Checks of the values a key=value command was given (``pignn.cli.hydra_app.command``).

Hydra has already typed each value by its grammar (``steps=3`` an int, ``steps=2.5`` a float,
``correction=false`` a bool, ``engine=exact`` a string, ``checkpoint=null`` None). Each check takes
the key and that value, and returns it as the command needs it or raises ``ValueError`` naming
``key=value``; ``None`` (not given) passes through as ``None``.
"""
from __future__ import annotations

from pathlib import Path
from typing import Sequence


def _shown(value) -> str:
    if isinstance(value, bool):
        return str(value).lower()
    return "" if value is None else str(value)


def _refuse(key: str, value, reason: str):
    raise ValueError(f"{key}={_shown(value)}: {reason}")


def path(key: str, value, suffixes: Sequence[str] = ()) -> Path | None:
    """A file name, ending in one of ``suffixes`` when given."""
    if value is None:
        return None
    if not isinstance(value, str) or not value:
        _refuse(key, value, "expected a file name")
    if suffixes and Path(value).suffix not in suffixes:
        _refuse(key, value, f"must end in {' or '.join(suffixes)}")
    return Path(value)


def positive_int(key: str, value) -> int | None:
    """A count (``steps=``, ``frames=``): an integer > 0."""
    if value is not None and (isinstance(value, bool) or not isinstance(value, int) or value <= 0):
        _refuse(key, value, "expected a positive integer")
    return value


def non_negative_int(key: str, value) -> int | None:
    """An integer ≥ 0 (``refine=0`` is no refinement)."""
    if value is not None and (isinstance(value, bool) or not isinstance(value, int) or value < 0):
        _refuse(key, value, "expected a non-negative integer")
    return value


def integer(key: str, value) -> int | None:
    """Any integer (``seed=``)."""
    if value is not None and (isinstance(value, bool) or not isinstance(value, int)):
        _refuse(key, value, "expected an integer")
    return value


def positive_number(key: str, value) -> float | None:
    """A finite number > 0 (``lr=``)."""
    if value is not None and (isinstance(value, bool) or not isinstance(value, (int, float))
                              or not 0 < value < float("inf")):
        _refuse(key, value, "expected a positive number")
    return None if value is None else float(value)


def fraction(key: str, value) -> float | None:
    """A number in [0, 1] (``restitution=``)."""
    if value is not None and (isinstance(value, bool) or not isinstance(value, (int, float)) or not 0 <= value <= 1):
        _refuse(key, value, "expected a number in [0, 1]")
    return None if value is None else float(value)


def boolean(key: str, value) -> bool | None:
    """A switch: true or false."""
    if value is not None and not isinstance(value, bool):
        _refuse(key, value, "expected true or false")
    return value


def choice(key: str, value, options: Sequence[str]) -> str | None:
    """One of ``options``."""
    if value is not None and value not in options:
        _refuse(key, value, f"must be one of {', '.join(options)}")
    return value


def device(key: str, value) -> str | None:
    """A torch device this machine has (cpu, cuda, cuda:1, ...)."""
    if value is None:
        return None
    import torch  # only the commands that run a model take device=

    try:
        dev = torch.device(value) if isinstance(value, str) else None
    except (RuntimeError, ValueError):
        dev = None
    if dev is None:
        _refuse(key, value, "expected a torch device such as cpu, cuda or cuda:1")
    if dev.type == "cuda" and not torch.cuda.is_available():
        _refuse(key, value, "no CUDA device on this machine")
    if dev.type == "cuda" and dev.index is not None and dev.index >= torch.cuda.device_count():
        _refuse(key, value, f"this machine has {torch.cuda.device_count()} CUDA device(s)")
    return value

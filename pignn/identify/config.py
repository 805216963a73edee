"""The identify room's settings, read from ``conf/identify.yaml`` (the one place they are written)."""
from __future__ import annotations

from dataclasses import dataclass, fields
from pathlib import Path

import yaml

CONFIG_FILE = Path(__file__).resolve().parents[1] / "conf" / "identify.yaml"


@dataclass(frozen=True)
class FitConfig:
    """The fit's budget: ``screen`` guesses costed, the best ``starts`` run for at most
    ``iterations`` LM iterations each."""

    screen: int
    starts: int
    iterations: int
    tol: float
    seed: int

    def __post_init__(self):
        _require(self, "fit", ("screen", "starts", "iterations"), "a positive integer",
                 lambda x: isinstance(x, int) and x >= 1)
        if not 0 <= self.tol < 1:
            raise ValueError(f"identify: fit.tol must lie in [0, 1), got {self.tol!r}")


@dataclass(frozen=True)
class RefineConfig:
    """``refine=K`` of the learned guess: the refined guess is kept where its cost is at most ``gate``
    times the noise's expected cost (σ at least ``noise_floor`` m); where it ends above ``retry``
    times that, the best ``starts`` of ``screen`` seeded restarts are refined beside it."""

    gate: float
    noise_floor: float
    retry: float
    screen: int
    starts: int
    seed: int

    def __post_init__(self):
        _require(self, "refine", ("gate", "noise_floor", "retry"), "a number >= 0",
                 lambda x: isinstance(x, (int, float)) and x >= 0)
        _require(self, "refine", ("screen", "starts"), "a non-negative integer", lambda x: isinstance(x, int) and x >= 0)


@dataclass(frozen=True)
class LearnedConfig:
    """How ``method=learned`` reads a window: each pass's output averaged over the window turned by
    2πk / ``rotations``, k = 0 .. rotations − 1 (1: one look)."""

    rotations: int

    def __post_init__(self):
        _require(self, "learned", ("rotations",), "a positive integer", lambda x: isinstance(x, int) and x >= 1)


def _require(cfg, section: str, names: tuple, what: str, ok) -> None:
    """Refuse the first setting of ``names`` that is a bool or fails ``ok``, naming it and ``what`` it must be."""
    for name in names:
        value = getattr(cfg, name)
        if isinstance(value, bool) or not ok(value):
            raise ValueError(f"identify: {section}.{name} must be {what}, got {value!r}")


@dataclass(frozen=True)
class SuiteConfig:
    """The observed suite of DESIGN §6: body counts, scenes per count, window H, forecast, σ list, seed."""

    n_bodies: tuple
    scenes_per_count: int
    window: int
    steps: int
    noise: tuple
    seed: int

    def __post_init__(self):
        object.__setattr__(self, "n_bodies", tuple(int(n) for n in self.n_bodies))
        object.__setattr__(self, "noise", tuple(float(s) for s in self.noise))


def load(section: str, **overrides):
    """``FitConfig``, ``LearnedConfig``, ``RefineConfig`` or ``SuiteConfig`` from the YAML, with
    ``overrides`` (unknown keys refused)."""
    cls = {"fit": FitConfig, "learned": LearnedConfig, "refine": RefineConfig, "suite": SuiteConfig}[section]
    values = yaml.safe_load(CONFIG_FILE.read_text())[section]
    names = {f.name for f in fields(cls)}
    unknown = sorted(set(overrides) - names)
    if unknown:
        raise ValueError(f"identify: unknown {section} setting {unknown[0]!r} (settings: {', '.join(sorted(names))})")
    return cls(**{**values, **overrides})

"""What a learned simulator is built from: one frozen dataclass, each field tied to its run-config key.

The defaults are written once, in the package's YAML (``conf/model``, ``conf/graph``, ``conf/data``),
and :meth:`SimulatorSpec.default` reads them there; the constructors, checkpoints and benches all go
through :meth:`SimulatorSpec.from_run_config`, so no list of the model's keys is spelled out twice.

    spec = SimulatorSpec.from_run_config(cfg)          # a composed run config, or a checkpoint's
    sim = build_simulator(spec)                        # EventSimulator or LearnedSimulator by spec.kinematics
    LearnedSimulator(hidden=16, layers=1)              # the package defaults, two fields changed
"""
from __future__ import annotations

import functools
from dataclasses import dataclass, field, fields
from pathlib import Path

CONF_DIR = Path(__file__).resolve().parent.parent / "conf"


def _key(name: str):
    return field(metadata={"key": name})


@dataclass(frozen=True)
class SimulatorSpec:
    """Every constructor argument of a learned simulator (DESIGN §3–4); ``key`` names where a run
    config holds it. Values are checked by the simulator that is built from it (and, for a run, by
    ``training.config.SCHEMA`` first)."""

    hidden: int = _key("model.hidden")
    layers: int = _key("model.layers")
    heads: int = _key("model.heads")
    attention: bool = _key("model.attention")
    decoder: str = _key("model.decoder")
    kinematics: str = _key("model.kinematics")
    prior: bool = _key("model.prior")
    correction: bool = _key("model.correction")
    impulse_scale: str = _key("model.impulse_scale")
    impulse_form: str = _key("model.impulse_form")
    response: str = _key("model.response")
    response_friction: bool = _key("model.response_friction")
    stick_zone: float = _key("model.stick_zone")
    response_features: str = _key("model.response_features")
    slip_floor: float = _key("model.slip_floor")
    conv: str = _key("model.conv")
    graph_kind: str = _key("graph.kind")
    features: str = _key("graph.features")
    radius_cutoff: float = _key("graph.radius_cutoff")
    contact_margin: float = _key("graph.contact_margin")
    contact_chain: bool = _key("graph.contact_chain")
    dt: float = _key("data.dt")

    @classmethod
    def from_run_config(cls, cfg: dict) -> "SimulatorSpec":
        """The spec a (plain, resolved) run config describes; a key it lacks raises ValueError naming it."""
        values = {}
        for f in fields(cls):
            section, key = f.metadata["key"].split(".")
            try:
                values[f.name] = cfg[section][key]
            except (KeyError, TypeError):
                raise ValueError(f"config: {f.metadata['key']} is missing (a learned simulator needs it)") from None
        return cls(**values)

    @classmethod
    def default(cls) -> "SimulatorSpec":
        """The package's defaults: the groups ``conf/config.yaml`` composes by default."""
        return _package_default()

    def as_dict(self) -> dict:
        return {f.name: getattr(self, f.name) for f in fields(self)}


@functools.cache
def _package_default() -> SimulatorSpec:
    from omegaconf import OmegaConf

    groups = {}
    for entry in OmegaConf.to_container(OmegaConf.load(CONF_DIR / "config.yaml"))["defaults"]:
        if isinstance(entry, dict):
            groups.update(entry)
    cfg = {section: OmegaConf.to_container(OmegaConf.load(CONF_DIR / section / f"{groups[section]}.yaml"))
           for section in ("model", "graph", "data")}
    return SimulatorSpec.from_run_config(cfg)

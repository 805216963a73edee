"""Checkpoints in, PretrainedModel out — without Lightning (the model room does not need it).

A Lightning checkpoint of ``PIGNNModule`` holds ``hyper_parameters['cfg']`` (the run config as
plain containers) and ``state_dict`` with the simulator's weights under ``sim.``. The shipped
checkpoint (``pignn/pretrained/pignn.ckpt``) is the same layout, stripped of optimiser state.
"""
from __future__ import annotations

import copy
import warnings
from pathlib import Path

import torch

from .api import PretrainedModel
from .event_simulator import EventSimulator
from .response import with_log_inputs
from .simulator import LearnedSimulator
from .spec import SimulatorSpec

KINEMATICS = ("events", "frame")

SHIPPED = Path(__file__).resolve().parents[1] / "pretrained" / "pignn.ckpt"

# The checkpoint schema, written beside the run config as ckpt["pignn"] = {"schema": N, "kind": K}.
# Version 1 (no "pignn" entry) is every checkpoint written before the key renames below.
SCHEMA_VERSION = 2
KINDS = ("model", "hybrid", "identify")  # learned model, solver + learned correction, observed-scene inference
# Keys renamed between schema versions, old -> new, applied in order to an older checkpoint's config
# before anything is filled in: a renamed key keeps its value (a solver-only checkpoint with
# model.residual=false stays correction=false: its network must not start running).
RENAMED_KEYS = {1: {("model", "residual"): ("model", "correction")}}
# Keys added to the run config after checkpoints were first written, each with the value that
# reproduces such a checkpoint (what the code did before the key existed). Only a config read from
# a checkpoint is filled in; a composed run config holds every key, and conf/ is their one source.
CHECKPOINT_UPGRADES = {("model", "prior"): False, ("model", "correction"): True, ("graph", "contact_chain"): False,
                       ("model", "impulse_scale"): "global", ("model", "impulse_form"): "linear",
                       ("loss", "velocity_l1"): 0.0, ("loss", "contact"): 0.0, ("model", "kinematics"): "frame",
                       ("model", "response"): "free", ("model", "response_friction"): True,
                       ("model", "stick_zone"): 0.0, ("model", "response_features"): "plain",
                       ("model", "slip_floor"): -1.0,
                       ("model", "conv"): "transformer"}


def checkpoint_kind(cfg: dict) -> str:
    """What a run config trains: ``identify`` (its ``task``), ``hybrid`` (a prior under the network) or ``model``."""
    if cfg.get("task") == "identify" or cfg.get("kind") == "pignn.identify":  # a run config, or an identify
        return "identify"                                                      # checkpoint's own section
    return "hybrid" if (cfg.get("model") or {}).get("prior") else "model"


def schema_entry(cfg: dict) -> dict:
    """The ``ckpt["pignn"]`` entry every checkpoint of this version carries."""
    return {"schema": SCHEMA_VERSION, "kind": checkpoint_kind(cfg)}


def simulator_from_config(cfg: dict) -> LearnedSimulator:
    """The LearnedSimulator a run config describes (``SimulatorSpec.from_run_config``: the keys of
    conf/model, conf/graph and data.dt); an event model when ``model.kinematics=events``."""
    spec = SimulatorSpec.from_run_config(cfg)
    return (EventSimulator if uses_events(cfg["model"]) else LearnedSimulator)(spec)


def load_weights(sim: LearnedSimulator, path) -> None:
    """Fine-tuning: ``sim`` takes a checkpoint's weights and feature statistics. The checkpoint's
    architecture must be ``sim``'s: a key or shape that differs is refused, naming it. One change is
    bridged: a bounded response with plain features into one with log features
    (``model.response_features=log``), whose new inputs start at zero weight (the same function)."""
    cfg, state = read_checkpoint(path)
    own = sim.state_dict()
    if _gains_log_inputs(cfg, sim):
        state = with_log_inputs(state)
    differ = sorted(set(own) ^ set(state))
    if differ:
        raise ValueError(f"config: init_from={path} has another architecture (key {differ[0]!r} differs)")
    for key, value in state.items():
        if tuple(value.shape) != tuple(own[key].shape):
            raise ValueError(f"config: init_from={path} has another architecture "
                             f"({key}: {tuple(value.shape)} here {tuple(own[key].shape)})")
    sim.load_state_dict(state)


def _gains_log_inputs(cfg: dict, sim: LearnedSimulator) -> bool:
    """Whether ``sim``'s response reads the log inputs and the checkpoint's (a bounded event response) does not."""
    model = cfg.get("model") or {}
    return (getattr(sim.decoder, "logs", False) and model.get("kinematics") == "events"
            and model.get("response") == "bounded" and model.get("response_features") == "plain")


def kinematics_problem(model_cfg: dict) -> str | None:
    """Why a model config's ``kinematics`` cannot run (None if it can): ``events`` runs the learned
    response inside the frame solver's event loop, which needs the impulse decoder and no prior; a
    hybrid or the paper's per-node Δv decoder resolves its frame at once (``frame``)."""
    kinematics = model_cfg.get("kinematics", "frame")
    if kinematics not in KINEMATICS:
        return f"must be one of {', '.join(KINEMATICS)}, got {kinematics!r}"
    if kinematics == "events" and (model_cfg["decoder"] != "impulse" or model_cfg["prior"]):
        return ("=events needs model.decoder=impulse and model.prior=false (the hybrid and the node decoder "
                "resolve a frame at once: model.kinematics=frame)")
    return None


def uses_events(model_cfg: dict) -> bool:
    """Whether a model config runs the learned response inside the event loop; ValueError if it cannot run."""
    problem = kinematics_problem(model_cfg)
    if problem:
        raise ValueError(f"model.kinematics{'' if problem.startswith('=') else ' '}{problem}")
    return model_cfg.get("kinematics", "frame") == "events"


def upgraded(cfg: dict, schema: int = SCHEMA_VERSION) -> dict:
    """A checkpoint's run config brought to this schema (a new dict): keys renamed since ``schema``
    (:data:`RENAMED_KEYS`), then the keys of :data:`CHECKPOINT_UPGRADES` it predates filled in."""
    cfg = copy.deepcopy(cfg)
    for version in range(schema, SCHEMA_VERSION):
        for (section, old), (new_section, new) in RENAMED_KEYS.get(version, {}).items():
            if old in cfg.get(section, {}):
                cfg.setdefault(new_section, {})[new] = cfg[section].pop(old)
    for (section, key), value in CHECKPOINT_UPGRADES.items():
        cfg.setdefault(section, {}).setdefault(key, value)
    return cfg


def read_checkpoint(path) -> tuple[dict, dict]:
    """(run config, simulator state_dict) of a checkpoint; ValueError if it is not one of ours."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{path}: no such checkpoint")
    try:
        ckpt = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as err:  # truncated file, not a torch file, foreign pickle
        raise ValueError(f"{path}: not a readable checkpoint ({type(err).__name__})") from None
    cfg = (ckpt.get("hyper_parameters") or {}).get("cfg") if isinstance(ckpt, dict) else None
    if not isinstance(cfg, dict) or "state_dict" not in ckpt:
        raise ValueError(f"{path}: not a pignn checkpoint (no hyper_parameters.cfg / state_dict)")
    entry = ckpt.get("pignn") or {"schema": 1}
    schema = entry.get("schema")
    if not isinstance(schema, int) or not 1 <= schema <= SCHEMA_VERSION:
        raise ValueError(f"{path}: checkpoint schema {schema!r} is not one this pignn reads (1..{SCHEMA_VERSION}); "
                         "a newer pignn wrote it")
    kind = entry.get("kind", checkpoint_kind(cfg))
    if kind == "identify":
        raise ValueError(f"{path}: an identify checkpoint (observed-scene inference): load it with "
                         "pignn.identify(..., checkpoint=PATH), not as a simulator")
    state = {k.removeprefix("sim."): v for k, v in ckpt["state_dict"].items() if k.startswith("sim.")}
    return upgraded(cfg, schema), state


def load_model(path=None, device="cpu", correction: bool | None = None, residual: bool | None = None) -> PretrainedModel:
    """The shipped learned model (``pignn.ckpt``), or the checkpoint at ``path``.

    ``correction`` (hybrid checkpoints only): None runs the model as its checkpoint says; False its
    prior alone (the frame solver, no network); True its learned correction too. ``residual`` is
    its old name: it still works, with a DeprecationWarning."""
    if residual is not None:
        warnings.warn("load_model(residual=...) is now load_model(correction=...)", DeprecationWarning, stacklevel=2)
        correction = residual if correction is None else correction
    if path is None:
        if not SHIPPED.is_file():
            raise ValueError(f"no shipped checkpoint at {SHIPPED}; pass a path")
        path = SHIPPED
    cfg, state = read_checkpoint(path)
    if correction is not None:  # correction=false without a prior: LearnedSimulator refuses it, naming the key
        cfg["model"]["correction"] = bool(correction)
    sim = simulator_from_config(cfg)
    sim.load_state_dict(state)
    model = PretrainedModel.from_simulator(sim.eval(), device=device)
    model.config = cfg
    model.path = str(path)
    return model


def without_correction(model: PretrainedModel) -> PretrainedModel:
    """The same model without its learned correction: the prior (the frame solver) alone.

    For measuring what training adds on top of the prior (``correction=false`` in evaluate and
    the stability probe). Returns a new model: the argument keeps its trained weights."""
    simulator = model.simulator.without_correction()
    prior = copy.copy(model)  # keeps what load_model attached (config, path)
    prior.simulator = simulator.eval()
    return prior


def export_checkpoint(src, dst, correction: bool | None = None) -> Path:
    """Strip a training checkpoint to what inference needs (config + simulator weights); ``correction``
    (None: as trained) sets whether the exported model runs its learned correction by default.

    ``src`` may be a list of checkpoints of one architecture: their weights are averaged uniformly
    (a model soup: fine-tunes of one start lie in one basin, and their mean is smoother than each;
    the README's paper model), the config is the first one's."""
    cfg, state = averaged_checkpoint(src) if isinstance(src, (list, tuple)) else read_checkpoint(src)
    if correction is not None:
        cfg["model"]["correction"] = bool(correction)
    return write_checkpoint(cfg, state, dst)


def write_checkpoint(cfg: dict, state: dict, dst) -> Path:
    """An inference checkpoint of a run config and a simulator ``state_dict`` at ``dst``, written atomically."""
    dst = Path(dst)
    dst.parent.mkdir(parents=True, exist_ok=True)
    tmp = dst.with_suffix(".tmp")
    torch.save({"hyper_parameters": {"cfg": cfg}, "pignn": schema_entry(cfg),
                "state_dict": {f"sim.{k}": v for k, v in state.items()}}, tmp)
    tmp.replace(dst)
    return dst


def averaged_checkpoint(sources) -> tuple[dict, dict]:
    """(config of the first, uniform average of the simulator weights) of checkpoints that share one
    architecture (the same model and graph config, the same weight names and shapes); ValueError if not."""
    if not sources:
        raise ValueError("averaging checkpoints: no checkpoint given")
    read = [read_checkpoint(path) for path in sources]
    cfg, first = read[0]
    for path, (other_cfg, state) in zip(sources[1:], read[1:]):
        same = all(other_cfg.get(k) == cfg.get(k) for k in ("model", "graph")) and state.keys() == first.keys() \
            and all(state[k].shape == first[k].shape for k in first)
        if not same:
            raise ValueError(f"{path}: another architecture than {sources[0]} (model, graph or weights differ): "
                             "only checkpoints of one model can be averaged")
    # integer buffers (counters, indices) are the first checkpoint's; floating weights are averaged
    return cfg, {k: (torch.stack([s[k].double() for _, s in read]).mean(0).to(v.dtype)
                     if torch.is_floating_point(v) else v) for k, v in first.items()}

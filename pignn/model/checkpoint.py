"""Checkpoints in, PretrainedModel out — without Lightning (the model room does not need it).

A Lightning checkpoint of ``PIGNNModule`` holds ``hyper_parameters['cfg']`` (the run config as
plain containers) and ``state_dict`` with the simulator's weights under ``sim.``. The shipped
checkpoint (``pignn/pretrained/pignn.ckpt``) is the same layout, stripped of optimiser state.
"""
from __future__ import annotations

import copy
from pathlib import Path

import torch

from .api import PretrainedModel
from .event_simulator import EventSimulator
from .simulator import LearnedSimulator

KINEMATICS = ("events", "frame")

SHIPPED = Path(__file__).resolve().parents[1] / "pretrained" / "pignn.ckpt"
# Keys added to the run config after checkpoints were first written, each with the value that
# reproduces such a checkpoint (what the code did before the key existed). Only a config read from
# a checkpoint is filled in; a composed run config holds every key, and conf/ is their one source.
CHECKPOINT_UPGRADES = {("model", "prior"): False, ("model", "residual"): True, ("graph", "contact_chain"): False,
                       ("model", "impulse_scale"): "global", ("model", "impulse_form"): "linear",
                       ("loss", "velocity_l1"): 0.0, ("model", "kinematics"): "frame"}


def simulator_from_config(cfg: dict) -> LearnedSimulator:
    """The LearnedSimulator a run config describes (keys of conf/model, conf/graph, data.dt). Every
    constructor argument comes from the config: LearnedSimulator's own defaults play no part."""
    m, g = cfg["model"], cfg["graph"]
    args = dict(hidden=m["hidden"], layers=m["layers"], heads=m["heads"], attention=m["attention"],
                decoder=m["decoder"], graph_kind=g["kind"], features=g["features"],
                radius_cutoff=g["radius_cutoff"], contact_margin=g["contact_margin"],
                dt=cfg["data"]["dt"], contact_chain=g["contact_chain"],
                prior=m["prior"], residual=m["residual"],
                impulse_scale=m["impulse_scale"], impulse_form=m["impulse_form"])
    if uses_events(m):
        return EventSimulator(**args)
    return LearnedSimulator(**args)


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


def upgraded(cfg: dict) -> dict:
    """A checkpoint's run config with the keys of :data:`CHECKPOINT_UPGRADES` it predates (a new dict)."""
    cfg = copy.deepcopy(cfg)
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
    state = {k.removeprefix("sim."): v for k, v in ckpt["state_dict"].items() if k.startswith("sim.")}
    return upgraded(cfg), state


def load_model(path=None, device="cpu", residual: bool | None = None) -> PretrainedModel:
    """The shipped learned model (``pignn.ckpt``), or the checkpoint at ``path``.

    ``residual`` (hybrid checkpoints only): None runs the model as its checkpoint says; False its
    prior alone (the frame solver, no network); True its learned correction too."""
    if path is None:
        if not SHIPPED.is_file():
            raise ValueError(f"no shipped checkpoint at {SHIPPED}; pass a path")
        path = SHIPPED
    cfg, state = read_checkpoint(path)
    if residual is not None:  # residual=false without a prior: LearnedSimulator refuses it, naming the key
        cfg["model"]["residual"] = bool(residual)
    sim = simulator_from_config(cfg)
    sim.load_state_dict(state)
    model = PretrainedModel.from_simulator(sim.eval(), device=device)
    model.config = cfg
    model.path = str(path)
    return model


def without_residual(model: PretrainedModel) -> PretrainedModel:
    """The same model without its learned correction: the prior (the frame solver) alone.

    For measuring what training adds on top of the prior (``residual=false`` in evaluate and
    the stability probe). Returns a new model: the argument keeps its trained weights."""
    simulator = model.simulator.without_residual()
    prior = copy.copy(model)  # keeps what load_model attached (config, path)
    prior.simulator = simulator.eval()
    return prior


def export_checkpoint(src, dst, residual: bool | None = None) -> Path:
    """Strip a training checkpoint to what inference needs (config + simulator weights); ``residual``
    (None: as trained) sets whether the exported model runs its learned correction by default."""
    cfg, state = read_checkpoint(src)
    if residual is not None:
        cfg["model"]["residual"] = bool(residual)
    dst = Path(dst)
    dst.parent.mkdir(parents=True, exist_ok=True)
    tmp = dst.with_suffix(".tmp")
    torch.save({"hyper_parameters": {"cfg": cfg}, "state_dict": {f"sim.{k}": v for k, v in state.items()}}, tmp)
    tmp.replace(dst)
    return dst

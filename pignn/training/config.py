"""Start-up checks of a composed run config: a bad value fails at once, naming its key.

Hydra already refuses unknown keys (the config is in struct mode); these checks
cover types and ranges, which YAML cannot express.
"""
from __future__ import annotations

from ..graphs.features import FEATURE_KINDS
from ..model.checkpoint import KINEMATICS, kinematics_problem
from ..model.decoders import DECODERS as _DECODERS, FORMS, SCALES
from .losses import WEIGHTED_TERMS

ENGINES = ("pymunk", "exact")
GRAPH_KINDS = ("full", "radius", "contact")
FEATURES = FEATURE_KINDS  # invariant, paper
SCHEDULERS = ("cosine", "none")
DECODERS = tuple(_DECODERS)  # impulse, node, equivariant: the model's own registry
# decoders whose output can follow the scene's orientation only if the node features carry it
GLOBAL_FRAME_DECODERS = ("node",)


def _fail(key, message, value):
    raise ValueError(f"config: {key} {message}, got {value!r}")


def _number(cfg, key, low=None, high=None, strict_low=False, integer=False):
    section, _, name = key.rpartition(".")
    node = cfg
    for part in section.split(".") if section else []:
        node = node[part]
    value = node[name]
    kind = int if integer else (int, float)
    if isinstance(value, bool) or not isinstance(value, kind):
        _fail(key, "must be " + ("an integer" if integer else "a number"), value)
    if low is not None and (value <= low if strict_low else value < low):
        _fail(key, f"must be {'>' if strict_low else '>='} {low}", value)
    if high is not None and value > high:
        _fail(key, f"must be <= {high}", value)
    return value


def _range(cfg, key, low, high=None):
    value = cfg["data"][key]
    if not isinstance(value, (list, tuple)) or len(value) != 2 or not all(
            isinstance(v, (int, float)) and not isinstance(v, bool) for v in value):
        _fail(f"data.{key}", "must be [low, high]", value)
    if value[0] > value[1] or value[0] < low or (high is not None and value[1] > high):
        _fail(f"data.{key}", f"must satisfy {low} <= low <= high" + (f" <= {high}" if high is not None else ""), value)


def _counts(value, key):
    if not isinstance(value, (list, tuple)) or not value or not all(
            isinstance(n, int) and not isinstance(n, bool) and n >= 1 for n in value):
        _fail(key, "must be a non-empty list of body counts >= 1", value)


def _choice(value, key, options):
    if value not in options:
        _fail(key, f"must be one of {', '.join(options)}", value)


def validate_config(cfg: dict) -> None:
    """Raise ValueError naming the first bad key of a plain (resolved) run config."""
    _number(cfg, "seed", integer=True)
    d = cfg["data"]
    _choice(d["engine"], "data.engine", ENGINES)
    for split in ("train", "val", "test"):
        _number(cfg, f"data.n_{split}", low=1, integer=True)
    _counts(d["n_bodies"], "data.n_bodies")
    if d.get("test_n_bodies") is not None:
        _counts(d["test_n_bodies"], "data.test_n_bodies")
    _range(cfg, "mass", 0)
    _range(cfg, "radius", 0)
    _range(cfg, "speed", 0)
    _range(cfg, "restitution", 0, 1)
    if cfg["data"]["mass"][0] <= 0 or cfg["data"]["radius"][0] <= 0:
        _fail("data.mass/data.radius", "lower bounds must be > 0", (d["mass"], d["radius"]))
    _number(cfg, "data.dt", low=0, strict_low=True)
    _number(cfg, "data.steps", low=1, integer=True)
    _number(cfg, "data.substeps", low=1, integer=True)
    _number(cfg, "data.unroll", low=1, high=d["steps"], integer=True)
    _number(cfg, "data.batch_size", low=1, integer=True)
    _number(cfg, "data.quiet_share", low=0, high=1)
    if d["box"] is not None and (not isinstance(d["box"], (list, tuple)) or len(d["box"]) != 4
                                 or d["box"][2] <= d["box"][0] or d["box"][3] <= d["box"][1]):
        _fail("data.box", "must be null or [xmin, ymin, xmax, ymax] with xmax > xmin, ymax > ymin", d["box"])
    _number(cfg, "data.box_share", low=0, high=1)
    _choice(cfg["graph"]["kind"], "graph.kind", GRAPH_KINDS)
    _choice(cfg["graph"]["features"], "graph.features", FEATURES)
    _number(cfg, "graph.radius_cutoff", low=0, strict_low=True)
    _number(cfg, "graph.contact_margin", low=0)
    m = cfg["model"]
    _number(cfg, "model.hidden", low=1, integer=True)
    _number(cfg, "model.layers", low=0, integer=True)
    _number(cfg, "model.heads", low=1, integer=True)
    if not isinstance(m["attention"], bool):
        _fail("model.attention", "must be true or false", m["attention"])
    if m["attention"] and m["hidden"] % m["heads"]:
        _fail("model.hidden", f"must be a multiple of model.heads ({m['heads']})", m["hidden"])
    _choice(m["decoder"], "model.decoder", DECODERS)
    _choice(m["impulse_scale"], "model.impulse_scale", SCALES)
    _choice(m["impulse_form"], "model.impulse_form", FORMS)
    if m["impulse_form"] != "linear" and (m["decoder"] != "impulse" or m["prior"]):
        _fail("model.impulse_form", f"={m['impulse_form']} needs model.decoder=impulse and model.prior=false",
              m["impulse_form"])
    _choice(m["kinematics"], "model.kinematics", KINEMATICS)
    problem = kinematics_problem(m)
    if problem:
        _fail("model.kinematics", problem, m["kinematics"])
    if m["kinematics"] == "events" and (m["impulse_form"] != "linear" or m["impulse_scale"] != "global"):
        _fail("model.impulse_form", "and model.impulse_scale shape the frame decoders' outputs; with "
              "model.kinematics=events the contact response has its own units (model/response.py)", m["impulse_form"])
    if m["impulse_scale"] == "pair" and m["decoder"] in GLOBAL_FRAME_DECODERS:
        _fail("model.impulse_scale", "=pair needs a pair-frame decoder (model.decoder=impulse or equivariant)",
              m["impulse_scale"])
    for key, value in (("model.prior", m["prior"]), ("model.residual", m["residual"]),
                       ("graph.contact_chain", cfg["graph"]["contact_chain"])):
        if not isinstance(value, bool):
            _fail(key, "must be true or false", value)
    if m["decoder"] in GLOBAL_FRAME_DECODERS and cfg["graph"]["features"] == "invariant":
        # invariant node and edge features + a global-frame Δv: a rotated scene gets the same Δv, so
        # the best such model predicts Δv ≈ 0 (issue 11, §1)
        _fail("model.decoder", "=node cannot express a direction with graph.features=invariant (every input is "
              "rotation-invariant); use graph.features=paper or model.decoder=equivariant", m["decoder"])
    if m["prior"] and m["decoder"] != "impulse":
        _fail("model.prior", "needs model.decoder=impulse (the prior is a pair impulse)", m["prior"])
    if not m["residual"] and not m["prior"]:
        _fail("model.residual", "false needs model.prior=true (nothing would be left to predict)", m["residual"])
    for term in (*WEIGHTED_TERMS, "noise"):
        _number(cfg, f"loss.{term}", low=0)
    _number(cfg, "optim.lr", low=0, strict_low=True)
    _number(cfg, "optim.weight_decay", low=0)
    _choice(cfg["optim"]["scheduler"], "optim.scheduler", SCHEDULERS)
    _number(cfg, "optim.min_lr_ratio", low=0, high=1)
    for old, name, low in (("workers", "gen_workers", 1), ("num_workers", "loader_workers", 0)):
        # the old name, where set, is the one read (data.dataset.data_key): check that one
        _number(cfg, f"data.{old if d.get(old) is not None else name}", low=low, integer=True)
    _number(cfg, "eval.rollout_scenes", low=1, integer=True)
    if cfg.get("threads") is not None:
        _number(cfg, "threads", low=1, integer=True)
    t = cfg["trainer"]
    if t.get("max_epochs") is not None and t["max_epochs"] != -1:
        _number(cfg, "trainer.max_epochs", low=1, integer=True)
    if t.get("gradient_clip_val") is not None:
        _number(cfg, "trainer.gradient_clip_val", low=0)
    if "patience" in cfg:  # the old +patience= override: refuse it rather than ignore it
        _fail("patience", "is callbacks.early_stopping.patience now", cfg["patience"])
    if (cfg.get("callbacks") or {}).get("early_stopping"):
        _number(cfg, "callbacks.early_stopping.patience", low=0, integer=True)

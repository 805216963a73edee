"""Start-up checks of a composed run config: a bad value fails at once, naming its key.

Hydra already refuses unknown keys (the config is in struct mode); these checks
cover types and ranges, which YAML cannot express.
"""
from __future__ import annotations

from ..graphs.features import FEATURE_KINDS
from ..model.checkpoint import KINEMATICS, kinematics_problem
from ..model.decoders import DECODERS as _DECODERS, FORMS, SCALES
from ..model.layers import CONVS
from ..model.response import FEATURES as RESPONSE_FEATURES, FORMS as RESPONSE_FORMS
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


# --- what one value may be: each check returns its complaint, or None -----------------------------
def number(low=None, high=None, strict_low=False, integer=False):
    def check(value):
        if isinstance(value, bool) or not isinstance(value, int if integer else (int, float)):
            return "must be " + ("an integer" if integer else "a number")
        if low is not None and (value <= low if strict_low else value < low):
            return f"must be {'>' if strict_low else '>='} {low}"
        if high is not None and value > high:
            return f"must be <= {high}"
        return None
    return check


def integer(low=None, high=None):
    return number(low, high, integer=True)


def choice(options):
    return lambda value: None if value in options else f"must be one of {', '.join(options)}"


def boolean(value):
    return None if isinstance(value, bool) else "must be true or false"


def span(low, high=None, positive=False):
    """[low, high] with bounds ``low <= low <= high <= high`` (lower bound > 0 with ``positive``)."""
    def check(value):
        if not isinstance(value, (list, tuple)) or len(value) != 2 or not all(
                isinstance(v, (int, float)) and not isinstance(v, bool) for v in value):
            return "must be [low, high]"
        if value[0] > value[1] or value[0] < low or (high is not None and value[1] > high):
            return f"must satisfy {low} <= low <= high" + (f" <= {high}" if high is not None else "")
        if positive and value[0] <= 0:
            return "lower bound must be > 0"
        return None
    return check


def counts(value):
    if not isinstance(value, (list, tuple)) or not value or not all(
            isinstance(n, int) and not isinstance(n, bool) and n >= 1 for n in value):
        return "must be a non-empty list of body counts >= 1"
    return None


def box(value):
    if value is None or (isinstance(value, (list, tuple)) and len(value) == 4
                         and value[2] > value[0] and value[3] > value[1]):
        return None
    return "must be null or [xmin, ymin, xmax, ymax] with xmax > xmin, ymax > ymin"


def friction(value):
    """Rough disks' μ: null (smooth), one μ >= 0, or [low, high] with 0 <= low <= high."""
    one = isinstance(value, (int, float)) and not isinstance(value, bool) and value >= 0
    if value is None or one or span(0)(value) is None:
        return None
    return "must be null, a number >= 0 or [low, high] with 0 <= low <= high"


def optional(check):
    return lambda value: None if value is None else check(value)


# --- the schema: every checked key, once ----------------------------------------------------------
SCHEMA = {
    "seed": integer(),
    "data.engine": choice(ENGINES),
    "data.n_train": integer(1), "data.n_val": integer(1), "data.n_test": integer(1),
    "data.n_bodies": counts, "data.test_n_bodies": optional(counts),
    "data.mass": span(0, positive=True), "data.radius": span(0, positive=True), "data.speed": span(0),
    "data.restitution": span(0, 1),
    "data.dt": number(0, strict_low=True), "data.steps": integer(1), "data.substeps": integer(1),
    "data.batch_size": integer(1), "data.quiet_share": number(0, 1),
    "data.box": box, "data.box_share": number(0, 1),
    "data.friction": friction, "data.spin": number(0),  # rough disks (DESIGN §1): μ range, ω std (rad/s)
    "data.gen_workers": integer(1), "data.loader_workers": integer(0),
    "data.workers": optional(integer(1)), "data.num_workers": optional(integer(0)),  # old names, still read
    "graph.kind": choice(GRAPH_KINDS), "graph.features": choice(FEATURES),
    "graph.radius_cutoff": number(0, strict_low=True), "graph.contact_margin": number(0),
    "graph.contact_chain": boolean,
    "model.hidden": integer(1), "model.layers": integer(0), "model.heads": integer(1),
    "model.attention": boolean, "model.decoder": choice(DECODERS),
    "model.conv": choice(CONVS), "model.response": choice(RESPONSE_FORMS), "model.response_friction": boolean,
    "model.stick_zone": number(0, 0.5), "model.response_features": choice(RESPONSE_FEATURES),
    "model.slip_floor": number(-1, 0),
    "model.impulse_scale": choice(SCALES), "model.impulse_form": choice(FORMS),
    "model.kinematics": choice(KINEMATICS), "model.prior": boolean, "model.correction": boolean,
    **{f"loss.{term}": number(0) for term in (*WEIGHTED_TERMS, "noise", "response_noise")}, "loss.augment": boolean,
    "loss.response_noise_band": optional(number(0)),
    "optim.lr": number(0, strict_low=True), "optim.weight_decay": number(0),
    "optim.response_lr_scale": number(0, strict_low=True),
    "optim.scheduler": choice(SCHEDULERS), "optim.min_lr_ratio": number(0, 1),
    "eval.rollout_scenes": integer(1),
    "threads": optional(integer(1)),
    "trainer.gradient_clip_val": optional(number(0)),
}


def _model_rules(cfg: dict):
    """(key, complaint, value) for each way the model's keys can contradict each other."""
    m, features = cfg["model"], cfg["graph"]["features"]
    frame_shape = m["impulse_form"] != "linear" or m["impulse_scale"] != "global"
    yield ("model.hidden", f"must be a multiple of model.heads ({m['heads']})", m["hidden"]) if (
        m["attention"] and m["hidden"] % m["heads"]) else None
    yield ("model.impulse_form", f"={m['impulse_form']} needs model.decoder=impulse and model.prior=false",
           m["impulse_form"]) if m["impulse_form"] != "linear" and (m["decoder"] != "impulse" or m["prior"]) else None
    problem = kinematics_problem(m)
    yield ("model.kinematics", problem, m["kinematics"]) if problem else None
    yield ("model.impulse_form", "and model.impulse_scale shape the frame decoders' outputs; with "
           "model.kinematics=events the contact response has its own units (model/response.py)",
           m["impulse_form"]) if m["kinematics"] == "events" and frame_shape else None
    yield ("model.impulse_scale", "=pair needs a pair-frame decoder (model.decoder=impulse or equivariant)",
           m["impulse_scale"]) if m["impulse_scale"] == "pair" and m["decoder"] in GLOBAL_FRAME_DECODERS else None
    # invariant node and edge features + a global-frame Δv: a rotated scene gets the same Δv, so the
    # best such model predicts Δv ≈ 0
    yield ("model.decoder", "=node cannot express a direction with graph.features=invariant (every input is "
           "rotation-invariant); use graph.features=paper or model.decoder=equivariant",
           m["decoder"]) if m["decoder"] in GLOBAL_FRAME_DECODERS and features == "invariant" else None
    yield ("model.prior", "needs model.decoder=impulse (the prior is a pair impulse)",
           m["prior"]) if m["prior"] and m["decoder"] != "impulse" else None
    yield ("model.correction", "false needs model.prior=true (nothing would be left to predict)",
           m["correction"]) if not m["correction"] and not m["prior"] else None


def _run_rules(cfg: dict):
    """(key, complaint, value) for the keys whose bounds depend on another key, or on their presence."""
    d, t = cfg["data"], cfg["trainer"]
    yield ("data.unroll", integer(1, d["steps"])(d["unroll"]), d["unroll"])
    if t.get("max_epochs") is not None and t["max_epochs"] != -1:
        yield ("trainer.max_epochs", integer(1)(t["max_epochs"]), t["max_epochs"])
    if "patience" in cfg:  # the old +patience= override: refuse it rather than ignore it
        yield ("patience", "is callbacks.early_stopping.patience now", cfg["patience"])
    if (cfg.get("callbacks") or {}).get("early_stopping"):
        patience = cfg["callbacks"]["early_stopping"]["patience"]
        yield ("callbacks.early_stopping.patience", integer(0)(patience), patience)


def _value(cfg: dict, key: str):
    node = cfg
    for part in key.split("."):
        node = (node or {}).get(part) if isinstance(node, dict) else None
    return node


def validate_config(cfg: dict) -> None:
    """Raise ValueError naming the first bad key of a plain (resolved) run config: :data:`SCHEMA`
    value by value, then the rules between keys."""
    for key, check in SCHEMA.items():
        complaint = check(_value(cfg, key))
        if complaint:
            _fail(key, complaint, _value(cfg, key))
    for rule in (*_run_rules(cfg), *_model_rules(cfg)):
        if rule and rule[1]:
            _fail(*rule)

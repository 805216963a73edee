"""``python -m pignn.train +experiment=identify``: the learned identifier's training run.

The LightningModule has one ``_step`` for every stage: per-body state (Δp, Δv at frame H), log m
centred in each true group (only ratios within a group are identifiable), the scene's e, and the
log-variance heads (a Gaussian NLL on the detached errors, so the variances never pull the means).
Training turns each scene by a random angle (the physics has no preferred direction).

``identify.first_passes`` names an identify checkpoint whose passes run first, frozen: the run then
trains one more pass on their estimates (``learned.py``), and its checkpoint holds them all.
"""
from __future__ import annotations

import math
import time
from pathlib import Path

import lightning as L
import torch
from torch.nn.functional import huber_loss
from torch_geometric.loader import DataLoader
from torch_geometric.utils import scatter

from ..physics.symmetry import random_turns
from ..reports.report import write_metrics_json
from .dataset import cached_split
from .features import EDGE_SCALAR, EDGE_VEC, NODE_SCALAR, NODE_VEC
from .fit import E_BOUNDS
from .learned import CHECKPOINT_KIND, SCHEMA_VERSION, load_identifier, network_inputs
from .network import POS_SCALE, VEL_SCALE, IdentifyNet
from .observation import H_RANGE
from .score import MASS_RATIO_TOL

UNITS = ("velocity_unit", "mass_unit", "restitution_unit")  # identify.loss keys: each error the loss counts as 1
TERMS = ("state", "mass", "restitution", "variance")


class IdentifyModule(L.LightningModule):
    """The network and its loss; ``cfg`` is the run's ``identify`` section (plain containers)."""

    def __init__(self, cfg: dict, frozen=()):
        super().__init__()
        cfg = {**cfg, "kind": CHECKPOINT_KIND, "node_dim": 2 * NODE_VEC + NODE_SCALAR,
               "edge_dim": 2 * EDGE_VEC + EDGE_SCALAR,
               "frozen_shapes": [[net.hidden, net.layers] for net in frozen]}
        self.save_hyperparameters({"cfg": cfg})
        self.cfg = cfg
        self.frozen = torch.nn.ModuleList(frozen).requires_grad_(False)  # in the checkpoint; never trained here
        self.net = IdentifyNet(cfg["node_dim"], cfg["edge_dim"], cfg["hidden"], cfg["layers"])
        self.test_metrics: dict = {}

    def on_save_checkpoint(self, checkpoint: dict) -> None:
        checkpoint["pignn"] = {"schema": SCHEMA_VERSION, "kind": "identify"}  # model/checkpoint.py's schema entry

    def _step(self, batch, stage: str) -> torch.Tensor:
        rotation = random_turns(batch.num_graphs, device=self.device) if stage == "train" else None
        x, edge_attr = network_inputs(batch, rotation)
        out = self.net(x, batch.edge_index, edge_attr, batch.batch, batch.num_graphs)
        terms, errors = _loss_terms(out, batch, rotation, *(self.cfg["loss"][unit] for unit in UNITS))
        weights = self.cfg["loss"]
        total = sum(weights[name] * terms[name] for name in TERMS)
        for name, value in {**terms, "total": total}.items():
            self.log(f"{stage}/loss_{name}", value, batch_size=batch.num_graphs, on_epoch=True,
                     on_step=False, prog_bar=name == "total")
        if stage != "train":
            self.log(f"{stage}/e_error", errors["e"].abs().mean(), batch_size=batch.num_graphs)
            self.log(f"{stage}/mass_within_5pct", (errors["mass"].abs() <= math.log(MASS_RATIO_TOL)).float().mean(),
                     batch_size=batch.num_graphs)
            self.log(f"{stage}/pos_error_mm", 1e3 * errors["pos"].mean(), batch_size=batch.num_graphs)
        return total

    def training_step(self, batch, _):
        return self._step(batch, "train")

    def validation_step(self, batch, _):
        self._step(batch, "val")

    def test_step(self, batch, _):
        self._step(batch, "test")

    def on_test_epoch_end(self):
        self.test_metrics = {k.removeprefix("test/"): float(v) for k, v in self.trainer.callback_metrics.items()
                             if k.startswith("test/")}

    def configure_optimizers(self):
        opt = torch.optim.AdamW(self.net.parameters(), lr=self.cfg["lr"], weight_decay=self.cfg["weight_decay"])
        steps = self.trainer.estimated_stepping_batches
        sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, T_max=max(int(steps), 1),
                                                           eta_min=self.cfg["lr"] * self.cfg["min_lr_ratio"])
        return {"optimizer": opt, "lr_scheduler": {"scheduler": sched, "interval": "step"}}


def _loss_terms(out: dict, batch, rotation, velocity_unit: float, mass_unit: float, restitution_unit: float
                ) -> tuple[dict, dict]:
    """The loss terms (Huber on errors in their units: POS_SCALE, ``velocity_unit`` (m/s), ``mass_unit``
    (in log m) and ``restitution_unit``) and the raw errors (for the logged metrics)."""
    target = batch.y_state.view(-1, 2, 2)
    if rotation is not None:
        target = torch.einsum("nij,ncj->nci", rotation[batch.batch], target)
    state_err = out["state"].view(-1, 2, 2) - target
    group = torch.unique(batch.batch * (batch.num_nodes + 1) + batch.group, return_inverse=True)[1]
    log_m = batch.base_log_m + out["log_m"]
    centred = log_m - scatter(log_m, group, 0, reduce="mean")[group]
    ident = batch.identified
    mass_err = (centred - batch.y_log_m)[ident]
    e_err = batch.base_e + out["e"] - batch.y_e
    zero = torch.zeros((), device=log_m.device)
    variance = _nll(mass_err.detach(), out["log_m_var"][ident]) + _nll(e_err.detach(), out["e_var"])
    in_units = state_err * state_err.new_tensor([1.0, VEL_SCALE / velocity_unit])[:, None]
    terms = {"state": huber_loss(in_units, torch.zeros_like(in_units)),
             "mass": huber_loss(mass_err / mass_unit, torch.zeros_like(mass_err)) if ident.any() else zero,
             "restitution": huber_loss(e_err / restitution_unit, torch.zeros_like(e_err)),
             "variance": variance}
    pos_err = state_err[:, 0].norm(dim=-1) * POS_SCALE  # m
    return terms, {"e": e_err.detach(), "mass": mass_err.detach(), "pos": pos_err.detach()}


def _nll(err: torch.Tensor, log_var: torch.Tensor) -> torch.Tensor:
    if not len(err):
        return torch.zeros((), device=log_var.device)
    return 0.5 * (err**2 * torch.exp(-log_var) + log_var).mean()


class IdentifyData(L.LightningDataModule):
    """The cached training and validation windows (``dataset.cached_split``); the test split is val."""

    def __init__(self, cfg: dict, root, passes=()):
        super().__init__()
        self.cfg, self.root, self.passes = cfg, root, passes

    def setup(self, stage=None):
        self.train_set = cached_split(self.cfg, "train", self.cfg["n_train"], self.root, self.passes)
        self.val_set = cached_split(self.cfg, "val", self.cfg["n_val"], self.root, self.passes)

    def train_dataloader(self):
        return DataLoader(self.train_set, batch_size=self.cfg["batch_size"], shuffle=True)

    def val_dataloader(self):
        return DataLoader(self.val_set, batch_size=self.cfg["batch_size"])

    def test_dataloader(self):
        return self.val_dataloader()


def validate_identify(icfg: dict) -> None:
    """Start-up checks of the ``identify`` section: a bad value fails at once, naming its key."""
    def fail(key, message):
        raise ValueError(f"config: identify.{key} {message}, got {icfg[key]!r}")

    for key in ("n_train", "n_val", "batch_size", "hidden", "layers", "workers"):
        if isinstance(icfg[key], bool) or not isinstance(icfg[key], int) or icfg[key] < 1:
            fail(key, "must be a positive integer")
    lo, hi = H_RANGE
    for key, low, high in (("window", lo, hi), ("noise", 0.0, None), ("restitution", E_BOUNDS[0], E_BOUNDS[1])):
        pair = icfg[key]
        if (not isinstance(pair, (list, tuple)) or len(pair) != 2 or pair[0] > pair[1] or pair[0] < low
                or (high is not None and pair[1] > high)):
            fail(key, f"must be [low, high] within [{low}, {high if high is not None else 'inf'}]")
    for unit in UNITS:
        if not icfg["loss"][unit] > 0:
            raise ValueError(f"config: identify.loss.{unit} must be > 0, got {icfg['loss'][unit]!r}")
    before, given = icfg.get("passes_before", 0), icfg.get("first_passes")
    if before and given is None:
        fail("first_passes", f"must name the identify checkpoint of the {before} pass(es) this pass follows")
    if given is not None and (not Path(given).is_file() or len(load_identifier(given)) != before):
        fail("first_passes", f"must be an identify checkpoint of identify.passes_before={before} pass(es)")
    if not icfg["n_bodies"] or any(not isinstance(n, int) or n < 2 for n in icfg["n_bodies"]):
        fail("n_bodies", "must be a non-empty list of body counts >= 2 (every disk must collide)")
    for key in ("zero_noise_share", "noise_known_share"):
        if not 0 <= icfg[key] <= 1:
            fail(key, "must lie in [0, 1]")


def train_identify(cfg: dict, run_dir: Path) -> dict:
    """Fit, test on the validation windows, write metrics.json and the checkpoints; returns the metrics."""
    from pignn.training.run import built_from_specs, route_lightning_logs

    validate_identify(cfg["identify"])
    route_lightning_logs()
    run_dir = Path(run_dir)
    if cfg.get("threads"):
        torch.set_num_threads(int(cfg["threads"]))
    L.seed_everything(cfg["seed"], workers=True)
    icfg = cfg["identify"]
    frozen = load_identifier(icfg["first_passes"]) if icfg.get("first_passes") is not None else ()
    t0 = time.perf_counter()
    data = IdentifyData(icfg, cfg["data"]["root"], frozen)
    data.setup()
    data_seconds = time.perf_counter() - t0
    module = IdentifyModule(icfg, list(frozen))
    trainer = L.Trainer(**cfg["trainer"], default_root_dir=str(run_dir),
                        logger=built_from_specs(cfg.get("logger"), save_dir=str(run_dir)) or False,
                        callbacks=built_from_specs(cfg.get("callbacks"), dirpath=str(run_dir / "checkpoints")))
    t1 = time.perf_counter()
    trainer.fit(module, datamodule=data, ckpt_path=cfg.get("ckpt_path"))
    fit_seconds = time.perf_counter() - t1
    best = trainer.checkpoint_callback.best_model_path if trainer.checkpoint_callback else None
    trainer.test(module, datamodule=data, ckpt_path=best or None, verbose=False)
    metrics = {**module.test_metrics, "fit_seconds": round(fit_seconds, 1), "data_seconds": round(data_seconds, 1),
               "epochs": trainer.current_epoch, "parameters": sum(p.numel() for p in module.net.parameters()),
               "passes": len(frozen) + 1}
    write_metrics_json(run_dir, metrics)
    return metrics

"""The LightningModule: one ``_step`` for train/val/test, rollout metrics each validation epoch."""
from __future__ import annotations

import copy
import logging
import math

import lightning as L
import torch
from hydra.utils import instantiate
from torch_geometric.data import Batch

from ..data.datamodule import epoch_seed
from ..data.dataset import rough_scenes
from ..model.checkpoint import load_weights, schema_entry, simulator_from_config
from ..model.response import BOUND_BAND
from ..model.simulator import State
from ..physics.contact_kernel import kinetic_energy, momentum_scale, rotational_energy
from ..physics.symmetry import random_turns, turned
from . import losses

log = logging.getLogger(__name__)


def state_of(batch, frame: int = 0, turns_disks: bool = False) -> State:
    """The State of a PyG batch of windows or rollouts at ``frame``; rough (spin and friction) when the
    data holds spins, or with ω = 0 and μ = 0 for a model that turns disks (``turns_disks``)."""
    box = batch.box if torch.isfinite(batch.box).any() else None
    spin, friction = true_spin(batch, frame, turns_disks), None
    if spin is not None:
        friction = batch.friction if "friction" in batch else torch.zeros_like(spin)
    return State(pos=batch.pos[:, frame], vel=batch.vel[:, frame], mass=batch.mass, radius=batch.radius,
                 restitution=batch.restitution, batch=batch.batch, box=box, spin=spin, friction=friction)


def true_spin(batch, frame: int, turns_disks: bool):
    """ω (N,) of the data at ``frame``: its spins, zeros for smooth data a disk-turning model reads, else None."""
    if "spin" in batch:
        return batch.spin[:, frame]
    return batch.pos.new_zeros(len(batch.pos)) if turns_disks else None


class PIGNNModule(L.LightningModule):
    """``cfg`` is the whole run config as plain containers (DESIGN §10: no DictConfig in checkpoints)."""

    def __init__(self, cfg: dict, init_from=None, normaliser_states=None):
        """``init_from``: a checkpoint whose weights and feature statistics the simulator starts from
        (fine-tuning); else ``normaliser_states`` (a list of State) fit the statistics; else they stay
        to be restored (a resumed run, a loaded checkpoint)."""
        super().__init__()
        self.save_hyperparameters({"cfg": cfg})
        self.cfg = cfg
        self.sim = simulator_from_config(cfg)
        if init_from:
            load_weights(self.sim, init_from)
            log.info("weights from %s (fresh optimiser and schedule)", init_from)
        elif normaliser_states is not None:
            self.sim.fit_normaliser(normaliser_states)
        self.weights = {"pred": 1.0, **{term: cfg["loss"][term] for term in losses.WEIGHTED_TERMS}}
        self.noise = float(cfg["loss"]["noise"])
        self.augment = bool(cfg["loss"].get("augment", False))  # runs from before the key: off
        if hasattr(self.sim.decoder, "output_noise"):  # the bounded response's training noise (model/response.py)
            self.sim.decoder.output_noise = float(cfg["loss"].get("response_noise", 0.0))
            band = cfg["loss"].get("response_noise_band", BOUND_BAND)
            self.sim.decoder.noise_band = None if band is None else float(band)
        if self.weights["contact"] > 0 and not hasattr(self.sim.decoder, "on_contact"):
            raise ValueError("config: loss.contact needs model.kinematics=events (a response that answers each contact)")
        self._noise_gen = torch.Generator().manual_seed(int(cfg["seed"]))  # reseeded every epoch
        self.test_metrics: dict = {}
        self.history: dict = {}

    # --- the shared step ------------------------------------------------------------
    def _step(self, batch, stage: str):
        if stage == "train" and self.augment:
            batch = self._turned(batch)
        rough = self.sim.turns_disks
        state = state_of(batch, 0, rough)
        if stage == "train" and self.noise > 0:
            noise = torch.randn(state.pos.shape, generator=self._noise_gen, dtype=state.pos.dtype)
            state.pos = state.pos + self.noise * noise.to(state.pos.device)
        e_scale = kinetic_energy(state.vel, state.mass, state.batch, batch.num_graphs)
        if state.spin is not None:
            e_scale = e_scale + rotational_energy(state.spin, state.mass, state.radius, state.batch, batch.num_graphs)
        e_scale = e_scale.clamp_min(1e-12)
        p_scale = momentum_scale(state.vel, state.mass, state.batch, batch.num_graphs).clamp_min(1e-12)
        totals = dict.fromkeys(losses.TERMS, 0.0)
        frames = batch.pos.shape[1] - 1
        contacts = []  # loss.contact: each answer's distance from the exact engine's, this frame
        scored = self.weights["contact"] > 0
        if scored:
            self.sim.decoder.on_contact = lambda c, impulse: contacts.append(losses.contact_errors(c, impulse))
        try:
            for k in range(1, frames + 1):
                out = self.sim(state)
                totals["contact"] = totals["contact"] + (torch.cat(contacts).mean() if contacts else 0.0) / frames
                contacts.clear()
                state = self._scored_frame(batch, k, out, state, totals, e_scale, p_scale, frames, rough)
        finally:
            if scored:
                self.sim.decoder.on_contact = None
        loss = sum(self.weights[name] * value for name, value in totals.items())
        if stage == "train":
            self._check_finite(totals)
        for name, value in totals.items():
            value = torch.as_tensor(value, dtype=torch.float64)
            self.log(f"{stage}/loss_{name}", value.float(), batch_size=batch.num_graphs,
                     on_step=stage == "train", on_epoch=True, sync_dist=True)
        self.log(f"{stage}/loss", loss.float(), batch_size=batch.num_graphs, prog_bar=True,
                 on_step=stage == "train", on_epoch=True, sync_dist=True)
        return loss.float()

    def _scored_frame(self, batch, k: int, out, state, totals: dict, e_scale, p_scale, frames: int, rough: bool):
        """Add frame k's loss terms (of the prediction ``out`` from ``state``) to ``totals``; the next state."""
        spins = None if state.spin is None else (out.spin, true_spin(batch, k, rough))
        terms = losses.step_terms(out.pos_raw, out.vel, batch.pos[:, k], batch.vel[:, k], state.mass,
                                  state.radius, state.batch, batch.num_graphs, out.edge_index,
                                  state.box, e_scale, p_scale, spins)
        for name, value in terms.items():
            totals[name] = totals[name] + value / frames
        return State(pos=out.pos, vel=out.vel, mass=state.mass, radius=state.radius,
                     restitution=state.restitution, batch=state.batch, box=state.box,
                     spin=out.spin, friction=state.friction)

    def _turned(self, batch):
        """A copy of the batch with each free-space window turned about the origin, half of them
        mirrored: another trajectory of the same laws (a window in a box keeps its walls' axes)."""
        turn = random_turns(batch.num_graphs, self._noise_gen, device=batch.pos.device, dtype=batch.pos.dtype)
        free = ~torch.isfinite(batch.box).all(1)
        turn[~free] = torch.eye(2, dtype=turn.dtype, device=turn.device)
        batch = copy.copy(batch)
        batch.pos = turned(batch.pos, turn, batch.batch)
        batch.vel = turned(batch.vel, turn, batch.batch)
        return batch

    def _check_finite(self, terms: dict) -> None:
        """One host sync for all loss terms; the term is looked up only once one is not finite."""
        values = torch.stack([torch.as_tensor(v, dtype=torch.float64, device=self.device) for v in terms.values()])
        if not bool(torch.isfinite(values).all()):
            name, value = next((n, v) for n, v in zip(terms, values.tolist()) if not math.isfinite(v))
            raise FloatingPointError(f"step {self.global_step}: loss term '{name}' is {value}; "
                                     "lower optim.lr or check the data")

    def training_step(self, batch, batch_idx):
        return self._step(batch, "train")

    def validation_step(self, batch, batch_idx):
        return self._step(batch, "val")

    def test_step(self, batch, batch_idx):
        return self._step(batch, "test")

    def on_save_checkpoint(self, checkpoint: dict) -> None:
        checkpoint["pignn"] = schema_entry(self.cfg)  # the schema version and kind (model/checkpoint.py)

    def on_train_start(self):
        # after a checkpoint is restored, before any epoch hook (LearningRateMonitor logs the
        # re-planned lr, not the one saved by a run with another trainer.max_epochs)
        self._plan_lr()

    def on_train_epoch_start(self):
        """Everything random or scheduled in an epoch is a function of (seed, epoch) and the
        config, not of the run's history: a run resumed with ckpt_path= (also with a larger
        trainer.max_epochs) trains exactly as an uninterrupted one."""
        self._noise_gen = torch.Generator().manual_seed(epoch_seed(self.cfg["seed"], self.current_epoch))
        self._plan_lr()

    def _plan_lr(self):
        """Cosine lr in closed form at the current epoch, for the configured max_epochs. A restored
        CosineAnnealingLR keeps the T_max and lr of the run that wrote the checkpoint."""
        sched = self.lr_schedulers()
        if isinstance(sched, torch.optim.lr_scheduler.CosineAnnealingLR):
            sched.T_max = max(1, int(self.cfg["trainer"].get("max_epochs") or 1))
            cosine = (1 + math.cos(math.pi * min(self.current_epoch, sched.T_max) / sched.T_max)) / 2
            for group, base in zip(sched.optimizer.param_groups, sched.base_lrs):
                group["lr"] = sched.eta_min + (base - sched.eta_min) * cosine

    def configure_gradient_clipping(self, optimizer, gradient_clip_val=None, gradient_clip_algorithm=None):
        """Clip to ``trainer.gradient_clip_val`` by the total norm and stop on a non-finite gradient, both
        from one fused norm: one host sync a step instead of one per parameter. Under a loss scaler
        (16-bit mixed precision) an inf gradient is the scaler's signal to skip the step: no stop there."""
        if gradient_clip_algorithm == "value":  # Lightning clips by value; the norm below only checks
            super().configure_gradient_clipping(optimizer, gradient_clip_val, gradient_clip_algorithm)
            gradient_clip_val = None
        scaled = getattr(self.trainer.precision_plugin, "scaler", None) is not None
        params = [p for group in optimizer.param_groups for p in group["params"] if p.grad is not None]
        try:
            torch.nn.utils.clip_grad_norm_(params, gradient_clip_val or math.inf, error_if_nonfinite=not scaled)
        except RuntimeError:
            name = next((n for n, p in self.named_parameters()
                         if p.grad is not None and not torch.isfinite(p.grad).all()), None)
            if name is None:
                raise
            raise FloatingPointError(f"step {self.global_step}: gradient of '{name}' is not finite") from None

    def on_train_epoch_end(self):
        for key, value in self.trainer.callback_metrics.items():
            if key.startswith(("train/loss", "val/loss")) and not key.endswith("_step"):
                name = key.removesuffix("_epoch")
                self.history.setdefault(name, []).append((self.current_epoch, float(value)))

    # --- rollout metrics (DESIGN §6) ---------------------------------------------------
    def rollout_metrics(self, scenes: list, chunk: int = 256) -> dict:
        from ..metrics.scores import RolloutMetrics

        # Every DDP rank rolls out the same scenes: keep torchmetrics from gathering the copies
        # (which would double n_scenes); the result is then identical on every rank.
        metric = RolloutMetrics(sync_on_compute=False)
        for lo in range(0, len(scenes), chunk):
            batch = Batch.from_data_list(scenes[lo:lo + chunk]).to(self.device)
            frames = self.sim.rollout_frames(state_of(batch, 0, self.sim.turns_disks), batch.pos.shape[1] - 1)
            box = batch.box if torch.isfinite(batch.box).any() else None
            spins = {}
            if "spin" in batch:  # rough data: the spins are scored on its rough scenes
                spins = {"true_spin": batch.spin.transpose(0, 1), "pred_spin": frames.spin,
                         "rough": rough_scenes(batch)}
            metric.update(frames.pos, frames.vel, batch.pos.transpose(0, 1), batch.vel.transpose(0, 1), batch.mass,
                          batch.radius, batch.batch, box, batch.restitution[batch.ptr[:-1]], **spins)
        return {k: float(v) for k, v in metric.compute().items()}

    def on_validation_epoch_end(self):
        # Under DDP every rank rolls out the same scenes with the same (synchronised) weights, so
        # the numbers agree on all ranks and ModelCheckpoint/EarlyStopping see val/accuracy everywhere;
        # sync_dist=True then averages identical values (a no-op, but it keeps every rank in step).
        if self.trainer.sanity_checking:
            return
        dm = self.trainer.datamodule
        scenes = dm.scenes("val", int(self.cfg["eval"]["rollout_scenes"]))
        metrics = self.rollout_metrics(scenes)
        for key in ("accuracy", "accuracy@0.1", "accuracy@0.25", "compliance", "energy_error", "momentum_error",
                    "penetration_max", "energy_rate", "momentum_rate", "valid_time", "spin_accuracy"):
            if key in metrics:
                value = metrics[key]
                if not math.isfinite(value):  # a NaN must never become the "best" checkpoint
                    log.warning("val/%s is %s; logged as -1", key, value)
                    value = -1.0
                self.log(f"val/{key}", value, batch_size=len(scenes), prog_bar=key == "accuracy", sync_dist=True)
        self._log_figure(scenes[int(self.cfg["eval"]["figure_scene"]) % len(scenes)])

    def _log_figure(self, data):
        if self.trainer.global_rank != 0:  # only rank 0 writes TensorBoard; skip the extra rollout
            return
        experiment = getattr(self.logger, "experiment", None)
        if experiment is None or not hasattr(experiment, "add_figure"):
            return
        from ..data.dataset import data_to_scene
        from ..metrics.figures import trajectory_figure

        scene = data_to_scene(data, self.sim.dt)
        batch = Batch.from_data_list([data]).to(self.device)
        pos, vel, _ = self.sim.rollout(state_of(batch, 0, self.sim.turns_disks), batch.pos.shape[1] - 1)
        from ..physics.scene import Trajectory

        truth = Trajectory(data.pos.transpose(0, 1).numpy(), data.vel.transpose(0, 1).numpy(), scene.dt)
        pred = Trajectory(pos.cpu().numpy(), vel.cpu().numpy(), scene.dt)
        experiment.add_figure("val/trajectories", trajectory_figure(scene, truth, pred), self.current_epoch)

    def on_test_epoch_end(self):
        # All test scenes on every rank (see on_validation_epoch_end): the same dict everywhere.
        self.test_metrics = self.rollout_metrics(self.trainer.datamodule.scenes("test"))
        for key, value in self.test_metrics.items():
            if math.isfinite(value):
                self.log(f"test/{key}", value, batch_size=max(1, int(self.test_metrics.get("n_scenes", 1))),
                         sync_dist=True)

    # --- optimisation -----------------------------------------------------------------
    def _parameter_groups(self, o: dict):
        """Every parameter at ``optim.lr``; with ``optim.response_lr_scale`` ≠ 1, the decoder's (the contact
        response's) in a second group at that many times the lr (its cosine schedule scaled alike)."""
        scale = float(o.get("response_lr_scale", 1.0))
        if scale == 1.0:
            return self.parameters()
        response = [p for name, p in self.named_parameters() if name.startswith("sim.decoder.")]
        chosen = {id(p) for p in response}
        rest = [p for p in self.parameters() if id(p) not in chosen]
        return [{"params": rest}, {"params": response, "lr": o["lr"] * scale}]

    def configure_optimizers(self):
        o = self.cfg["optim"]
        # a checkpoint's config from before the optimiser spec has none: AdamW, as it was then
        spec = o.get("optimizer") or {"_target_": "torch.optim.AdamW", "_partial_": True,
                                       "lr": o["lr"], "weight_decay": o["weight_decay"]}
        opt = instantiate(spec)(self._parameter_groups(o))
        if o["scheduler"] == "none":
            return opt
        epochs = max(1, int(self.cfg["trainer"].get("max_epochs") or 1))
        sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, T_max=epochs, eta_min=o["lr"] * o["min_lr_ratio"])
        return {"optimizer": opt, "lr_scheduler": {"scheduler": sched, "interval": "epoch"}}

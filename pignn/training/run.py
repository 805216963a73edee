"""One training run, start to end: data, fit, test, metrics.json (and the report it is handed)."""
from __future__ import annotations

import json
import logging
import os
import time
from pathlib import Path
from typing import Callable

import lightning as L
import torch
from hydra.utils import instantiate
from torch_geometric.loader import DataLoader

from ..data.datamodule import RolloutDataModule
from ..data.dataset import dataset_summary
from ..reports.report import write_metrics_json
from .config import validate_config
from .module import PIGNNModule, state_of

log = logging.getLogger(__name__)
NORMALISER_BATCHES = 20  # training batches used for the feature statistics
HPARAM_METRICS = ("accuracy", "compliance", "energy_rate", "momentum_rate", "energy_error")  # TensorBoard's HParams tab


def route_lightning_logs() -> None:
    """Under Hydra, Lightning's own console handlers print each line twice and skip the run's
    log file: drop them and let the records propagate to Hydra's handlers."""
    for name in ("lightning", "lightning.pytorch", "lightning.fabric", "pytorch_lightning"):
        logger = logging.getLogger(name)
        logger.handlers.clear()
        logger.propagate = True


def normaliser_states(dm: RolloutDataModule) -> list:
    """The first training batches' states, from which a new model fits its feature statistics."""
    # its own generator: iterating a DataLoader draws a seed from the global one, which the model's
    # weights are drawn from next, so a run's weights do not depend on when this is called
    loader = DataLoader(dm.windows("train"), batch_size=int(dm.cfg["batch_size"]), shuffle=False,
                        generator=torch.Generator())
    return [state_of(b, 0) for _, b in zip(range(NORMALISER_BATCHES), loader)]


def train(cfg: dict, run_dir: Path, report: Callable | None = None) -> dict:
    """Fit, test and write metrics.json; returns the test metrics (DESIGN §6 names).

    ``report(run_dir, cfg, metrics, datamodule, module, best_ckpt, data_summary)`` then writes the
    run's report.md, on rank 0 only (``pignn.train`` passes ``pignn.reports.run_report.training_report``)."""
    validate_config(cfg)
    strategy = str(cfg["trainer"].get("strategy", "auto"))
    if any(word in strategy for word in ("spawn", "fork", "notebook")):
        # fit/test would run in child processes: the test metrics, epoch count and best checkpoint
        # would not come back to this one, and metrics.json would be wrong (docs/scale_out.md)
        raise ValueError(f"config: trainer.strategy={strategy} is not supported; use trainer.strategy=ddp")
    route_lightning_logs()
    run_dir = Path(run_dir)
    if cfg.get("threads"):
        torch.set_num_threads(int(cfg["threads"]))
    ckpt_dir = run_dir / "checkpoints"
    resume = cfg.get("ckpt_path")
    if resume is None and (ckpt_dir / "last.ckpt").exists():
        raise ValueError(f"{ckpt_dir / 'last.ckpt'} exists: resume with ckpt_path={ckpt_dir / 'last.ckpt'} "
                         "or choose another hydra.run.dir")
    if resume is not None and not Path(resume).is_file():
        raise ValueError(f"config: ckpt_path names no file: {resume}")
    if cfg.get("init_from") and resume is None and not Path(cfg["init_from"]).is_file():
        raise ValueError(f"config: init_from names no file: {cfg['init_from']}")
    L.seed_everything(cfg["seed"], workers=True)
    t0 = time.perf_counter()
    dm = RolloutDataModule(cfg["data"], margin=cfg["graph"]["contact_margin"], seed=cfg["seed"])
    dm.prepare_data()
    dm.setup()
    # everything the run needs of the data, in one visit: windows, the summary, the normaliser's batches
    train_windows, data_summary = len(dm.windows("train")), dataset_summary(dm.folder)
    # a resumed run takes its weights and statistics from ckpt_path (a resumed fine-tune too);
    # a fine-tune from init_from's; a new run fits its statistics
    init_from = None if resume is not None else cfg.get("init_from")
    states = normaliser_states(dm) if resume is None and not init_from else None
    data_seconds = time.perf_counter() - t0
    module = PIGNNModule(cfg, init_from=init_from, normaliser_states=states)
    trainer = L.Trainer(**cfg["trainer"], default_root_dir=str(run_dir),
                        logger=built_from_specs(cfg.get("logger"), save_dir=str(run_dir)) or False,
                        callbacks=built_from_specs(cfg.get("callbacks"), dirpath=str(ckpt_dir)))
    _refuse_ddp_in_multirun(trainer)
    t1 = time.perf_counter()
    trainer.fit(module, datamodule=dm, ckpt_path=resume)
    fit_seconds = time.perf_counter() - t1
    checkpoint = trainer.checkpoint_callback
    best = (checkpoint.best_model_path if checkpoint is not None else None) or None
    # Rank 0 decides, so every DDP rank tests the same weights (the run folder must be shared).
    use_best = trainer.strategy.broadcast(bool(best and os.path.exists(best)))
    trainer.test(module, datamodule=dm, ckpt_path=best if use_best else None, verbose=False)
    metrics = dict(module.test_metrics)
    windows = train_windows * trainer.current_epoch
    metrics.update({"fit_seconds": round(fit_seconds, 1), "data_seconds": round(data_seconds, 1),
                    "epochs": trainer.current_epoch,
                    "train_windows_per_s": round(windows / max(fit_seconds, 1e-9), 1),
                    "parameters": sum(p.numel() for p in module.sim.parameters())})
    if trainer.is_global_zero:  # under DDP only rank 0 writes metrics.json and report.md
        _write_outputs(run_dir, cfg, metrics, dm, module, trainer.logger, best, report, data_summary)
    return metrics


def built_from_specs(specs: dict | None, **paths) -> list:
    """The objects a config group describes (``callbacks``, ``logger``: name -> ``_target_`` spec), built
    with hydra.utils.instantiate; a null entry is left out, and a path key left null (``dirpath``,
    ``save_dir``) is filled with the run's own folder from ``paths``."""
    built = []
    for spec in (specs or {}).values():
        if spec is None:
            continue
        filled = {key: value for key, value in paths.items() if key in spec and spec[key] is None}
        built.append(instantiate(spec, **filled))
    return built


def _refuse_ddp_in_multirun(trainer) -> None:
    """DESIGN §10: under ``-m``, Lightning's ddp launcher re-runs the command line in each extra rank,
    so every rank re-launches the whole sweep. Fine when Slurm/torchrun start the ranks themselves."""
    env = getattr(trainer.strategy, "cluster_environment", None)
    if trainer.num_devices * trainer.num_nodes <= 1 or env is None or env.creates_processes_externally:
        return
    from hydra.core.hydra_config import HydraConfig
    from hydra.types import RunMode

    if HydraConfig.initialized() and HydraConfig.get().mode == RunMode.MULTIRUN:
        raise ValueError("config: a multirun (-m) sweep cannot start DDP ranks in-process (each rank would "
                         "re-launch the sweep): use trainer.devices=1 per job, or hydra/launcher=slurm_gpu "
                         "with tasks_per_node = trainer.devices (docs/scale_out.md)")


def _write_outputs(run_dir, cfg, metrics, dm, module, logger, best, report, data_summary):
    write_metrics_json(run_dir, metrics)
    try:
        if logger is not None:
            logger.log_hyperparams(_flat_hparams(cfg), {f"hparam/{k}": v for k, v in metrics.items()
                                                        if k in HPARAM_METRICS})
    except Exception as err:  # the HParams tab is a convenience; never lose the run over it
        log.warning("could not log hparams: %s", err)
    if report is not None:
        report(run_dir, cfg, metrics, dm, module, best, data_summary)
    log.info("test metrics: %s", json.dumps({k: metrics[k] for k in ("accuracy", "compliance") if k in metrics}))


def _flat_hparams(cfg: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in cfg.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(_flat_hparams(v, key + "."))
        elif isinstance(v, (int, float, str, bool)):
            out[key] = v
        elif v is not None:
            out[key] = str(v)
    return out

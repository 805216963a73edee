"""Every experiment composes and changes what it claims; bad values fail at start-up naming the key."""
from pathlib import Path

import pytest

from pignn.training.config import validate_config

from tests.conftest import CONF, compose


def test_default_config_is_valid_and_holds_the_contract_keys():
    cfg = compose()
    validate_config(cfg)
    for key in ("engine", "n_train", "n_val", "n_test", "n_bodies", "box"):
        assert key in cfg["data"]
    assert cfg["graph"]["kind"] == "contact"
    assert (cfg["model"]["hidden"], cfg["model"]["layers"], cfg["model"]["heads"]) == (128, 3, 8)
    assert cfg["model"]["attention"] is True and cfg["model"]["decoder"] == "impulse"
    assert cfg["model"]["prior"] is False and cfg["model"]["kinematics"] == "events"  # the learned model
    assert cfg["data"]["engine"] == "pymunk"
    assert "experiment" not in cfg  # what makes +experiment= work


EXPERIMENTS = {
    # a later pass of the identifier: trained on the estimates of the checkpoint it must be given
    "identify_pass2": lambda c: c.get("task") == "identify" and c["identify"]["passes_before"] == 1,
    "ablation_noattn": lambda c: c["model"]["attention"] is False,
    "ablation_nophys": lambda c: c["loss"]["energy"] == c["loss"]["momentum"] == c["loss"]["collision"] == 0,
    "ablation_fullgraph": lambda c: c["graph"]["kind"] == "full",
    "ablation_nodedecoder": lambda c: c["model"]["decoder"] == "node" and c["model"]["prior"] is False,
    "paper_model": lambda c: (c["graph"]["features"], c["graph"]["kind"], c["model"]["decoder"], c["model"]["prior"],
                              c["model"]["layers"], c["model"]["hidden"], c["model"]["heads"]) ==
                             ("paper", "full", "node", False, 3, 128, 8) and c["loss"]["noise"] > 0
                             and min(c["loss"]["energy"], c["loss"]["momentum"], c["loss"]["collision"]) > 0,
    # the paper's model again, with aimed scenes in its data and a lower lr: a fine-tune (init_from= on the command line)
    "paper_model_finetune": lambda c: c["model"]["decoder"] == "node" and c["graph"]["kind"] == "full"
                                      and {m.get("layout") for m in c["data"]["mixture"]} == {"default", "aimed"}
                                      and c["optim"]["lr"] < 1e-3,
    # its third stage: two-frame windows and mostly aimed scenes, the same model
    "paper_model_rollout": lambda c: c["model"]["decoder"] == "node" and c["graph"]["kind"] == "full"
                                     and c["data"]["unroll"] == 2 and c["data"]["mixture"][1]["share"] > 0.5
                                     and c["data"]["mixture"][1]["layout"] == "aimed",
    # its fourth: the same data and windows, the energy and momentum terms weighed up
    "paper_model_conserve": lambda c: c["model"]["decoder"] == "node" and c["data"]["unroll"] == 2
                                      and min(c["loss"]["energy"], c["loss"]["momentum"]) >= 0.5,
    # its eleventh stage: the same recipe, the weights it keeps an exponential moving average
    "paper_model_average": lambda c: c["model"]["decoder"] == "node" and c["loss"]["energy"] == 16
                                     and c["callbacks"]["weight_averaging"]["_target_"].endswith("EMAWeightAveraging"),
    "ablation_frame": lambda c: c["model"]["kinematics"] == "frame" and c["model"]["prior"] is False
                                and c["model"]["impulse_form"] == "polar",
    "shipped": lambda c: c["data"]["engine"] == "exact" and len(c["data"]["mixture"]) >= 4
                         and c["data"]["restitution"][0] < 1 and c["model"]["kinematics"] == "events"
                         and any(m.get("friction") for m in c["data"]["mixture"])
                         and min(m.get("restitution", [1.0])[0] for m in c["data"]["mixture"]) == 0.0,
    # the rough recipe of the ablations, and its two rough arms
    "rough": lambda c: c["data"]["engine"] == "exact" and c["data"]["friction"] == [0.05, 0.8]
                       and c["data"]["spin"] == 2.0,
    "ablation_nofriction": lambda c: c["model"]["response_friction"] is False,
    "ablation_gat": lambda c: c["model"]["conv"] == "gat",
    "paper": lambda c: (c["data"]["n_train"], c["data"]["n_test"], c["data"]["n_bodies"]) == (50000, 10000, [2, 3, 4, 5]),
    "hybrid": lambda c: c["model"]["prior"] is True and c["model"]["kinematics"] == "frame"
                        and c["data"]["box"] is not None and 0 < c["data"]["box_share"] < 1,
    "generalize": lambda c: c["data"]["n_bodies"] == [2, 3] and max(c["data"]["test_n_bodies"]) >= 20,
    # the learned identifier: its own task, trained from seeds the observed suites (1000, 2000) never use
    "identify": lambda c: c.get("task") == "identify" and c["identify"]["seed"] not in (1000, 2000)
                          and c["callbacks"]["model_checkpoint"]["monitor"] == "val/loss_total",
}


def test_every_experiment_file_is_covered():
    assert {p.stem for p in (CONF / "experiment").glob("*.yaml")} == set(EXPERIMENTS)


@pytest.mark.parametrize("name", sorted(EXPERIMENTS))
def test_experiment_changes_what_it_claims(name):
    assert (CONF / "experiment" / f"{name}.yaml").read_text().startswith("# @package _global_")
    base, cfg = compose(), compose([f"+experiment={name}"])
    validate_config(cfg)
    assert EXPERIMENTS[name](cfg)
    assert not EXPERIMENTS[name](base)


@pytest.mark.parametrize("override, key", [
    ("data.dt=-0.1", "data.dt"),
    ("data.dt=0", "data.dt"),
    ("data.restitution=[-0.5,1.0]", "data.restitution"),
    ("data.restitution=[0.5,1.5]", "data.restitution"),
    ("data.n_train=0", "data.n_train"),
    ("data.n_bodies=[]", "data.n_bodies"),
    ("data.engine=bullet", "data.engine"),
    ("graph.kind=knn", "graph.kind"),
    ("model.decoder=edge", "model.decoder"),
    ("data.quiet_share=1.5", "data.quiet_share"),
    ("model.hidden=100", "model.hidden"),
    ("model.attention=maybe", "model.attention"),
    ("loss.energy=-1", "loss.energy"),
    ("optim.lr=0", "optim.lr"),
    ("data.box=[0,0,-1,5]", "data.box"),
    ("optim.min_lr_ratio=2", "optim.min_lr_ratio"),
    ("callbacks.early_stopping.patience=-1", "callbacks.early_stopping.patience"),
    ("+patience=3", "callbacks.early_stopping.patience"),  # the old hidden knob points to its key
    ("model.impulse_scale=local", "model.impulse_scale"),
])
def test_bad_value_names_its_key(override, key):
    with pytest.raises(ValueError, match=key.replace(".", r"\.")):
        validate_config(compose([override]))


def test_unknown_key_is_refused_by_hydra():
    from hydra.errors import ConfigCompositionException

    with pytest.raises(ConfigCompositionException, match="n_trian"):
        compose(["data.n_trian=5"])


def test_callbacks_and_logger_are_built_from_config(tmp_path):
    """conf/callbacks and conf/logger (hydra.utils.instantiate), with the run's folders filled in."""
    from lightning.pytorch.callbacks import LearningRateMonitor, ModelCheckpoint
    from lightning.pytorch.loggers import TensorBoardLogger

    from pignn.training.callbacks import ResumableEarlyStopping
    from pignn.training.run import built_from_specs

    cfg = compose(["callbacks.early_stopping.patience=3", "callbacks.lr_monitor=null"])
    callbacks = built_from_specs(cfg["callbacks"], dirpath=str(tmp_path / "checkpoints"))
    assert [type(c) for c in callbacks] == [ModelCheckpoint, ModelCheckpoint, ResumableEarlyStopping]
    best, last = callbacks[:2]  # the best epoch (what the run tests), and every epoch's last.ckpt
    assert best.dirpath == last.dirpath == str(tmp_path / "checkpoints") and best.monitor == "val/accuracy"
    assert last.monitor is None and last.filename == "last" and not best.save_last
    assert callbacks[2].patience == 3
    assert isinstance(built_from_specs(compose()["callbacks"])[3], LearningRateMonitor)
    (logger,) = built_from_specs(cfg["logger"], save_dir=str(tmp_path))
    assert isinstance(logger, TensorBoardLogger) and Path(logger.log_dir) == tmp_path / "tensorboard"


def test_a_resumed_run_takes_the_configured_patience_and_keeps_its_counters():
    """The known gap of the last round: Lightning restored patience from the checkpoint, so
    callbacks.early_stopping.patience on a resuming command changed nothing."""
    from lightning.pytorch.callbacks import EarlyStopping

    from pignn.training.run import built_from_specs

    saved = EarlyStopping(monitor="val/accuracy", mode="max", patience=3)
    saved.wait_count, saved.best_score = 3, saved.best_score.new_tensor(0.91)
    (resumed,) = built_from_specs(compose(["callbacks.early_stopping.patience=20", "callbacks.lr_monitor=null",
                                 "callbacks.model_checkpoint=null",
                                 "callbacks.last_checkpoint=null"])["callbacks"])
    resumed.load_state_dict(saved.state_dict())
    assert resumed.patience == 20 and resumed.wait_count == 3 and float(resumed.best_score) == pytest.approx(0.91)
    plain = EarlyStopping(monitor="val/accuracy", mode="max", patience=20)
    plain.load_state_dict(saved.state_dict())
    assert plain.patience == 3  # what Lightning alone does: the reason for the subclass


def test_the_config_is_the_one_source_of_model_defaults():
    """A composed config sets every LearnedSimulator argument; only a checkpoint written before a key
    existed is filled in, with the value that reproduces it."""
    from pignn.model.checkpoint import CHECKPOINT_UPGRADES, simulator_from_config, upgraded

    cfg = compose(TINY_MODEL)
    sim = simulator_from_config(cfg)
    for key in ("prior", "correction", "attention", "decoder", "hidden"):
        assert sim.config[key] == cfg["model"][key], key
    assert sim.config["contact_chain"] == cfg["graph"]["contact_chain"]
    old = compose(TINY_MODEL)
    for section, key in CHECKPOINT_UPGRADES:
        del old[section][key]
    filled = upgraded(old)
    assert filled["model"]["prior"] is False and filled["model"]["correction"] is True
    assert "prior" not in old["model"]  # a new dict: the argument is unchanged
    simulator_from_config(filled)


TINY_MODEL = ["model.hidden=16", "model.heads=2", "model.layers=1"]


def test_the_optimiser_is_built_from_its_spec():
    """optim.optimizer is a _target_ spec whose lr and weight decay read optim.lr / optim.weight_decay:
    one override changes the optimiser, and a checkpoint config without the spec still gets AdamW."""
    import torch

    from pignn.training.module import PIGNNModule
    from tests.conftest import TINY

    adamw = PIGNNModule(compose(TINY + ["optim.lr=0.005", "optim.weight_decay=0.01"])).configure_optimizers()
    assert isinstance(adamw["optimizer"], torch.optim.AdamW)
    assert (adamw["optimizer"].defaults["lr"], adamw["optimizer"].defaults["weight_decay"]) == (0.005, 0.01)
    sgd = PIGNNModule(compose(TINY + ["optim.optimizer._target_=torch.optim.SGD", "optim.scheduler=none",
                                      "~optim.optimizer.weight_decay"])).configure_optimizers()
    assert isinstance(sgd, torch.optim.SGD) and sgd.defaults["lr"] == 1e-3
    old = compose(TINY)
    del old["optim"]["optimizer"]
    assert isinstance(PIGNNModule(old).configure_optimizers()["optimizer"], torch.optim.AdamW)

"""callbacks.weight_averaging: what a run checkpoints, tests and ships is the average it validated."""
from __future__ import annotations

import lightning as L
import torch

from pignn.data.datamodule import RolloutDataModule
from pignn.training.callbacks import EMAWeightAveraging
from pignn.training.module import PIGNNModule
from pignn.training.run import normaliser_states, train


def _sim_state(state: dict) -> dict:
    return {k: v for k, v in state.items() if k.startswith("sim.") and torch.is_floating_point(v)}


def test_the_weights_tested_after_fit_are_the_checkpointed_average(tiny_cfg, tmp_path):
    tiny_cfg["trainer"].update(max_epochs=2, logger=False)
    dm = RolloutDataModule(tiny_cfg["data"], margin=tiny_cfg["graph"]["contact_margin"], seed=0)
    dm.prepare_data()
    dm.setup()
    module = PIGNNModule(tiny_cfg, normaliser_states=normaliser_states(dm))
    checkpoint = L.pytorch.callbacks.ModelCheckpoint(dirpath=tmp_path, save_last=True)
    # decay 0.5: the average sits far from the trained weights, so a mix-up cannot pass unseen
    trainer = L.Trainer(**tiny_cfg["trainer"], callbacks=[EMAWeightAveraging(decay=0.5), checkpoint])
    trainer.fit(module, datamodule=dm)
    saved = torch.load(checkpoint.last_model_path, map_location="cpu", weights_only=False)
    average, trained = _sim_state(saved["state_dict"]), _sim_state(saved["current_model_state"])
    assert max((average[k] - trained[k]).abs().max().item() for k in average) > 1e-4

    # Lightning's own callback would load current_model_state here, the trained weights
    trainer.test(module, datamodule=dm, ckpt_path=checkpoint.last_model_path, verbose=False)
    tested = _sim_state(module.state_dict())
    assert all(torch.equal(tested[k], average[k]) for k in average)


def test_a_run_with_weight_averaging_reports_the_average_it_ships(tiny_cfg, tmp_path):
    tiny_cfg["trainer"]["max_epochs"] = 2
    tiny_cfg["callbacks"]["weight_averaging"] = {"_target_": "pignn.training.callbacks.EMAWeightAveraging",
                                                 "decay": 0.5}
    metrics = train(tiny_cfg, tmp_path / "run")
    best = next((tmp_path / "run" / "checkpoints").glob("best-*.ckpt"))
    saved = torch.load(best, map_location="cpu", weights_only=False)

    # the shipped weights (state_dict, what load_model reads), tested again with no callback at all
    dm = RolloutDataModule(tiny_cfg["data"], margin=tiny_cfg["graph"]["contact_margin"], seed=0)
    module = PIGNNModule(tiny_cfg, normaliser_states=None)
    module.load_state_dict(saved["state_dict"])
    L.Trainer(**{**tiny_cfg["trainer"], "logger": False}).test(module, datamodule=dm, verbose=False)
    assert module.test_metrics["accuracy"] == metrics["accuracy"]

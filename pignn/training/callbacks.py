"""Lightning callbacks that pignn configures differently from Lightning's defaults."""
from __future__ import annotations

from lightning.pytorch.callbacks import EarlyStopping
from lightning.pytorch.callbacks import EMAWeightAveraging as LightningEMAWeightAveraging
from lightning.pytorch.trainer.states import TrainerFn


class ResumableEarlyStopping(EarlyStopping):
    """EarlyStopping whose configured patience wins over the one saved in a resumed checkpoint.

    Lightning restores patience with the counters (wait_count, best_score), so a run resumed with
    ``ckpt_path=`` and a new ``callbacks.early_stopping.patience`` kept the old patience. The counters
    still come from the checkpoint: the resumed run knows how long it has waited.
    """

    def load_state_dict(self, state_dict: dict) -> None:
        super().load_state_dict({**state_dict, "patience": self.patience})


class EMAWeightAveraging(LightningEMAWeightAveraging):
    """Lightning's EMA of the weights, whose checkpoints test the weights they validated.

    A checkpoint holds the average in ``state_dict`` and the trained weights in ``current_model_state``.
    After ``fit`` the callback keeps its averaged model, so Lightning's ``trainer.test(ckpt_path=best)``
    in the same process loads ``current_model_state``: the run would report the weights nobody ships.
    Outside ``fit`` (test, validate, predict) this one leaves ``state_dict``, the average, in place.
    """

    def on_load_checkpoint(self, trainer, pl_module, checkpoint: dict) -> None:
        if trainer.state.fn == TrainerFn.FITTING:
            super().on_load_checkpoint(trainer, pl_module, checkpoint)

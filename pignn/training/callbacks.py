"""Lightning callbacks that pignn configures differently from Lightning's defaults."""
from __future__ import annotations

from lightning.pytorch.callbacks import EarlyStopping


class ResumableEarlyStopping(EarlyStopping):
    """EarlyStopping whose configured patience wins over the one saved in a resumed checkpoint.

    Lightning restores patience with the counters (wait_count, best_score), so a run resumed with
    ``ckpt_path=`` and a new ``callbacks.early_stopping.patience`` kept the old patience. The counters
    still come from the checkpoint: the resumed run knows how long it has waited.
    """

    def load_state_dict(self, state_dict: dict) -> None:
        super().load_state_dict({**state_dict, "patience": self.patience})

"""LightningDataModule: generate or load the dataset, cut training windows, serve PyG batches."""
from __future__ import annotations

import logging

import lightning as L
import torch
from torch_geometric.loader import DataLoader

from .dataset import RolloutDataset, data_key, dataset_summary, ensure_dataset
from .windows import WindowDataset, select_windows

log = logging.getLogger(__name__)
EPOCH_SEED_STRIDE = 100_003  # more than any run's epochs: seed·stride + epoch never repeats across (seed, epoch)


def epoch_seed(seed: int, epoch: int) -> int:
    """The seed of everything random in one epoch (the window order, the input noise): a function of
    (seed, epoch) alone, so that a resumed run draws exactly what an uninterrupted one does."""
    return int(seed) * EPOCH_SEED_STRIDE + int(epoch)


class EpochShuffle(torch.utils.data.RandomSampler):
    """A RandomSampler whose generator is reseeded from (seed, epoch) when Lightning calls
    ``set_epoch`` before each epoch. A run resumed from a checkpoint (ckpt_path=) then sees the
    same order as an uninterrupted one; a generator made once per fit would restart at epoch
    0's order. Under DDP Lightning swaps it for a DistributedSampler, which does the same."""

    def __init__(self, data_source, seed: int):
        self.seed = int(seed)
        super().__init__(data_source, generator=torch.Generator().manual_seed(self.seed))

    def set_epoch(self, epoch: int) -> None:
        self.generator.manual_seed(epoch_seed(self.seed, epoch))


class RolloutDataModule(L.LightningDataModule):
    """``data_cfg`` is ``cfg.data`` (a dict); ``margin`` is the contact graph's margin (m).

    Loaders of windows (for the losses): train/val/test_dataloader.
    Whole rollouts (for the DESIGN §6 metrics): :meth:`scenes` of a split.
    """

    def __init__(self, data_cfg: dict, margin: float = 0.1, seed: int = 0):
        super().__init__()
        self.cfg = dict(data_cfg)
        self.margin, self.seed = margin, seed
        self.quiet_share = float(self.cfg["quiet_share"])  # conf/data: its one default
        self.folder = None
        self._splits: dict = {}
        self._windows: dict = {}

    def prepare_data(self):
        self.folder = ensure_dataset(self.cfg)
        log.info("dataset %s", dataset_summary(self.folder))

    def setup(self, stage=None):
        if self.folder is None:
            self.folder = ensure_dataset(self.cfg)
        for split in ("train", "val", "test"):
            if split not in self._splits:
                self._splits[split] = list(RolloutDataset(self.folder, split))

    def scenes(self, split: str, limit: int | None = None) -> list:
        self.setup()
        return self._splits[split][:limit]

    def windows(self, split: str) -> WindowDataset:
        if split not in self._windows:
            length = int(self.cfg.get("unroll", 1))
            scenes = self.scenes(split)
            rows = select_windows(scenes, length, float(self.cfg["dt"]), self.margin, self.quiet_share,
                                  seed=self.seed + {"train": 0, "val": 1, "test": 2}[split])
            if len(rows) == 0:
                raise ValueError(f"data: the {split} split has no window with a contact; "
                                 f"raise data.n_{split} or the speeds")
            self._windows[split] = WindowDataset(scenes, rows, length)
            log.info("%s: %d scenes, %d training windows", split, len(scenes), len(rows))
        return self._windows[split]

    def _loader(self, split, shuffle):
        windows = self.windows(split)
        sampler = EpochShuffle(windows, self.seed) if shuffle else None
        return DataLoader(windows, batch_size=int(self.cfg["batch_size"]), sampler=sampler,
                          num_workers=int(data_key(self.cfg, "loader_workers", 0)))

    def train_dataloader(self):
        return self._loader("train", shuffle=True)

    def val_dataloader(self):
        return self._loader("val", shuffle=False)

    def test_dataloader(self):
        return self._loader("test", shuffle=False)

"""Data room: hand-written scene sampling (``sampler``, ``lattice``), generation over processes, the cached
dataset, training windows and the LightningDataModule. It draws scenes; the physics room moves them."""

# The run's loggers, each built with hydra.utils.instantiate; a save_dir of null is the run folder.
# The first one also receives the epoch figures and the report's images (TensorBoard: add_figure).
tensorboard:
  _target_: lightning.pytorch.loggers.TensorBoardLogger
  save_dir: null
  name: tensorboard                # <run folder>/tensorboard
  version: ""                      # no version_N subfolder: one run, one folder
  default_hp_metric: false         # the HParams tab gets the test metrics instead (training/run.py)

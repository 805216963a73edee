# The Lightning callbacks of a training run, each built with hydra.utils.instantiate (as in
# lightning-hydra-template). callbacks.NAME=null leaves one out; a dirpath of null is the run's
# checkpoints/ folder (the run knows it, the config does not).
model_checkpoint:
  _target_: lightning.pytorch.callbacks.ModelCheckpoint
  dirpath: null
  filename: "best-epoch{epoch:03d}"
  auto_insert_metric_name: false   # no '=' in the name: Hydra overrides choke on it
  monitor: val/accuracy
  mode: max
  save_last: false                 # Lightning >= 2.6 writes last.ckpt only when a best one is written
  save_top_k: 1                    # best-epochNNN.ckpt: what the run tests and reports
last_checkpoint:                   # last.ckpt after every validation: what ckpt_path= resumes from
  _target_: lightning.pytorch.callbacks.ModelCheckpoint
  dirpath: null
  filename: last
  monitor: null                    # no monitor, top 1: each epoch's replaces the one before
  save_top_k: 1
  enable_version_counter: false
early_stopping:
  _target_: pignn.training.callbacks.ResumableEarlyStopping   # Lightning's, but a resumed run takes this patience
  monitor: val/accuracy
  mode: max
  patience: 10                     # validation epochs without a better val/accuracy before the run stops
  check_finite: false              # the module logs a NaN metric as -1; one bad epoch does not end the run
lr_monitor:
  _target_: lightning.pytorch.callbacks.LearningRateMonitor
  logging_interval: epoch
weight_averaging: null             # off; {_target_: pignn.training.callbacks.EMAWeightAveraging, decay: D} validates,
                                   # checkpoints and tests an exponential moving average of the weights
                                   # (conf/experiment/paper_model_average.yaml)

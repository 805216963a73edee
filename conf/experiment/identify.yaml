# @package _global_
# python -m pignn.train +experiment=identify threads=1   (the recipe of pignn/pretrained/identify.ckpt)
# The learned identifier of observed scenes (method=learned of pignn.identify, docs/identify.md):
# task: identify routes pignn.train to pignn/identify/training.py instead of the rollout model.
task: identify
name: identify
identify:
  seed: 3000               # training streams; the held-out suite is seed 1000 and the dev draw 2000
  n_train: 60000           # windows (each a scene where every disk collides by frame H; 30,000 scored lower)
  n_val: 800
  n_bodies: [2, 3, 4, 5]
  window: [5, 15]          # H
  noise: [0.0, 0.02]       # σ (m) ~ U[0, 0.02] ...
  zero_noise_share: 0.2    # ... except this share at exactly 0 (the σ = 0 rows)
  noise_known_share: 0.5   # the share of windows whose σ is handed over (else read off the window)
  restitution: [0.3, 1.0]  # e ~ U
  passes_before: 0         # frozen passes that run before the one this run trains (+experiment=identify_pass2: 1) ...
  first_passes: null       # ... and the identify checkpoint that holds them
  workers: 2               # processes drawing the windows (a split does not depend on it)
  hidden: 64
  layers: 3
  batch_size: 64
  lr: 1.0e-3
  weight_decay: 0.0
  min_lr_ratio: 0.02       # the cosine schedule ends at lr × this
  loss:                    # weights of the terms, each a Huber loss on its errors in its unit (position: 0.01 m)
    velocity_unit: 0.01    # m/s: the state term's unit of velocity error (a forecast 4 s out turns 0.01 m/s into 0.04 m)
    mass_unit: 0.05        # log m: the mass term's unit (0.05: a 5 % ratio error)
    restitution_unit: 0.05 # the restitution term's unit of e error
    state: 1.0
    mass: 1.0
    restitution: 1.0
    variance: 0.1
trainer:
  max_epochs: 60           # ≈ 30 s an epoch on one thread of a 2-core machine beside one other job
callbacks:
  model_checkpoint:
    monitor: val/loss_total
    mode: min
  early_stopping:
    monitor: val/loss_total
    mode: min
    patience: 15

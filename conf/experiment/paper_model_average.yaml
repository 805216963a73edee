# @package _global_
# python -m pignn.train +experiment=paper_model_average init_from=STAGE10.ckpt threads=1
# Stage 11 of pignn/pretrained/paper.ckpt: stage 10's data, windows and loss weights (paper_model_conserve
# with loss.energy = loss.momentum = 16 on 20,000 scenes), and the weights it validates, checkpoints and
# ships are an exponential moving average of the trained ones (Lightning's EMAWeightAveraging, tested as it is checkpointed; decay 0.9995
# ≈ the last 2,000 steps, about an epoch). A uniform average of three fine-tunes of stage 10 (a one-off
# check on dev draws) raised compliance 0.576 -> 0.612 at the same accuracy: the per-node Δv of the
# trained weights jitters from step to step, and a free body's jitter is energy drift over a rollout.
# Only the schedule changes: the model and its inference are the paper's.
defaults:
  - paper_model_conserve
  - _self_
name: paper_model_average
loss:
  energy: 16
  momentum: 16
data:
  n_train: 20000
callbacks:
  weight_averaging:
    _target_: pignn.training.callbacks.EMAWeightAveraging
    decay: 0.9995
trainer:
  max_epochs: 6

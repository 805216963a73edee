# @package _global_
# python -m pignn.train +experiment=paper_model_average init_from=STAGE10.ckpt threads=1
# A stage after stage 10 of pignn/pretrained/paper.ckpt (README, "The paper's model as written"):
# stage 10's data, windows and loss weights (paper_model_conserve with loss.energy = loss.momentum = 16
# on 20,000 scenes), and the weights it validates, checkpoints and tests are an exponential moving
# average of the trained ones (pignn.training.callbacks.EMAWeightAveraging, Lightning's, tested as it
# is checkpointed; decay 0.9995: about the last 2,000 steps). Only the schedule changes: the model and
# its inference are the paper's. ~8.5 min an epoch with threads=1 beside one other job.
# Stages 14, 16, 17, 18 and 19 of the README run it from the stage before them with
# data.n_train=50000 data.quiet_share=0.05 and optim.lr=5e-5 (14), 2.5e-5 (16, 17), 1.5e-5 (18) or
# 1e-5 with loss.noise=0.005 seed=2 (19); paper.ckpt is stage 19's last epoch (trainer.max_epochs=3).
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

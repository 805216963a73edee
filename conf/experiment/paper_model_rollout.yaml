# @package _global_
# python -m pignn.train +experiment=paper_model_rollout init_from=STAGE2.ckpt threads=1
# Stage 3 of pignn/pretrained/paper.ckpt (stage 1: +experiment=paper_model; stage 2:
# +experiment=paper_model_finetune). Two-frame windows (unroll 2), so the loss also sees the model's
# second step taken from its own first, the errors a rollout adds up; and a larger aimed share (the
# aimed suite is scored, and it is where the model was weakest). Only data, windows and schedule
# change: the model and its inference are the paper's. 8 × ~6.5 min with threads=1 beside other jobs.
defaults:
  - paper_model_finetune
  - _self_
name: paper_model_rollout
data:
  unroll: 2
  mixture:
    - {share: 0.3, layout: default}
    - {share: 0.7, layout: aimed}
optim:
  lr: 2.0e-4

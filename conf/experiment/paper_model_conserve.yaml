# @package _global_
# python -m pignn.train +experiment=paper_model_conserve init_from=STAGE3.ckpt threads=1
# Stage 4 of pignn/pretrained/paper.ckpt (stages 1-3: +experiment=paper_model, paper_model_finetune,
# paper_model_rollout). The same data and two-frame windows as stage 3; the energy and momentum terms
# of the loss weigh 5x more (0.5 each: the conservation rates are the figures the paper model misses),
# at half stage 3's lr. Only loss weights and schedule change: the model and its inference are the paper's.
# 10 epochs, ~2.5 min each with threads=1 on this 2-core machine beside one other job. Stages 5 to 9
# run it again from the last one's best epoch with loss.energy=loss.momentum=1, 2, 4, 8, then 16, and
# trainer.max_epochs=12, 12, 8, 8, then 8; stage 10 once more at 16 with data.n_train=20000
# trainer.max_epochs=6; paper.ckpt (stage 19) is a low-lr fine-tune of weight averages of later
# fine-tunes of stage 10 (README, "The paper's model as written").
defaults:
  - paper_model_rollout
  - _self_
name: paper_model_conserve
loss:
  energy: 0.5
  momentum: 0.5
optim:
  lr: 1.0e-4
trainer:
  max_epochs: 10

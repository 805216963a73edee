# @package _global_
# python -m pignn.train +experiment=hybrid threads=1   (the recipe of pignn/pretrained/hybrid.ckpt)
# The hybrid: the frame solver (an engine: every contact of the frame by eq. 4) as the prior and a
# learned correction on the pairs that touched, for work against pymunk truth (what it learns is how
# pymunk departs from hard disks). The default data with 30 % of the scenes in a 10 m box (walls) and
# 20 % of the free-space ones drawn as pile-ups of 8–10 disks (contacts that chain inside a frame).
name: hybrid
model:
  prior: true
  kinematics: frame
loss:
  velocity_l1: 0.0
trainer:
  max_epochs: 30
data:
  name: pretrained
  box: [-5.0, -5.0, 5.0, 5.0]
  box_share: 0.3
  pileup_share: 0.2

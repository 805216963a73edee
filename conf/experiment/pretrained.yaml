# @package _global_
# python -m pignn.train +experiment=pretrained   (the recipe of the shipped checkpoint)
# The default data with 30 % of the scenes in a 10 m box (walls) and 20 % of the free-space ones
# drawn as pile-ups of 8–10 disks (contacts that chain inside a frame), so that the learned
# correction sees both.
name: pretrained
data:
  name: pretrained
  box: [-5.0, -5.0, 5.0, 5.0]
  box_share: 0.3
  pileup_share: 0.2

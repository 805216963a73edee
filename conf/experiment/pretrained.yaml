# @package _global_
# python -m pignn.train +experiment=pretrained   (the recipe of the shipped checkpoint)
# The default data, with 30 % of the scenes in a 10 m box, so that the shipped model has seen walls.
name: pretrained
data:
  name: pretrained
  box: [-5.0, -5.0, 5.0, 5.0]
  box_share: 0.3

# @package _global_
# python -m pignn.train +experiment=ablation_nophys
name: ablation_nophys
loss:
  energy: 0.0
  momentum: 0.0
  collision: 0.0

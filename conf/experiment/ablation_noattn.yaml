# @package _global_
# python -m pignn.train +experiment=ablation_noattn
name: ablation_noattn
model:
  attention: false

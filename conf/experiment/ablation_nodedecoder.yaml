# @package _global_
# python -m pignn.train +experiment=ablation_nodedecoder
name: ablation_nodedecoder
model:
  decoder: node

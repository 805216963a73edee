# @package _global_
# python -m pignn.train +experiment=ablation_fullgraph
defaults:
  - override /graph: full
name: ablation_fullgraph

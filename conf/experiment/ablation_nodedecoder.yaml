# @package _global_
# python -m pignn.train +experiment=ablation_nodedecoder
name: ablation_nodedecoder
model:
  decoder: node
  prior: false             # the prior is a pair impulse: the node decoder has none

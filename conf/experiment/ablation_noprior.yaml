# @package _global_
# python -m pignn.train +experiment=ablation_noprior   (the impulse is learned from scratch, no eq. 4 prior)
name: ablation_noprior
model:
  prior: false

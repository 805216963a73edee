# @package _global_
# python -m pignn.train +experiment=paper   (50,000 / 10,000 scenes, 2-5 bodies)
defaults:
  - override /data: paper
name: paper
trainer:
  max_epochs: 10

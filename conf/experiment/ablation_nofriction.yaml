# @package _global_
# python -m pignn.train '+experiment=[rough,ablation_nofriction]'   (the response does not see μ)
name: ablation_nofriction
model:
  response_friction: false

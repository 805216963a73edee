# @package _global_
# python -m pignn.train +experiment=ablation_nodedecoder   (the paper's per-node Δv, no prior)
# The node decoder outputs Δv in the global frame, so its inputs must carry the scene's orientation:
# with the invariant features every input is rotation-invariant and the decoder is blind
# (config validation refuses that pair). The paper's features [p, v, m, r] / [d, θ] carry it.
# For Δv in the pair frame instead, use model.decoder=equivariant with the invariant features.
name: ablation_nodedecoder
graph:
  features: paper
model:
  decoder: node
  kinematics: frame        # a per-node Δv for the whole frame: no event loop
  prior: false             # the prior is a pair impulse: the node decoder has none

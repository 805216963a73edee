# @package _global_
# python -m pignn.train +experiment=learned threads=1   (the recipe of pignn/pretrained/learned.ckpt)
# The impulse learned without the eq. 4 prior (as ablation_noprior), trained longer: the contact graph
# and the pair frame stay as structure (which pairs can touch within dt, t*, n), the impulse is the MLP's.
# Measured (issue 11, seed 0, 100 epochs, 1,140 s fit): test accuracy 0.9575, compliance 0.889.
name: learned
model:
  prior: false             # no frame solver: J = m_r s (a n + b tan) with (a, b) learned
loss:
  energy: 1.0              # compliance is limited by the energy error of each learned impulse
trainer:
  max_epochs: 100          # ≈ 20 min with threads=1 on the default data (this machine, 2 shared cores)
callbacks:
  early_stopping: null     # val/accuracy on 64 scenes is noisy at lr 1e-3: patience 10 stopped a run at epoch 16

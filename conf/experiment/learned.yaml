# @package _global_
# python -m pignn.train +experiment=learned threads=1   (the recipe of pignn/pretrained/learned.ckpt)
# The impulse learned without the eq. 4 prior (as ablation_noprior), trained longer: the contact graph
# and the pair frame stay as structure (which pairs can touch within dt, t*, n), the impulse is the MLP's.
# It is written in polar form (model/decoders.py): the pair's relative velocity after the contact gets
# the linear head's direction and a learned length ratio, so an elastic contact keeps its energy
# whenever the ratio is learned as 1; outputs are in units of each pair's own |dv|.
# The unsquared velocity term (loss.velocity_l1) keeps pushing each contact towards ~0.1 % after the
# squared term has faded. Measured (issue 11, seed 0, 20 epochs, README): linear 0.952 accuracy / 0.846
# compliance, polar 0.935 / 0.976, polar + velocity_l1 0.973 / 0.977.
name: learned
model:
  prior: false             # no frame solver: J from the MLP (see above)
  impulse_form: polar
  impulse_scale: pair
loss:
  velocity_l1: 1.0
  energy: 1.0              # compliance is limited by the energy error of each learned impulse
trainer:
  max_epochs: 50           # ≈ 10 min with threads=1 on the default data alone (this machine, 2 shared cores)
callbacks:
  early_stopping: null     # val/accuracy on 64 scenes is noisy at lr 1e-3: patience 10 stopped a run at epoch 16

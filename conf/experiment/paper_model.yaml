# @package _global_
# python -m pignn.train +experiment=paper_model   (the paper's model as the paper writes it, no prior)
# Node features [p, v, m, r], edge features [d, θ]; a per-node Δv decoder in the global frame; all
# ordered pairs; L = 3, d = 128, K = 8 (the model defaults); energy, momentum and collision losses on.
# Trained as learned simulators are (GNS): one-step windows with input noise, outputs in units of
# the fitted RMS speed (Normaliser.vel_scale), and enough contact-free windows to learn Δv = 0.
# pignn/pretrained/paper.ckpt: this recipe, then resumed (ckpt_path=.../last.ckpt) with
# trainer.max_epochs=62 callbacks.early_stopping=null: 62 epochs, test accuracy 0.761.
defaults:
  - override /graph: full
name: paper_model
graph:
  features: paper
model:
  decoder: node
  kinematics: frame        # a per-node Δv for the whole frame: no event loop
  prior: false             # no eq. 4 prior: the network predicts Δv alone
loss:
  noise: 0.003             # m, GNS-style input noise on the training windows' positions
data:
  unroll: 1                # one-step windows: twice the updates per second of unroll 2
  quiet_share: 0.2         # every body of a full graph gets a Δv: it must see many frames where Δv = 0
trainer:
  max_epochs: 28           # ≈ 28 min with threads=1 on the default data (this machine, 2 shared cores)

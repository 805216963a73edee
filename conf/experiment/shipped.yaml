# @package _global_
# python -m pignn.train +experiment=shipped threads=1   (the recipe of pignn/pretrained/pignn.ckpt)
# The default learned model (exact kinematics, learned contact response), trained on the distribution
# it is scored on (DESIGN §6): aimed 2–5 disks, aimed pile-ups of 8–20, the 10 m box and the crowded
# box, with e drawn from [0.5, 1] ([0.7, 1] in the crowded box), so the response learns how e changes a
# contact. Lower e in a crowded box clusters the disks (inelastic collapse: 670 contacts in one frame at
# e = 0.5, 1,160 at 0.3, measured on 30 scenes), and training through that many events does not fit. Truth is
# the exact engine: pymunk at 100 substeps scores 0.88 on pile-ups and 0.48 in the crowded box against
# it, and a model trained on pymunk would learn those errors.
name: shipped
data:
  name: shipped
  engine: exact
  n_train: 3000
  batch_size: 256          # big scenes make many event-loop iterations a step: fewer, larger steps
  restitution: [0.5, 1.0]
  mixture:
    - {share: 0.35, layout: aimed}
    - {share: 0.25, layout: aimed, n_bodies: [8, 10, 20]}
    - {share: 0.2, box: [-5.0, -5.0, 5.0, 5.0], n_bodies: [5], aim: 0.5}
    - {share: 0.2, box: [-3.5, -3.5, 3.5, 3.5], n_bodies: [20], radius: [0.2, 0.45], aim: 0.0, restitution: [0.7, 1.0]}
trainer:
  max_epochs: 8

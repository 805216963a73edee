# @package _global_
# python -m pignn.train +experiment=shipped threads=1   (the recipe of pignn/pretrained/pignn.ckpt; the README lists
# its ten stages: lower learning rates, then the response's training noise and stick zone, loss.response_noise and
# model.stick_zone, then its log-scale inputs, model.response_features=log, then its slip floor, model.slip_floor=0;
# the first five ran with response_features=plain, the first six with slip_floor=-1)
# The default learned model (exact kinematics, learned contact response that cannot create energy), trained on
# the distribution it is scored on (DESIGN §6), smooth and rough: aimed 2–5 disks, aimed pile-ups of 8–20, the
# 10 m box and the crowded box, each smooth and with friction and spin (μ U[0, 1], ω N(0, 2²)). e is exactly 1 in
# a third of the scenes, so that the response learns to keep an elastic contact's energy exactly (its rebound
# sits at the bound of 1), and U[0, 1] in the small aimed scenes (e = 0 must not bounce); pile-ups keep e ≥ 0.5
# and the crowded box e ≥ 0.7: lower e there clusters the disks (inelastic collapse: 670 contacts in one frame
# at e = 0.5 in a crowded box, measured on 30 scenes), and training through that many events does not fit.
# Truth is the exact engine: pymunk at 100 substeps scores 0.88 on pile-ups and 0.48 in the crowded box against
# it (0.947 / 0.982 on rough pile-ups / box), and a model trained on pymunk would learn those errors.
name: shipped
data:
  name: shipped
  engine: exact
  n_train: 4000
  batch_size: 256          # big scenes make many event-loop iterations a step: fewer, larger steps
  restitution: [0.5, 1.0]
  mixture:
    - {share: 0.08, layout: aimed, restitution: [1.0, 1.0]}
    - {share: 0.08, layout: aimed, restitution: [0.0, 1.0]}
    - {share: 0.08, layout: aimed, restitution: [1.0, 1.0], friction: [0.0, 1.0], spin: 2.0}
    - {share: 0.12, layout: aimed, restitution: [0.0, 1.0], friction: [0.0, 1.0], spin: 2.0}
    - {share: 0.08, layout: aimed, n_bodies: [8, 10, 20]}
    - {share: 0.05, layout: aimed, n_bodies: [8, 10, 20], restitution: [1.0, 1.0], friction: [0.0, 1.0], spin: 2.0}
    - {share: 0.08, layout: aimed, n_bodies: [8, 10, 20], friction: [0.0, 1.0], spin: 2.0}
    - {share: 0.06, box: [-5.0, -5.0, 5.0, 5.0], n_bodies: [5], aim: 0.5, restitution: [1.0, 1.0]}
    - {share: 0.04, box: [-5.0, -5.0, 5.0, 5.0], n_bodies: [5], aim: 0.5}
    - {share: 0.05, box: [-5.0, -5.0, 5.0, 5.0], n_bodies: [5], aim: 0.5, restitution: [1.0, 1.0], friction: [0.0, 1.0], spin: 2.0}
    - {share: 0.05, box: [-5.0, -5.0, 5.0, 5.0], n_bodies: [5], aim: 0.5, friction: [0.0, 1.0], spin: 2.0}
    - {share: 0.15, box: [-3.5, -3.5, 3.5, 3.5], n_bodies: [20], radius: [0.2, 0.45], aim: 0.0, restitution: [0.7, 1.0]}
    - {share: 0.08, box: [-3.5, -3.5, 3.5, 3.5], n_bodies: [20], radius: [0.2, 0.45], aim: 0.0, restitution: [0.7, 1.0], friction: [0.0, 1.0], spin: 2.0}
trainer:
  max_epochs: 8

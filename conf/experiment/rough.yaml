# @package _global_
# python -m pignn.train +experiment=rough   (the rough-disk recipe of the ablations; arms: '+experiment=[rough,ARM]')
# Rough disks only (DESIGN §6 *rough*: μ U[0.05, 0.8], ω N(0, 2²), e = 1 in 40 % of scenes, U[0.5, 1] otherwise),
# the exact engine as truth: aimed 2–5 disks, aimed pile-ups of 8–20 (where contacts meet at once) and the 10 m box.
# Small enough for 3 seeds × 5 arms on one machine (about 3 minutes a run on one thread).
name: rough
data:
  name: rough
  engine: exact
  n_train: 400
  batch_size: 128
  friction: [0.05, 0.8]
  spin: 2.0
  restitution: [0.5, 1.0]
  mixture:
    - {share: 0.2, layout: aimed, restitution: [1.0, 1.0]}
    - {share: 0.3, layout: aimed}
    - {share: 0.3, layout: aimed, n_bodies: [8, 10, 20]}
    - {share: 0.2, box: [-5.0, -5.0, 5.0, 5.0], n_bodies: [5], aim: 0.5}
trainer:
  max_epochs: 3

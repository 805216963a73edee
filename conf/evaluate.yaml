# python -m pignn.evaluate checkpoint=PATH      (or sweep=MULTIRUN_DIR)
checkpoint: null        # null: the checkpoint shipped with pignn
sweep: null             # a multirun folder: collect its jobs into one table and chart
test_split: true        # also score the checkpoint's own test split (regenerated if missing)
residual: true          # false: zero the learned impulse correction (the eq. 4 prior alone)
n_scenes: 200           # scenes per suite
seed: 0
suites:                 # scene distributions against the exact engine; keys override the checkpoint's data
  bodies_8: {n_bodies: [8]}
  bodies_10: {n_bodies: [10]}
  bodies_20: {n_bodies: [20]}
  bodies_50: {n_bodies: [50], n_scenes: 50}
  bodies_100: {n_bodies: [100], n_scenes: 20}
  inelastic: {restitution: [0.5, 0.9]}
  box_elastic: {box: [-5.0, -5.0, 5.0, 5.0], n_bodies: [5]}
  box_inelastic: {box: [-5.0, -5.0, 5.0, 5.0], n_bodies: [5], restitution: [0.5, 0.9]}

hydra:
  run:
    dir: outputs/evaluate/${now:%Y-%m-%d_%H-%M-%S}
  job:
    chdir: false

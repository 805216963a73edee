# Simulator audit (DESIGN §2): python -m pignn.audit [n_scenes=100] [n_bodies=[5,20]] [steps=50]
# Naive pymunk vs corrected pymunk vs the exact engine, on the same seeded scenes.
seed: 0
n_scenes: 100            # scenes per condition and body count
n_bodies: [5, 20]        # one row block per body count
steps: 50                # frames of dt = 0.1 s
error_frames: [10, 25, 50]   # frames at which the position error vs the reference is reported
reference: exact         # the engine every other one is compared against
box_spread: 2.5          # m per sqrt(body): box half-width, the same as the free-space placement radius

conditions:              # name -> restitution, box (true: a square box of half-width box_spread*sqrt(N))
  free-elastic: {restitution: 1.0, box: false}
  free-inelastic: {restitution: 0.5, box: false}
  box-elastic: {restitution: 1.0, box: true}
  box-inelastic: {restitution: 0.5, box: true}

engines:                 # name -> engine (pymunk | exact), pymunk preset and substeps per frame
  naive: {engine: pymunk, preset: naive}
  corrected-1: {engine: pymunk, preset: corrected, substeps: 1}
  corrected-10: {engine: pymunk, preset: corrected, substeps: 10}
  corrected-100: {engine: pymunk, preset: corrected, substeps: 100}
  exact: {engine: exact}

bugs:                    # the individual "simulator bugs" of DESIGN §2, each on tiny hand-built scenes
  enabled: true
  trials: 400            # random trials for the friction, tunnelling and wall-leak rates

progress: true           # tqdm bars

hydra:
  run:
    dir: outputs/audit/${now:%Y-%m-%d_%H-%M-%S}
  job:
    chdir: false

# python -m pignn.evaluate checkpoint=PATH      (or sweep=MULTIRUN_DIR)
defaults:
  - test_data: own      # own | paper: which test split (conf/test_data/: overrides of the checkpoint's data config)
  - _self_

checkpoint: null        # null: the checkpoint shipped with pignn
sweep: null             # a multirun folder, or a list of them: collect their jobs into one table and chart
sweep_suites: []        # with sweep: also score every job's tested checkpoint on these suites (names below), exact engine, e.g. [pileup_10]
sweep_n_scenes: 100     # scenes per suite of sweep_suites
test_split: true        # also score the checkpoint's own test split (regenerated if missing)
correction: null          # null: as the checkpoint says; false: its prior alone (frame solver, no network); true: with its learned correction
horizon: false          # also the physics rates by rollout frame (bins of 10) and one step from the true state, on the test split
n_scenes: 200           # scenes per suite (a suite's own n_scenes overrides it)
seed: 0
observed: false         # also score the observed suite (DESIGN §6 "observed", pignn.identify.evaluate) into observed.md:
                        # opt-in, since its fit row alone takes minutes (≈ 0.7 s a scene, 240 windows)
observed_methods: [naive, true_line, learned, learned_refine, fit, bound]  # its rows (pignn.identify.evaluate methods=)
observed_scenes: null   # its scenes per body count (null: conf/identify.yaml's held-out suite, 20)
baselines: true         # also score corrected pymunk (100 and 1,000 substeps) and the chaos floor per suite
baseline_scenes: 50     # pymunk is scored on each suite's first this-many scenes (1,000 substeps: ~1 ms per 20-disk frame)
baseline_substeps: [100, 1000]  # pymunk substeps per frame, one column SUITE/pymunkK_accuracy each
suites:                 # scene distributions against the exact engine (DESIGN §6), from stream 7 of `seed`: no training
                        # split draws from it. Keys are SamplerConfig fields over the model's data ranges (each
                        # suite below sets the ones DESIGN §6 fixes), plus n_scenes and baseline_scenes
  aimed: {layout: aimed, n_bodies: [2, 3, 4, 5], restitution: [1.0, 1.0]}  # DESIGN §6 aimed: the paper's setting at its hardest
  free: {n_bodies: [2, 3, 4, 5], restitution: [1.0, 1.0]}                  # most bodies aimed at another body
  pileup_8: {layout: aimed, n_bodies: [8], restitution: [1.0, 1.0]}       # the aimed generator at N = 8, 10, 20
  pileup_10: {layout: aimed, n_bodies: [10], restitution: [1.0, 1.0]}
  pileup_20: {layout: aimed, n_bodies: [20], restitution: [1.0, 1.0]}
  bodies_8: {n_bodies: [8], restitution: [1.0, 1.0]}
  bodies_10: {n_bodies: [10], restitution: [1.0, 1.0]}
  bodies_20: {n_bodies: [20], restitution: [1.0, 1.0]}
  bodies_50: {n_bodies: [50], n_scenes: 50, restitution: [1.0, 1.0]}
  bodies_100: {n_bodies: [100], n_scenes: 20, restitution: [1.0, 1.0]}
  inelastic: {n_bodies: [2, 3, 4, 5], restitution: [0.5, 0.95]}
  box_elastic: {box: [-5.0, -5.0, 5.0, 5.0], n_bodies: [5], restitution: [1.0, 1.0]}
  box_inelastic: {box: [-5.0, -5.0, 5.0, 5.0], n_bodies: [5], restitution: [0.5, 0.9]}
  crowded_box: {box: [-3.5, -3.5, 3.5, 3.5], n_bodies: [20], radius: [0.2, 0.45], restitution: [0.8, 1.0],
                aim: 0.0}                   # 7 m box, random directions

hydra:
  run:
    dir: outputs/evaluate/${now:%Y-%m-%d_%H-%M-%S}
  job:
    chdir: false

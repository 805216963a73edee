# python -m pignn.evaluate checkpoint=PATH      (or sweep=MULTIRUN_DIR)
defaults:
  - test_data: own      # own | paper: which test split (conf/test_data/: overrides of the checkpoint's data config)
  - scene_suites@suites: design  # the scene suites against the exact engine (conf/scene_suites/)
  - _self_

checkpoint: null        # null: the checkpoint shipped with pignn
sweep: null             # a multirun folder, or a list of them: collect their jobs into one table and chart
sweep_suites: []        # with sweep: also score every job's tested checkpoint on these suites (names below), exact engine, e.g. [pileup_10]
sweep_n_scenes: 100     # scenes per suite of sweep_suites
test_split: true        # also score the checkpoint's own test split (regenerated if missing)
correction: null          # null: as the checkpoint says; false: its prior alone (frame solver, no network); true: with its learned correction
sensitivity: []         # offsets δ (m): per suite also the exact engine started δ off and the model's one-step position error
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
# suites: conf/scene_suites/design.yaml (DESIGN §6, shared with the bench's scene sets), every one of them scored:
# the smooth suites and the rough ones (rough_aimed, rough_pileup_8/10/20, rough_box: friction and spin, each on its
# own seed stream, with a spin_accuracy column, a table and a figure of their own); pile-ups of one family are
# also pooled (pileup_pooled, rough_pileup_pooled). suites=null scores none, '~suites.NAME' drops one
hydra:
  run:
    dir: outputs/evaluate/${now:%Y-%m-%d_%H-%M-%S}
  job:
    chdir: false

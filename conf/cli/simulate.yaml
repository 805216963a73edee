# @package _global_
# python -m pignn.simulate scene=S.json engine=exact|solver|pymunk|pymunk_naive out=T.json [steps=N] [substeps=K]
defaults:
  - no_run_folder
  - _self_

scene: ???       # a scene file (.json), or one scene a line (.jsonl)
engine: ???      # exact | solver | pymunk | pymunk_naive
out: ???         # the trajectory file (.json for one scene, .jsonl in the scenes' order)
steps: null      # frames to roll out; null: each scene's "steps", else 50
substeps: null   # pymunk engines only: steps per frame; null: the engine's default (100)

# @package _global_
# python -m pignn.predict scene=S.json [checkpoint=PATH] out=T.json [gif=A.gif] [steps=N] [device=cpu|cuda]
defaults:
  - no_run_folder
  - _self_

scene: ???        # a scene file (.json), or one scene a line (.jsonl)
out: ???          # the trajectory file (.json for one scene, .jsonl in the scenes' order)
checkpoint: null  # a .ckpt from a training run; null: the checkpoint shipped with pignn
steps: null       # frames to roll out; null: each scene's "steps", else 50
gif: null         # also draw the first scene's rollout as an animated GIF
device: cpu       # where the model runs (cuda for a GPU)

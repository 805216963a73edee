# @package _global_
# python -m pignn.identify.evaluate [scenes=K] [seed=S] [methods=[naive,fit]] [out=R.md] [figures=DIR] ...
# null: the default the usage names (the suite and the fit's budget: conf/identify.yaml)
defaults:
  - no_run_folder
  - _self_

scenes: null       # scenes per body count
seed: null         # another draw of the suite
methods: null      # a list of rows; null: every one
out: null          # also write the table (markdown) here
figures: null      # also draw the figures into this folder
checkpoint: null   # the identify checkpoint of the learned rows
refine: null       # LM iterations of the learned_refine row
rotations: null    # the learned rows' looks a pass (conf/identify.yaml)
screen: null       # the fit row's budget
starts: null
iterations: null

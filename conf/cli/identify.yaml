# @package _global_
# python -m pignn.identify observed=O.jsonl out=F.jsonl [steps=40] [method=learned|fit] ...
# null: the default of pignn.identify(...) (the fit's budget: conf/identify.yaml, the room's settings)
defaults:
  - no_run_folder
  - _self_

observed: ???      # an observation file (.json), or one a line (.jsonl)
out: ???           # one estimate a line (.json for one observation)
steps: null        # frames to forecast past frame H (40)
method: null       # learned (the default) | fit
checkpoint: null   # method=learned: an identify checkpoint (pignn/pretrained/identify.ckpt)
refine: null       # method=learned: Levenberg–Marquardt iterations from the learned guess (0)
rotations: null    # method=learned: each pass averaged over the window turned by 2πk/K (conf/identify.yaml: 8)
screen: null       # method=fit: guesses costed
starts: null       # method=fit: the best guesses LM starts from
iterations: null   # method=fit: LM iterations per start

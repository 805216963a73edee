# @package _global_
# python -m pignn.train +experiment=identify_pass2 identify.first_passes=PASS1.ckpt threads=1
# The second pass of pignn/pretrained/identify.ckpt (docs/identify.md): the passes of first_passes
# (the best epoch of +experiment=identify) run first, frozen; this pass reads the features rebuilt
# around their estimate (by how much it misses the observed frames, above all) and corrects it.
# The first pass's windows (the same seed) and as many again, made around that estimate: 120,000
# scored higher than the first pass's 60,000 on the dev draw (docs/identify.md).
defaults:
  - identify
  - _self_
name: identify_pass2
identify:
  passes_before: 1         # identify.first_passes= must name a checkpoint of one pass
  n_train: 120000

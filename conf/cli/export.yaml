# @package _global_
# python -m pignn.export checkpoint=A.ckpt|[A.ckpt,B.ckpt,...] out=C.ckpt [correction=true|false]
defaults:
  - no_run_folder
  - _self_

checkpoint: ???    # a training checkpoint, or a list of checkpoints of one architecture to average
out: ???           # the inference checkpoint to write (.ckpt); never one of the inputs
correction: null   # hybrid checkpoints only: whether the exported model runs its correction; null: as trained

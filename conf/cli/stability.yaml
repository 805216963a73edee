# @package _global_
# python -m pignn.stability [checkpoint=PATH] [frames=N] [scenes=N] [bodies=N] [seed=N] [correction=false]
defaults:
  - no_run_folder
  - _self_

checkpoint: null   # a .ckpt from a training run; null: the checkpoint shipped with pignn
frames: 2000       # frames per rollout: 40x the training horizon
scenes: 32         # scenes rolled out, one batch
bodies: 5          # disks per scene
seed: 0            # the scene draw
restitution: 1.0   # every scene's e (1: elastic, where any drift is the model's)
layout: box        # box: 5 disks in a 10 m box; aimed: free space, aimed to collide
correction: null   # false: the prior alone, no learned correction (model.prior=true); true: with it; null: as the checkpoint says
device: cpu        # where the model runs

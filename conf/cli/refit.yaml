# @package _global_
# python -m pignn.refit checkpoint=A.ckpt out=B.ckpt [rounds=N] [scenes=N] [scenes_from=suites|training|both] [steps=N] [lr=X] [batch=N] [seed=N]
defaults:
  - no_run_folder
  - _self_

checkpoint: ???    # a checkpoint of a bounded learned response (model.kinematics=events)
out: ???           # the inference checkpoint to write (.ckpt); never the one read
rounds: 3          # record-and-fit rounds, each from the model the last one left
scenes: 3600       # scenes rolled out a round, an equal share from each suite (half as many more held out)
scenes_from: suites  # suites: the DESIGN §6 suites below, from streams no suite scores from; training: the checkpoint's data; both: half of each
suites: [rough_aimed, rough_pileup_8, rough_pileup_10, rough_pileup_20, rough_box, aimed, pileup_20, box_elastic, crowded_box]
frames: null       # frames each fitted scene is rolled out; null: its own (the suites': 50)
steps: 6000        # Adam steps a round
lr: 1.0e-4         # the first step's learning rate (cosine to 0 over a round)
batch: 2048        # contacts a step
seed: 0            # the scene draws and the minibatches
noise: null        # σ of the training noise at the bounds; null: the checkpoint's loss.response_noise
threads: null      # torch CPU threads; null: torch's default

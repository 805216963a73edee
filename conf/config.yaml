# pignn main configuration: python -m pignn.train [+experiment=NAME] [key=value ...]
defaults:
  - data: default
  - graph: contact
  - model: default
  - loss: default
  - optim: default
  - trainer: default
  - callbacks: default
  - logger: tensorboard
  - _self_

seed: 0
ckpt_path: null          # resume: ckpt_path=outputs/.../checkpoints/last.ckpt
init_from: null          # fine-tune: a checkpoint's weights, this run's optimiser and schedule
name: main               # shown in reports and TensorBoard
threads: 1               # torch threads per run: the graphs are small, and on a shared 2-core machine a second
                         # thread mostly waits (seen here, not benchmarked: 0.3 training steps/s with torch's
                         # default beside another job, 20 with 1); null = torch's default
eval:
  rollout_scenes: 64     # validation scenes rolled out every epoch for the §6 metrics
  figure_scene: 0        # the fixed validation scene drawn to TensorBoard each epoch

hydra:
  run:
    dir: outputs/${hydra.job.name}/${name}_${now:%Y-%m-%d_%H-%M-%S}
  sweep:
    dir: outputs/multirun/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.num}_${hydra.job.override_dirname}
  job:
    chdir: false
    config:
      override_dirname:
        exclude_keys: [hydra.launcher.n_jobs, data.root, threads]

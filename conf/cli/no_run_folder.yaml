# @package _global_
# The key=value commands (conf/cli/*.yaml) write the files they are told to and nothing else: no run
# folder, no .hydra/ copy of the config, no log file; they run in the caller's folder.
defaults:
  - override /hydra/job_logging: none
  - override /hydra/hydra_logging: none

hydra:
  run:
    dir: .
  output_subdir: null
  job:
    chdir: false

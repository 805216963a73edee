# The default dataset's test split (conf/data/default.yaml: the main job's 500 pymunk scenes of 2-5 free elastic
# disks), whatever the checkpoint was trained on: its data config is replaced by the default one.
defaults:
  - /data@_here_: default

# The paper's scale: 50,000 train / 10,000 test scenes of 2-5 bodies.
defaults:
  - default
  - _self_
name: paper
n_train: 50000
n_val: 1000
n_test: 10000

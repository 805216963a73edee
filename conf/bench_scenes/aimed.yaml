# @package _global_
# DESIGN §6 aimed (conf/scene_suites/design.yaml) at N = 5: all disks aimed at one common point near the centre
# (python -m pignn.bench bench_scenes=aimed).
n_bodies: [5]
sampler: ${suites.aimed}  # the suite's distribution; n_bodies above is the bench's

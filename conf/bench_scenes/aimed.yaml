# @package _global_
# DESIGN §6 aimed: 5 disks all aimed at one common point near the centre (python -m pignn.bench bench_scenes=aimed).
n_bodies: [5]
sampler: {layout: aimed}

# @package _global_
# DESIGN §6 pile-ups: N disks in a 3 + 2.2·√N m square, all aimed at its centre; contacts chain
# inside one frame (python -m pignn.bench bench_scenes=pileup).
n_bodies: [20]
sampler: {layout: pileup}

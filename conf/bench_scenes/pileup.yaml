# @package _global_
# DESIGN §6 pile-ups: the aimed generator at N = 20; contacts chain inside one frame
# (python -m pignn.bench bench_scenes=pileup).
n_bodies: [20]
sampler: {layout: aimed}

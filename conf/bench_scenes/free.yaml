# @package _global_
# The paper's setting: free space, bodies aimed to collide (python -m pignn.bench bench_scenes=free).
n_bodies: [5]
sampler: {}

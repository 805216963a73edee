# @package _global_
# The paper's setting (conf/scene_suites/design.yaml free) at N = 5: free space, bodies aimed to collide
# (python -m pignn.bench bench_scenes=free).
n_bodies: [5]
sampler: ${suites.free}  # the suite's distribution; n_bodies above is the bench's

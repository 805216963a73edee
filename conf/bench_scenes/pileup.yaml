# @package _global_
# DESIGN §6 pile-ups (conf/scene_suites/design.yaml pileup_20): the aimed generator at N = 20; contacts chain inside
# one frame (python -m pignn.bench bench_scenes=pileup).
n_bodies: [20]
sampler: ${suites.pileup_20}  # the suite's distribution; n_bodies above is the bench's

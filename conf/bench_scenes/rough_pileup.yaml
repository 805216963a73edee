# @package _global_
# DESIGN §6 rough pile-ups (conf/scene_suites/design.yaml rough_pileup_20): the rough aimed generator at N = 20;
# contacts chain inside one frame, each with friction (python -m pignn.bench bench_scenes=rough_pileup).
n_bodies: [20]
sampler: ${suites.rough_pileup_20}  # the suite's distribution; n_bodies above is the bench's

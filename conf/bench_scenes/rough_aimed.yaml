# @package _global_
# DESIGN §6 rough aimed (conf/scene_suites/design.yaml rough_aimed) at N = 5: the aimed generator with friction
# μ U[0.05, 0.8] and spin ω N(0, (2 rad/s)²), drawn from the suite's own seed stream
# (python -m pignn.bench bench_scenes=rough_aimed).
n_bodies: [5]
sampler: ${suites.rough_aimed}  # the suite's distribution; n_bodies above is the bench's

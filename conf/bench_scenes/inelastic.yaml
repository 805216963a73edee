# @package _global_
# DESIGN §6 inelastic (conf/scene_suites/design.yaml) at N = 5: e 0.5–0.95 (python -m pignn.bench bench_scenes=inelastic).
n_bodies: [5]
sampler: ${suites.inelastic}  # the suite's distribution; n_bodies above is the bench's

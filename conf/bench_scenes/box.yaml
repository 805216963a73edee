# @package _global_
# DESIGN §6 box (conf/scene_suites/design.yaml box_elastic): 5 disks in a 10 m box, elastic (python -m pignn.bench bench_scenes=box).
n_bodies: [5]
sampler: ${suites.box_elastic}  # the suite's distribution; n_bodies above is the bench's

# @package _global_
# DESIGN §6 crowded box (conf/scene_suites/design.yaml): 20 disks, r 0.2–0.45 m, in a 7 m box, e 0.8–1, random
# directions (python -m pignn.bench bench_scenes=crowded_box).
n_bodies: [20]
sampler: ${suites.crowded_box}  # the suite's distribution; n_bodies above is the bench's

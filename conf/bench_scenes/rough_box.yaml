# @package _global_
# DESIGN §6 rough box (conf/scene_suites/design.yaml rough_box): 5 rough disks in a 10 m box, walls with the
# scene's friction (python -m pignn.bench bench_scenes=rough_box).
n_bodies: [5]
sampler: ${suites.rough_box}  # the suite's distribution; n_bodies above is the bench's

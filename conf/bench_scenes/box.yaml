# @package _global_
# DESIGN §6 box: 5 disks in a 10 m box, elastic (python -m pignn.bench bench_scenes=box).
n_bodies: [5]
sampler: {box: [-5.0, -5.0, 5.0, 5.0]}

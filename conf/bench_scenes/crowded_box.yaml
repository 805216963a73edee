# @package _global_
# DESIGN §6 crowded box: 20 disks, r 0.2–0.45 m, in a 7 m box, e 0.8–1, random directions
# (python -m pignn.bench bench_scenes=crowded_box).
n_bodies: [20]
sampler: {box: [-3.5, -3.5, 3.5, 3.5], radius: [0.2, 0.45], restitution: [0.8, 1.0], aim: 0.0}

# @package _global_
# DESIGN §6 inelastic: 5 disks, e 0.5–0.95 (python -m pignn.bench bench_scenes=inelastic).
n_bodies: [5]
sampler: {restitution: [0.5, 0.95]}

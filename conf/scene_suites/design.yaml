# DESIGN §6's scene suites, scored against the exact engine: python -m pignn.evaluate scores them all
# (from stream 7 of its seed: no training split draws from it), and each python -m pignn.bench scene set
# (conf/bench_scenes/) is one of them. Keys are SamplerConfig fields over the model's data ranges (each
# suite sets the ones DESIGN §6 fixes), plus n_scenes and baseline_scenes.
aimed: {layout: aimed, n_bodies: [2, 3, 4, 5], restitution: [1.0, 1.0]}  # DESIGN §6 aimed: the paper's setting at its hardest
free: {n_bodies: [2, 3, 4, 5], restitution: [1.0, 1.0]}                  # most bodies aimed at another body
pileup_8: {layout: aimed, n_bodies: [8], restitution: [1.0, 1.0]}       # the aimed generator at N = 8, 10, 20
pileup_10: {layout: aimed, n_bodies: [10], restitution: [1.0, 1.0]}
pileup_20: {layout: aimed, n_bodies: [20], restitution: [1.0, 1.0]}
bodies_8: {n_bodies: [8], restitution: [1.0, 1.0]}
bodies_10: {n_bodies: [10], restitution: [1.0, 1.0]}
bodies_20: {n_bodies: [20], restitution: [1.0, 1.0]}
bodies_50: {n_bodies: [50], n_scenes: 50, restitution: [1.0, 1.0]}
bodies_100: {n_bodies: [100], n_scenes: 20, restitution: [1.0, 1.0]}
inelastic: {n_bodies: [2, 3, 4, 5], restitution: [0.5, 0.95]}
box_elastic: {box: [-5.0, -5.0, 5.0, 5.0], n_bodies: [5], restitution: [1.0, 1.0]}
box_inelastic: {box: [-5.0, -5.0, 5.0, 5.0], n_bodies: [5], restitution: [0.5, 0.9]}
crowded_box: {box: [-3.5, -3.5, 3.5, 3.5], n_bodies: [20], radius: [0.2, 0.45], restitution: [0.8, 1.0],
              aim: 0.0}                   # 7 m box, random directions

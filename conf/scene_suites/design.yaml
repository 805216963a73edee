# DESIGN §6's scene suites, scored against the exact engine: python -m pignn.evaluate scores them all
# (from stream 7 of its seed: no training split draws from it), and each python -m pignn.bench scene set
# (conf/bench_scenes/) is one of them. Keys are SamplerConfig fields over the model's data ranges (each
# suite sets the ones DESIGN §6 fixes), plus n_scenes, baseline_scenes and stream (scenes drawn from
# [seed, stream] in place of [seed, 7]).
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
# DESIGN §6 rough: the aimed generator with friction and spin (DESIGN §1), μ U[0.05, 0.8] per scene,
# ω N(0, (2 rad/s)²) per disk, e = 1 for 40 % of scenes and U[0.5, 1] otherwise; truth is the exact engine with
# friction. Each draws from a stream of its own, [seed, stream]: not the 7 of the suites above, nor any of
# pignn.data.sampler.STREAMS (the training splits, the probes).
rough_aimed: &rough {layout: aimed, n_bodies: [2, 3, 4, 5], friction: [0.05, 0.8], spin: 2.0,
                     mixture: [{share: 0.4, restitution: [1.0, 1.0]}, {share: 0.6, restitution: [0.5, 1.0]}],
                     stream: 21}
rough_pileup_8: {<<: *rough, n_bodies: [8], stream: 22}    # rough pile-ups: the same at N = 8, 10, 20
rough_pileup_10: {<<: *rough, n_bodies: [10], stream: 23}
rough_pileup_20: {<<: *rough, n_bodies: [20], stream: 24}
rough_box: {<<: *rough, n_bodies: [5], box: [-5.0, -5.0, 5.0, 5.0], stream: 25}  # 5 disks in a 10 m box

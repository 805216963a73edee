# The default dataset: small enough that the main job generates it in seconds.
name: default
root: data               # datasets live in <root>/<name>-<config-hash>/
seed: 0                  # the dataset's own seed (fixed across model seeds, so a sweep shares one cache)
engine: pymunk           # pymunk (corrected settings) | exact
substeps: 100            # pymunk substeps per frame (ignored by exact); 100 puts the truth within ~2 cm of exact at frame 50 (audit)
n_train: 4000
n_val: 200
n_test: 500
n_bodies: [2, 3, 4, 5]
test_n_bodies: null      # null: the same as n_bodies; a list tests on other counts (generalize)
mass: [0.5, 5.0]         # kg
radius: [0.2, 1.0]       # m
speed: [0.5, 3.0]        # m/s
restitution: [1.0, 1.0]  # drawn uniformly per scene
friction: null           # rough disks (DESIGN §1): null (smooth) or [low, high], μ drawn uniformly per scene
spin: 0.0                # rad/s: the std of each disk's ω, drawn N(0, spin²) (0: no spin); DESIGN §6 rough: 2.0
box: null                # null (free space) or [xmin, ymin, xmax, ymax]
box_share: 1.0           # with a box: the share of scenes placed in it (the rest in free space)
pileup_share: 0.0        # share of the free-space scenes drawn as pile-ups (all aimed at one point: chains)
pileup_n_bodies: [8, 10] # body counts of those pile-ups
layout: default          # default (most bodies aimed at another) | aimed (DESIGN §6: all at one common point) | pileup
mixture: null            # null, or a list of {share: S, <field>: value, ...}: each scene drawn from one component,
                         # its fields overriding the ones above (conf/experiment/shipped.yaml)
steps: 50
dt: 0.1                  # s
gen_workers: 2           # generation processes
batch_size: 128          # training windows per batch
unroll: 2                # frames per training window (the unrolled loss)
quiet_share: 0.05        # share of contact-free windows kept for training (models without the contact graph must learn to leave free bodies alone)
loader_workers: 0        # DataLoader workers
workers: null            # old name of gen_workers: still read, with a warning (pignn/data/dataset.py RENAMED_KEYS)
num_workers: null        # old name of loader_workers: the same

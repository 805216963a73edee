# Speed against error (DESIGN §6 "speed"): python -m pignn.bench ['checkpoints=[A.ckpt,B.ckpt]'] [n_scenes=256]
# Cost at scale (graph kinds vs body count and density): python -m pignn.bench suite=scale
# Every method runs on the same seeded scenes; the truth is the exact engine.
defaults:
  - data: default        # the sampler ranges (mass, radius, speed) and dt of the bench scenes
  - graph: contact       # graph and model of the untrained stand-in (no checkpoint found)
  - model: default       # and of the scale suite's network
  - scene_suites@suites: design  # DESIGN §6 suites (conf/scene_suites/): each bench scene set is one of them
  - bench_scenes: free   # aimed | free | pileup | box | crowded_box | inelastic | rough_aimed | rough_pileup | rough_box:
                         # the speed suite's scene set (conf/bench_scenes/); rough sets add a spin accuracy column
  - _self_

suite: speed             # speed | scale | train
seed: 0
threads: 1               # torch.set_num_threads: one CPU core, as the speed target says
device: cpu              # cpu | cuda: where the GNN rows run
gpu: auto                # auto: GNN rows on CUDA as well when a GPU is present; false: never

checkpoints: []          # GNN variants, one row block each (a path whose name holds '=' needs quotes)
shipped: true            # also pignn/pretrained/pignn.ckpt, when it exists
n_scenes: 256            # bench scenes (truth and accuracy over all of them)
steps: 50                # frames of dt
batch_sizes: [1, 64, 1024]   # GNN and constant-velocity batches (scenes replicated past n_scenes)
latency_scenes: 16       # scenes rolled one at a time: the batch-1 rows and the latency
timing_scenes: 64        # scenes of the sequential engine timings (accuracy uses all n_scenes)
repeats: 5               # best of this many timed runs, after one warm-up (the machine may be shared)

engines:                 # name -> engine (exact | solver | pymunk), pymunk preset and substeps per frame
  exact: {engine: exact}
  solver: {engine: solver}   # the batched torch frame solver: one scene at a time, and batched at each batch size > 1
  pymunk-naive-1: {engine: pymunk, preset: naive, substeps: 1}
  pymunk-naive-10: {engine: pymunk, preset: naive, substeps: 10}
  pymunk-naive-100: {engine: pymunk, preset: naive, substeps: 100}
  pymunk-corrected-1: {engine: pymunk, preset: corrected, substeps: 1}
  pymunk-corrected-10: {engine: pymunk, preset: corrected, substeps: 10}
  pymunk-corrected-100: {engine: pymunk, preset: corrected, substeps: 100}
  pymunk-corrected-1000: {engine: pymunk, preset: corrected, substeps: 1000}
prior_alone: true        # also bench each checkpoint with a prior as its prior alone (correction=false: no network runs)

targets:
  scene_seconds: 0.1     # one 5-body scene, 50 frames, one CPU core (50x real time)
  speedup: 5.0           # batched CPU GNN throughput / corrected pymunk of the same accuracy

scale:                   # suite=scale: one LearnedSimulator frame (no grad) per graph kind
  kinds: [contact, radius, full]
  n_bodies: [10, 30, 100, 300, 1000, 3000, 10000]   # one scene of N disks each
  packing: 0.1           # area fraction of the N sweep (the training scenes sit near 0.05)
  density_n: 1000        # bodies of the density sweep
  packings: [0.02, 0.05, 0.1, 0.2, 0.3, 0.4]
  density_kinds: [contact, radius]   # the full graph does not depend on density
  small_scenes: 100      # the per-body reference: 100 scenes of small_n bodies in one batch
  small_n: 10
  target_n: 1000         # per-body cost here within target_ratio x the reference
  target_ratio: 1.5
  max_full_edges: 2.0e5  # skip the full graph above this many directed edges (N=1000 at d=128: ~35 s, ~5 GB)
  radius: [0.3, 0.5]     # m; narrower than the sampler's so that 0.4 packing fits a jittered lattice
  exact_steps: 5         # frames of the exact engine per size (ms per frame = wall / frames)
  repeats: 5             # best of this many (and of at least 1 s of runs) after a warm-up
  parts: [graphs, solver]  # graphs: the GNN graph kinds above; solver: the frame solver at scale
  solver:                # pignn/benches/solver_scale.py: one big scene, solver beside exact and pymunk-100
    frames: 10
    radius: [0.2, 0.4]   # m
    mass: [0.5, 5.0]     # kg
    velocity_sigma: 1.0  # m/s, N(0, σ²) per axis
    crowded_packing: 0.3   # in the box that just encloses the lattice
    sparse_packing: 0.05   # free space
    scenes: [[1000, crowded], [3000, crowded], [10000, sparse]]   # the three scale scenes
    scene_engines: [solver, exact, pymunk-100, hybrid]
    sweep_n: [1000, 3000, 10000, 30000]   # crowded and sparse: the fitted exponent
    sweep_engines: [solver, exact]
    peak_n: 100000       # sparse: peak RSS
    max_rss_mb: 8000
    small_scenes: 100    # the per-body reference: this many sparse scenes of small_n disks, one solver batch
    small_n: 10
    target_ratio: 1.5    # 1,000 sparse disks cost at most this × per body
    max_exponent: 1.1    # time ∝ N^k over the crowded sweep: k at most this
    pymunk_substeps: 100
    repeats: 5           # best of this many runs (best of 3 once read pymunk-100 40 % slow at 1,000 crowded disks)
    long_s: 5.0          # s; one run past this is enough
    compiled:            # the compiled path (solver) beside the torch path and pymunk-100, side by side
      paired_engines: [solver, solver-torch, pymunk-100]   # the three scenes again, round-robin in one child
      ratio_targets: [[1000, crowded, 0.33], [3000, crowded, 0.25], [10000, sparse, 0.05]]   # × pymunk-100's time
      aimed_scenes: 1020   # one batch of aimed scenes (0: no such row)
      aimed_n: 5
      aimed_frames: 50     # the horizon T of DESIGN §1
      aimed_engines: [solver, solver-torch, pymunk-100]
      aimed_pymunk_scenes: 64   # pymunk runs one scene at a time: its scene-frames/s from this many
      aimed_target: 2.0e6  # scene-frames/s

hydra:
  run:
    dir: outputs/bench/${suite}_${now:%Y-%m-%d_%H-%M-%S}
  job:
    chdir: false

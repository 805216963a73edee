# The identify room's settings (pignn/identify/config.py): the fit's budget and the held-out
# observed suite. The same numbers serve pignn.identify(...), its command (python -m pignn.identify
# ... [screen=K] [starts=K] [iterations=K], conf/cli/identify.yaml) and the evaluation.
fit:
  screen: 256  # seeded random (masses, e) guesses, each costed by one or two engine runs (≈ 1 ms each)
  starts: 8  # the lowest-cost guesses that LM starts from, in lockstep (dev draw seed=2000, 15 scenes: accuracy
  # at σ = 0 / 0.01 was 0.968 / 0.943 with 4 starts and 128 screened, 1.000 / 0.910 with 8 and 256)
  iterations: 25  # Levenberg–Marquardt iterations per start (each: one Jacobian, a few engine runs)
  tol: 1.0e-10  # stop a start when its cost falls by less than this share in one iteration
  seed: 0  # the starts' random stream
learned:  # method=learned
  rotations: 8  # each pass's output averaged over the window turned by 2πk/8 (exactly equivariant to those
  # turns); dev draw seed=2000, learned guess at σ = 0 / 0.005 / 0.01 / 0.02: 0.946 / 0.897 / 0.826 / 0.716
  # with 8, 0.938 / 0.888 / 0.822 / 0.716 with 4, 0.927 / 0.895 / 0.822 / 0.705 with 1
refine:  # refine=K of method=learned: K LM iterations from the learned guess, every window side by side
  gate: 3.0  # the refined guess is kept where its cost is at most gate · M σ̂² (the noise's expected cost: M
  # residuals, σ̂ the window's noise), else the learned guess stands; dev draw seed=2000, K = 5, no restarts:
  # 0.967 / 0.923 / 0.874 / 0.728 at σ = 0 / 0.005 / 0.01 / 0.02 with gate 3, 0.958 / 0.902 / 0.862 / 0.704 with none
  noise_floor: 1.0e-3  # m: the σ̂ the gate assumes at least (noise-free windows still carry contact-time round-off)
  retry: 1.3  # where the refined guess ends above retry · M σ̂², screened restarts are refined beside it
  screen: 128  # seeded (masses, e) draws, each with three states at frame H, all costed in one batched solver run
  starts: 4  # the lowest-cost of them refined beside the learned guess (dev draw, K = 5: 0.977 / 0.935 / 0.899 / 0.753)
  seed: 0
suite:  # the held-out observed suite (DESIGN §6 "observed")
  n_bodies: [2, 3, 5]
  scenes_per_count: 20
  window: 10  # H: frames 0..H are observed
  steps: 40  # forecast frames scored
  noise: [0.0, 0.005, 0.01, 0.02]  # σ in m
  seed: 1000  # held out: tests and tuning (evaluate seed=2000) use other seeds

# The identify room's settings (pignn/identify/config.py): the fit's budget (issue 18) and the held-out
# observed suite. The same numbers serve pignn.identify(...), its command (python -m pignn.identify
# ... [screen=K] [starts=K] [iterations=K], conf/cli/identify.yaml) and the evaluation.
fit:
  screen: 256  # seeded random (masses, e) guesses, each costed by one or two engine runs (≈ 1 ms each)
  starts: 8  # the lowest-cost guesses that LM starts from, in lockstep (dev draw seed=2000, 15 scenes: accuracy
  # at σ = 0 / 0.01 was 0.968 / 0.943 with 4 starts and 128 screened, 1.000 / 0.910 with 8 and 256)
  iterations: 25  # Levenberg–Marquardt iterations per start (each: one Jacobian, a few engine runs)
  tol: 1.0e-10  # stop a start when its cost falls by less than this share in one iteration
  seed: 0  # the starts' random stream
suite:  # the held-out observed suite (DESIGN §6 "observed")
  n_bodies: [2, 3, 5]
  scenes_per_count: 20
  window: 10  # H: frames 0..H are observed
  steps: 40  # forecast frames scored
  noise: [0.0, 0.005, 0.01, 0.02]  # σ in m
  seed: 1000  # held out: tests and tuning (evaluate seed=2000) use other seeds

"""Benches room, the top floor: what drives models and engines and scores them.

``evaluate`` (checkpoints on the DESIGN §6 suites), ``run_report`` (a training run's report, handed to
training by ``pignn.train``), ``baselines``, ``bench`` (speed against error), ``scale_bench`` and
``solver_scale`` (cost at scale, measured as ``measuring`` says), ``train_bench`` (training throughput),
``audit`` (the simulators against each other) and ``stability`` (long rollouts). The entry points
(``python -m pignn.evaluate`` ...) are thin Hydra apps over these.
"""

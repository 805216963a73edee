"""Reports and benchmarks that drive training or read its runs: the room above ``training/``.

``run_report`` writes a training run's report.md (``pignn.train`` hands it to the run);
``train_bench`` times a training step of each model variant (``pignn.bench suite=train``).
The metrics, figures and markdown helpers they use stay below training, in ``pignn.eval``.
"""

"""Evaluation room: the metrics of DESIGN §6 (``metrics``), baselines, figures and report writing.

Training uses the metrics and figures, so this room stands below ``pignn.training``; what drives
training or reads its runs (the run report, the training bench) stands above it, in ``pignn.reports``.
Import the submodules directly (``from pignn.eval.metrics import aggregate``); this package
imports nothing itself, so that ``pignn.eval.audit`` does not pull in torch or matplotlib.
"""

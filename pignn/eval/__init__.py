"""Evaluation room: the metrics of DESIGN §6 (``metrics``), baselines, figures and reports.

Import the submodules directly (``from pignn.eval.metrics import aggregate``); this package
imports nothing itself, so that ``pignn.eval.audit`` does not pull in torch or matplotlib.
"""

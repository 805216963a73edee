"""Reports room: a run's ``report.md`` (metric tables by scene group, figures, extra sections, the
definitions) and ``metrics.json``, both written atomically (``report``).

It reads the thresholds from ``pignn.metrics`` and stands below training, which writes metrics.json;
what fills a report (the training run's report, the evaluation) is a bench, in ``pignn.benches``.
"""

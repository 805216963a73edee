"""Metrics room: DESIGN §6 defined once (``scores``), the physics rates by horizon (``horizon``) and the
figures, each a function of scenes, trajectories or metrics (``figures``).

It stands below training (training logs these metrics and draws these figures each epoch) and imports
no bench and no report. Import the submodules directly (``from pignn.metrics.scores import aggregate``).
"""

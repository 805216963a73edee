"""Observed scenes (DESIGN §1, §7): infer masses and restitution from noisy positions, then forecast.

    from pignn import identify
    est = identify({"radii": [...], "observed": [[[x, y], ...], ...]}, steps=40)
    est.masses, est.restitution, est.positions

``python -m pignn.identify observed=O.jsonl out=F.jsonl`` is the same from the command line.
The name is both this package and the API function (``cli.callable_module.make_callable``).
The room uses the physics room; physics and model know nothing of it.
"""
from pignn.cli.callable_module import make_callable

from .api import identify
from .estimate import Estimate
from .observation import Observation, read_observations

__all__ = ["identify", "Estimate", "Observation", "read_observations"]

make_callable(__name__, identify)

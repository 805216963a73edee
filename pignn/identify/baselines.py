"""The baselines of the observed-scene table, each an :class:`Estimate` from the window alone (or with the truth):

- ``naive``: a two-frame finite-difference velocity, m ∝ r², e = 1;
- ``true_fd``: the true m and e, the finite-difference velocity;
- ``true_line``: the true m and e, a line through each disk's last contact-free frames.

The naive baseline reads its groups from the contacts seen in the window (``starts.seen_contacts``);
the two that are handed the true masses report them all, as one group.
"""
from __future__ import annotations

import numpy as np

from .estimate import Estimate, with_parameters
from .observation import Observation
from .starts import finite_difference, last_line_state, seen_contacts


def naive(obs: Observation, steps: int) -> Estimate:
    pos, vel = finite_difference(obs)
    return with_parameters(obs, pos, vel, obs.radii**2, 1.0, steps, seen_contacts(obs))


def true_fd(obs: Observation, steps: int, masses: np.ndarray, restitution: float) -> Estimate:
    pos, vel = finite_difference(obs)
    return with_parameters(obs, pos, vel, masses, restitution, steps, None)


def true_line(obs: Observation, steps: int, masses: np.ndarray, restitution: float) -> Estimate:
    pos, vel = last_line_state(obs)
    return with_parameters(obs, pos, vel, masses, restitution, steps, None)

"""The torch contact kernel: when two disks (or a disk and a wall) touch, and what a contact hands
to a response. The frame solver's event loop (``event_loop.py``) and ``frame_solver.py`` share it;
``exact.py`` states the same facts in NumPy on purpose (the independent reference), and
``tests/physics/test_twins.py`` holds the two together.
"""
from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor

from .neighbours import dot, safe_norm

APPROACH_TOL = 1e-10  # m/s, as in the exact engine: slower normal approach is no approach


def contact_time(dp: Tensor, dv: Tensor, sigma: Tensor) -> Tensor:
    """Time (s) until ``|dp + dv t| = sigma``; inf for pairs not approaching. Torch twin of
    ``exact.contact_times`` (the tests hold the two together): 0 for pairs already touching
    or overlapping and approaching; the discriminant ``|dv|² σ² − (dp × dv)²`` has no cancellation.
    """
    dist = torch.hypot(dp[:, 0], dp[:, 1])
    b = dot(dp, dv)
    a = dot(dv, dv)
    cross = dp[:, 0] * dv[:, 1] - dp[:, 1] * dv[:, 0]
    disc = a * sigma**2 - cross**2
    c = (dist - sigma) * (dist + sigma)
    hit = (b < -APPROACH_TOL * dist) & ((disc >= 0) | (c <= 0))
    # every branch torch.where leaves out still gets a finite value, so no NaN reaches a gradient
    root = torch.where(disc > 0, torch.where(disc > 0, disc, torch.ones_like(disc)).sqrt(), torch.zeros_like(disc))
    denom = torch.where(hit, root - b, torch.ones_like(b))
    t = torch.where(c <= 0, torch.zeros_like(c), c / denom)  # the smaller root, in its stable form
    return torch.where(hit, t, torch.full_like(t, torch.inf))


def wall_time(pos: Tensor, vel: Tensor, radius: Tensor, box: Tensor) -> Tensor:
    """Time (s) until each disk touches each wall of its box, (M, 4) for xmin, ymin, xmax, ymax;
    inf where it does not move at that wall or has no box (NaN row). Twin of ``exact.wall_times``."""
    lo, hi = box[:, :2] + radius[:, None], box[:, 2:] - radius[:, None]
    inf = torch.full_like(pos, torch.inf)
    to_lo, to_hi = vel < -APPROACH_TOL, vel > APPROACH_TOL
    moving = torch.where(to_lo | to_hi, vel, torch.ones_like(vel))  # no 1/0 in a branch left out
    t_lo = torch.where(to_lo, ((lo - pos) / moving).clamp_min(0.0), inf)
    t_hi = torch.where(to_hi, ((hi - pos) / moving).clamp_min(0.0), inf)
    t = torch.cat([t_lo, t_hi], dim=1)
    return torch.where(torch.isnan(t), torch.inf, t)  # NaN: a free-space body (no box)


def pair_impulse(dp: Tensor, dv: Tensor, m_r: Tensor, restitution: Tensor) -> Tensor:
    """Paper eq. 4 at contact: the impulse on body j (−it on i), (P, 2); dp = p_j − p_i, dv = v_j − v_i."""
    n = dp / safe_norm(dp).clamp_min(1e-300)[:, None]
    return (-(1.0 + restitution) * m_r * dot(dv, n))[:, None] * n


# Unit normal from each wall into the box, sides 0..3 = xmin, ymin, xmax, ymax.
WALL_NORMALS = ((1.0, 0.0), (0.0, 1.0), (-1.0, 0.0), (0.0, -1.0))


@dataclass
class Contacts:
    """The contacts a loop iteration resolves, (K,) each, handed to a ``response`` in one call.

    normal (K, 2) unit, from the first body to the second; rel_vel (K, 2) = v_second − v_first at
    contact (approaching: rel_vel · normal < 0); m_first, m_second, restitution (K,); first,
    second (K,) body indices, first = −1 for a wall (infinite mass: m_first = inf); scene (K,).
    A response returns the impulse on the second body (K, 2) (−it on the first), so the pair's
    momentum is conserved whatever it returns.
    """

    normal: Tensor
    rel_vel: Tensor
    m_first: Tensor
    m_second: Tensor
    restitution: Tensor
    first: Tensor
    second: Tensor
    scene: Tensor

    @property
    def is_wall(self) -> Tensor:
        return self.first < 0

    @property
    def reduced_mass(self) -> Tensor:
        """m_r = m₁m₂/(m₁+m₂), written so that a wall (m₁ = inf) gives m₂."""
        return self.m_second / (1.0 + self.m_second / self.m_first)


def eq4_response(c: Contacts) -> Tensor:
    """Paper eq. 4, J = −(1+e) m_r (u·n) n: the hard-disk answer, and the solver's default."""
    return (-(1.0 + c.restitution) * c.reduced_mass * dot(c.rel_vel, c.normal))[:, None] * c.normal

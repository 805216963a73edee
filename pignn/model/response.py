"""The learned collision response: what comes out of one contact, decided by the network.

The frame solver (``physics/frame_solver.py``) finds each contact of a frame in time order
and hands it over as :class:`~pignn.physics.frame_solver.Contacts`; this module answers with
the impulse. Everything the answer depends on is learned: the map from the approach, e and
the masses to the outgoing relative velocity. What stays structure is units and conservation:

    n, t          the contact normal (first → second body) and its perpendicular
    u = v₂ − v₁   relative velocity; a = −u·n > 0 the normal approach speed (the unit)
    x             [u·n/|u|, |u·t|/|u|, e, 4 m_r/(m₁+m₂), wall] and the two bodies' context
    (g, τ)        = MLP(x)                        g ≥ 0 (softplus), τ free
    u'            = g a n + (u·t + τ a s) t       s = sign(u·t): mirror-symmetric by construction
    J             = m_r (u' − u)                  on the second body, −J on the first

so total momentum is conserved to round-off for any weights, swapping the two bodies gives the
same contact, and a wall is the same map with m₁ = ∞ (4 m_r/(m₁+m₂) = 0, m_r = m₂). Hard disks
have g = e and τ = 0; nothing in here knows that: e enters only as an input.

The context of each body is its embedding from the graph network (``network.EncodeProcess``)
over the frame's contact graph, computed once per frame; a body with no edge has none (zeros),
and a wall has a learned embedding of its own.
"""
from __future__ import annotations

import torch
from torch import Tensor, nn

from ..physics.frame_solver import Contacts
from ..physics.neighbours import dot

CONTACT_DIM = 5  # the pair-frame features x above, without the context
MIN_APPROACH = 1e-12  # m/s: the unit a is never 0 (a contact only fires while approaching)


def pair_frame_features(c: Contacts) -> tuple[Tensor, Tensor, Tensor, Tensor]:
    """x (K, 5) float64, the tangent t (K, 2), the approach speed a (K,) and s = sign(u·t) (K,)."""
    n, u = c.normal, c.rel_vel
    t = torch.stack([-n[:, 1], n[:, 0]], dim=1)
    u_n, u_t = dot(u, n), dot(u, t)
    speed = torch.hypot(u_n, u_t).clamp_min(MIN_APPROACH)
    approach = (-u_n).clamp_min(MIN_APPROACH)
    sign = torch.where(u_t < 0, -torch.ones_like(u_t), torch.ones_like(u_t))
    share = 4.0 * c.reduced_mass / (c.m_first + c.m_second)  # 1 for equal masses, 0 against a wall
    share = torch.where(c.is_wall, torch.zeros_like(share), share)
    x = torch.stack([u_n / speed, u_t.abs() / speed, c.restitution, share, c.is_wall.to(u.dtype)], dim=1)
    return x, t, approach, sign


class ContactResponse(nn.Module):
    """Contacts (K) + per-body context (N, H) → impulse on each contact's second body (K, 2), float64."""

    def __init__(self, hidden: int = 128, context: int = 128):
        super().__init__()
        self.context = context
        self.wall = nn.Parameter(torch.zeros(context))
        self.head = nn.Sequential(nn.Linear(CONTACT_DIM + 2 * context, hidden), nn.SiLU(),
                                  nn.Linear(hidden, hidden), nn.SiLU(), nn.Linear(hidden, 2))

    def forward(self, c: Contacts, h: Tensor | None) -> Tensor:
        x, t, approach, sign = pair_frame_features(c)
        ctx = self._context(c, h, len(x), x.device)
        out = self.head(torch.cat([x.float(), ctx], dim=1)).double()
        g, tau = nn.functional.softplus(out[:, 0]), out[:, 1]
        u = c.rel_vel
        u_out = (g * approach)[:, None] * c.normal + (dot(u, t) + tau * approach * sign)[:, None] * t
        return c.reduced_mass[:, None] * (u_out - u)

    def _context(self, c: Contacts, h: Tensor | None, k: int, device) -> Tensor:
        """[h₁ + h₂, h₁ ⊙ h₂] (K, 2H), symmetric in the two bodies; zeros without a graph."""
        if h is None or self.context == 0:
            return torch.zeros(k, 2 * self.context, device=device)
        h2 = h.index_select(0, c.second)
        h1 = torch.where(c.is_wall[:, None], self.wall.expand(k, -1), h.index_select(0, c.first.clamp_min(0)))
        return torch.cat([h1 + h2, h1 * h2], dim=1)

"""Decoders: embeddings → velocity change Δv and position correction per body (float64).

``impulse`` (default, physics-structured): each undirected pair (i, j) emits
    J_ij = m_r · s · (a n + b tan),   C_ij = −t* J_ij + m_r · s · dt · (c n + d tan)
with (a, b, c, d) = MLP(h_i + h_j, e_ij + e_ji) — symmetric in (i, j), so the
physical impulse does not depend on which body is called i — and s the fitted
velocity scale. Body j takes +J/m_j, body i takes −J/m_i (a wall ghost has
1/m = 0 and takes nothing), so Σ m Δv = 0 to round-off whatever the weights.
C is the position correction for a contact mid-frame: with one contact at t*,
p(dt) = p + v' dt − t* Δv exactly, which is the −t* J prior; (c, d) learn the
rest (several contacts in one frame, t* off). It is applied as ±C/m like J, so
the centre of mass moves exactly as ballistic: Σ m Δp = 0.

The learned part is gated by the same contact test (``gate``, on with the prior): a pair
that does not touch inside the frame gets exactly zero impulse — measured, an ungated
residual put small spurious impulses on near misses and cost accuracy on larger scenes
(20 bodies: 0.964 ungated, 0.973 gated, same weights).

With ``prior=True`` the impulse starts from the paper's eq. 4 at the predicted
contact, J₀ = −(1+e) m_r (dv·n) n for a pair whose swept disks touch inside the
frame (gap at t* ≈ 0 and approaching), and the MLP learns only the correction
(several contacts in one frame, the engine's own contact timing). J₀ has the same
±1/m structure, so momentum stays exact; pairs that do not touch get no prior.

``node`` (the paper's): Δv_i = s · MLP(h_i)[:2] and Δp_i = s dt MLP(h_i)[2:], in the
global frame. With invariant features this is NOT rotation-equivariant (a rotated
scene gives the same, unrotated Δv) and it does not conserve momentum: it is the
ablation baseline, kept as the paper defines it.
"""
from __future__ import annotations

import torch
from torch import Tensor, nn

from ..graphs.features import PairFrame
from .layers import mlp


PRIOR_GAP_TOL = 1e-9  # relative to r_i + r_j: a gap at t* below this is a contact inside the frame


PRIOR_PASSES = 20  # sweeps over the shared contacts of one frame (a light disk squeezed needs several)
APPROACH_TOL = 1e-10  # m/s: slower normal approach is no approach (as in the exact engine)


@torch.no_grad()  # the prior has no weights; the network's residual carries the gradient
def contact_mask(frame: PairFrame) -> Tensor:
    """(P,) bool: the pair's swept disks touch inside the frame while approaching."""
    return (frame.gap_star <= PRIOR_GAP_TOL * frame.R) & (frame.dvn < 0)


def analytic_impulse(frame: PairFrame, i: Tensor, j: Tensor, inv_mass: Tensor, restitution: Tensor) -> Tensor:
    """Paper eq. 4 at the predicted contact, on body j of each pair (P, 2); 0 for pairs that miss.

    Pairs whose swept disks touch inside the frame get J = −(1+e) m_r (dv·n) n. Where one
    body touches several partners in the same frame, the impulses are applied one pair at a
    time in order of contact time t*, each from the velocities the earlier ones left, and
    repeated until no pair approaches — sequential impulses, as an event-driven solver would
    order them (applied together from the same pre-contact velocities they can double the
    energy of a three-body hit).
    """
    hit = contact_mask(frame)
    inv_i, inv_j = inv_mass[i], inv_mass[j]
    m_r = 1.0 / (inv_i + inv_j)
    # a wall ghost mirrors its body, so a wall pair's dv·n is twice the body's approach speed
    approach = torch.where((inv_i == 0) | (inv_j == 0), 0.5 * frame.dvn, frame.dvn)
    size = torch.where(hit, -(1.0 + restitution) * m_r * approach, torch.zeros_like(m_r))
    count = torch.zeros(len(inv_mass), dtype=torch.long, device=i.device)
    count.index_add_(0, i[hit], torch.ones_like(i[hit]))
    count.index_add_(0, j[hit], torch.ones_like(j[hit]))
    count[inv_mass == 0] = 0  # a wall ghost never moves: sharing it couples nothing
    shared = hit & ((count[i] > 1) | (count[j] > 1))
    if shared.any():
        size = torch.where(shared, torch.zeros_like(size), size)
        _resolve_in_order(size, shared, frame, approach, i, j, inv_mass, m_r, restitution)
    return size[:, None] * frame.n


def _resolve_in_order(size, shared, frame, approach, i, j, inv_mass, m_r, restitution) -> None:
    """Sequential impulses for the pairs that share a body (rare: a Python loop over them).

    A ghost's own Δv stays 0 here: its mirrored velocity change is already counted by taking
    half the pair's dv·n (``approach``) against the body's full Δv."""
    order = torch.nonzero(shared).flatten()
    order = order[torch.argsort(frame.t_star[order])].tolist()
    dv = torch.zeros(len(inv_mass), 2, dtype=size.dtype, device=size.device)
    for _ in range(PRIOR_PASSES):
        moved = False
        for k in order:
            n = frame.n[k]
            vn = approach[k] + ((dv[j[k]] - dv[i[k]]) * n).sum()
            if vn < -APPROACH_TOL:
                dj = -(1.0 + restitution[k]) * m_r[k] * vn
                size[k] += dj
                dv[j[k]] += dj * inv_mass[j[k]] * n
                dv[i[k]] -= dj * inv_mass[i[k]] * n
                moved = True
        if not moved:
            break


class ImpulseDecoder(nn.Module):
    """h (N', H), e (2P, H) in the builders' layout, pairs (2, P) → Δv (N', 2), Δp (N', 2), J (P, 2)."""

    def __init__(self, hidden: int, prior: bool = False, gate: bool = True):
        super().__init__()
        self.mlp = mlp(2 * hidden, hidden, 4)
        self.prior = prior
        self.gate = prior and gate  # with the prior: correct real contacts only, never invent one
        if prior:  # start as the pure prior: training then learns corrections from zero
            nn.init.zeros_(self.mlp[-1].weight)
            nn.init.zeros_(self.mlp[-1].bias)

    def coefficients(self, h: Tensor, e: Tensor, pairs: Tensor, frame: PairFrame) -> Tensor:
        """(a, b, c, d) per undirected pair, (P, 4) float64; symmetric in (i, j)."""
        i, j = pairs
        p = pairs.shape[1]
        return self.mlp(torch.cat([h[i] + h[j], e[:p] + e[p:]], dim=-1)).double()

    def forward(self, h: Tensor, e: Tensor, pairs: Tensor, frame: PairFrame, inv_mass: Tensor,
                vel_scale: Tensor, dt: float, restitution: Tensor | None = None
                ) -> tuple[Tensor, Tensor, Tensor]:
        i, j = pairs
        out = self.coefficients(h, e, pairs, frame)
        if self.gate:  # a near miss or a separating pair keeps exactly the prior's zero impulse
            out = out * contact_mask(frame)[:, None]
        inv_i, inv_j = inv_mass[i], inv_mass[j]
        scale = (vel_scale / (inv_i + inv_j))[:, None]  # m_r · s
        n, tan = frame.n, frame.tan
        impulse = scale * (out[:, :1] * n + out[:, 1:2] * tan)
        if self.prior:
            impulse = impulse + analytic_impulse(frame, i, j, inv_mass, restitution)
        corr = -frame.t_star[:, None] * impulse + scale * dt * (out[:, 2:3] * n + out[:, 3:4] * tan)
        dv = _apply(impulse, i, j, inv_i, inv_j, len(h))
        dp = _apply(corr, i, j, inv_i, inv_j, len(h))
        return dv, dp, impulse


def _apply(vec: Tensor, i: Tensor, j: Tensor, inv_i: Tensor, inv_j: Tensor, n: int) -> Tensor:
    """+vec/m_j on j and −vec/m_i on i, summed per node; (n, 2)."""
    out = vec.new_zeros(n, 2)
    out.index_add_(0, j, vec * inv_j[:, None])
    out.index_add_(0, i, -vec * inv_i[:, None])
    return out


class NodeDecoder(nn.Module):
    """h (N', H) → Δv (N', 2), Δp (N', 2) in the global frame (the paper's decoder)."""

    def __init__(self, hidden: int, prior: bool = False, gate: bool = True):
        super().__init__()
        if prior:
            raise ValueError("model.prior=true needs model.decoder=impulse (the prior is a pair impulse)")
        self.mlp = mlp(hidden, hidden, 4)

    def forward(self, h: Tensor, e: Tensor, pairs: Tensor, frame: PairFrame, inv_mass: Tensor,
                vel_scale: Tensor, dt: float, restitution: Tensor | None = None) -> tuple[Tensor, Tensor, None]:
        out = self.mlp(h).double()
        return vel_scale * out[:, :2], vel_scale * dt * out[:, 2:], None


DECODERS = {"impulse": ImpulseDecoder, "node": NodeDecoder}

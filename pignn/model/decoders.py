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

With ``prior=True`` the impulse starts from the frame solver's answer: every contact
inside the frame, chains included, resolved in time order with paper eq. 4
(physics/frame_solver.py), handed in as a :class:`PairPrior` — its total impulse J₀ and
position shift C₀ per pair. The MLP learns only the correction (what the training truth
does that hard disks do not: pymunk's soft, late contacts), applied with the same ±1/m
structure, so momentum stays exact:
    J = J₀ + m_r s (a n + b tan),   C = C₀ − t₀ (J − J₀) + m_r s dt (c n + d tan)
with t₀ the pair's first contact time. The correction is gated by the solver: a pair that
did not touch inside the frame gets exactly zero impulse (measured before, an ungated
residual put small spurious impulses on near misses and cost accuracy on larger scenes).

``scale="pair"`` replaces the fitted velocity scale s by each pair's own relative speed |dv|
(floored at PAIR_SCALE_FLOOR · s), so the coefficients are dimensionless and O(1) for slow and fast
contacts alike: an elastic head-on contact needs a = −2 cos φ whatever the speed, where with a
global s a 0.5 m/s contact needs a coefficient six times smaller, and as precise in relative terms,
as a 3 m/s one (energy error ∝ relative error of a). It is a choice of units, not eq. 4: the MLP
still has to learn a and b (``+experiment=learned``).

``form="polar"`` (no prior) writes the pair's relative velocity after the frame, u' (u = dv; dv/2
for a wall pair, whose ghost mirrors the body), as a direction and a length. The linear form's
aim = u + s (a n + b tan) gives the direction; a fifth output ℓ gives the length e^ℓ |u|:
    u' = aim · e^ℓ |u| / max(|aim|, κ |u|),   J = m_r (u' − u),   κ = POLAR_CORE.
The pair's kinetic energy in its centre-of-mass frame is ½ m_r |u|², so it is kept exactly when
ℓ = 0 and |aim| ≥ κ|u| (an elastic contact aims at |aim| = |u|): the network has to learn a
constant (ℓ = 0) and a direction, where the linear form needs (a, b) each to ~0.1 % (measured
once: a learned 2-body contact was off by more than 1 % in energy in 9–13 % of
contact frames). Inside
the core |aim| < κ|u| the map is linear in aim, so a head-on contact's u' moves continuously from
u to −u as training carries aim through 0 (a pure direction would jump there, with no gradient on
the way). a = b = ℓ = 0 is J = 0, the zero-initialised start. Still learned, not eq. 4: which
pairs touch, the direction and the speed ratio (e < 1, chains) come from the MLP; momentum stays
exact by the same ±J/m structure. Measured (seed 0, 20 epochs): compliance 0.976 against
0.846 for the linear form, accuracy 0.935 against 0.952 (2 bodies 0.97 against 0.99).

``node`` (the paper's): Δv_i = s · MLP(h_i)[:2] and Δp_i = s dt MLP(h_i)[2:], in the
global frame. With invariant features this is NOT rotation-equivariant (a rotated
scene gives the same, unrotated Δv) and it does not conserve momentum: it is the
ablation baseline, kept as the paper defines it.
"""
from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor, nn

from ..graphs.features import PairFrame
from .layers import mlp

SCALES = ("global", "pair")
FORMS = ("linear", "polar")
POLAR_CORE = 0.5  # κ: |aim| below κ|u| is scaled linearly (module docstring); elastic contacts aim at |u|
POLAR_FLOOR = 1e-12  # m/s: guards |u| of a pair at rest relative to each other
PAIR_SCALE_FLOOR = 1e-3  # × the fitted scale: keeps a pair at rest relative to each other finite


def pair_speed_scale(frame: PairFrame, vel_scale: Tensor) -> Tensor:
    """|dv| of each pair, floored at PAIR_SCALE_FLOOR · s; (P,)."""
    return torch.maximum(frame.speed, PAIR_SCALE_FLOOR * vel_scale)


@dataclass
class PairPrior:
    """The frame solver's answer for each decoder pair (physics/frame_solver.py), float64:
    impulse (P, 2) on pairs[1], shift (P, 2) its position term −Σ t_k J_k, time (P,) the first
    contact time (inf for a pair that did not touch in the frame)."""

    impulse: Tensor
    shift: Tensor
    time: Tensor

    @property
    def touched(self) -> Tensor:
        return torch.isfinite(self.time)


class ImpulseDecoder(nn.Module):
    """h (N', H), e (2P, H) in the builders' layout, pairs (2, P) → Δv (N', 2), Δp (N', 2), J (P, 2)."""

    def __init__(self, hidden: int, prior: bool = False, scale: str = "global", form: str = "linear"):
        super().__init__()
        if form not in FORMS:
            raise ValueError(f"model.impulse_form must be one of {', '.join(FORMS)}, got {form!r}")
        if prior and form != "linear":
            raise ValueError("model.impulse_form=polar needs model.prior=false "
                             "(the prior's correction is linear)")
        self.polar = form == "polar"
        self.mlp = mlp(2 * hidden, hidden, 5 if self.polar else 4)  # polar: (a, b, c, d, ℓ)
        self.prior = prior
        self.pair_scale = _pair_scale(scale)
        if prior or self.polar:  # start as the pure prior, or as J = 0: training learns from zero
            nn.init.zeros_(self.mlp[-1].weight)
            nn.init.zeros_(self.mlp[-1].bias)

    def coefficients(self, h: Tensor, e: Tensor, pairs: Tensor, frame: PairFrame) -> Tensor:
        """(a, b, c, d) per undirected pair, (P, 4) float64; symmetric in (i, j)."""
        i, j = pairs
        p = pairs.shape[1]
        return self.mlp(torch.cat([h[i] + h[j], e[:p] + e[p:]], dim=-1)).double()

    def forward(self, h: Tensor, e: Tensor, pairs: Tensor, frame: PairFrame, inv_mass: Tensor,
                vel_scale: Tensor, dt: float, prior: PairPrior | None = None) -> tuple[Tensor, Tensor, Tensor]:
        i, j = pairs
        out = self.coefficients(h, e, pairs, frame)
        inv_i, inv_j = inv_mass[i], inv_mass[j]
        speed = pair_speed_scale(frame, vel_scale) if self.pair_scale else vel_scale
        scale = (speed / (inv_i + inv_j))[:, None]  # m_r · s
        n, tan = frame.n, frame.tan
        learned_shift = scale * dt * (out[:, 2:3] * n + out[:, 3:4] * tan)
        if self.prior:
            if prior is None:
                raise ValueError("ImpulseDecoder(prior=True) needs the frame solver's PairPrior")
            touched = prior.touched[:, None]
            residual = torch.where(touched, scale * (out[:, :1] * n + out[:, 1:2] * tan), 0.0)
            t0 = torch.where(prior.touched, prior.time, 0.0)[:, None]
            impulse = prior.impulse + residual
            corr = prior.shift - t0 * residual + torch.where(touched, learned_shift, 0.0)
        else:
            impulse = self._polar_impulse(out, frame, speed, inv_i, inv_j) if self.polar \
                else scale * (out[:, :1] * n + out[:, 1:2] * tan)
            corr = -frame.t_star[:, None] * impulse + learned_shift
        dv = _apply(impulse, i, j, inv_i, inv_j, len(h))
        dp = _apply(corr, i, j, inv_i, inv_j, len(h))
        return dv, dp, impulse

    @staticmethod
    def _polar_impulse(out: Tensor, frame: PairFrame, speed: Tensor, inv_i: Tensor,
                       inv_j: Tensor) -> Tensor:
        """J = m_r (u' − u), u' = aim e^ℓ |u| / max(|aim|, κ|u|), aim = u + s (a n + b tan), (a, b, ℓ) =
        out[:, (0, 1, 4)]; see the module docstring."""
        u = frame.dvn[:, None] * frame.n + frame.dvt[:, None] * frame.tan  # dv, rebuilt in the pair frame
        wall = (inv_i == 0) | (inv_j == 0)
        u = torch.where(wall[:, None], 0.5 * u, u)  # the ghost doubles the approach speed
        s = speed[:, None] if speed.dim() else speed
        aim = u + s * (out[:, :1] * frame.n + out[:, 1:2] * frame.tan)
        length = u.norm(dim=1, keepdim=True)
        reach = torch.maximum(aim.norm(dim=1, keepdim=True), POLAR_CORE * length).clamp_min(POLAR_FLOOR)
        after = aim * (out[:, 4:5].exp() * length / reach)
        return (after - u) / (inv_i + inv_j)[:, None]


def _pair_scale(scale: str) -> bool:
    if scale not in SCALES:
        raise ValueError(f"model.impulse_scale must be one of {', '.join(SCALES)}, got {scale!r}")
    return scale == "pair"


def _apply(vec: Tensor, i: Tensor, j: Tensor, inv_i: Tensor, inv_j: Tensor, n: int) -> Tensor:
    """+vec/m_j on j and −vec/m_i on i, summed per node; (n, 2)."""
    out = vec.new_zeros(n, 2)
    out.index_add_(0, j, vec * inv_j[:, None])
    out.index_add_(0, i, -vec * inv_i[:, None])
    return out


class NodeDecoder(nn.Module):
    """h (N', H) → Δv (N', 2), Δp (N', 2) in the global frame (the paper's decoder)."""

    def __init__(self, hidden: int, prior: bool = False, scale: str = "global"):
        super().__init__()
        if prior:
            raise ValueError("model.prior=true needs model.decoder=impulse (the prior is a pair impulse)")
        if _pair_scale(scale):
            raise ValueError("model.impulse_scale=pair needs a pair-frame decoder (impulse or equivariant)")
        self.mlp = mlp(hidden, hidden, 4)

    def forward(self, h: Tensor, e: Tensor, pairs: Tensor, frame: PairFrame, inv_mass: Tensor,
                vel_scale: Tensor, dt: float, prior: PairPrior | None = None) -> tuple[Tensor, Tensor, None]:
        out = self.mlp(h).double()
        return vel_scale * out[:, :2], vel_scale * dt * out[:, 2:], None


DECODERS = {"impulse": ImpulseDecoder, "node": NodeDecoder}


class EquivariantNodeDecoder(nn.Module):
    """Per-node Δv as a sum over the node's edges of learned coefficients × the pair frame.

    For a directed edge j → i (target i), (a, b, c, d) = MLP(h_i, h_j, e_ji), and with
    u_ij the pair frame's normal seen from i (n for i = pairs[0], −n for i = pairs[1]) and
    w_ij = rot90(u_ij):
        Δv_i = s Σ_j (a u_ij + b w_ij),
        Δp_i = Σ_j [−t*_ij s (a u_ij + b w_ij) + s dt (c u_ij + d w_ij)]
    (s the fitted velocity scale; the −t* term is the impulse decoder's mid-frame correction).
    Outputs live in the pair frame, so with invariant features a rotated scene gives a rotated
    Δv; the coefficients of i and j are not tied, so momentum is NOT exact by construction: it
    separates "outputs in the pair frame" from "momentum conserved".

    h (N', H), e (2P, H) in the builders' layout [i→j ..., j→i ...], pairs (2, P) →
    Δv (N', 2), Δp (N', 2) float64, and None (no pair impulse).
    """

    def __init__(self, hidden: int, prior: bool = False, scale: str = "global"):
        super().__init__()
        if prior:
            raise ValueError("model.prior=true needs model.decoder=impulse (the prior is a pair impulse)")
        self.pair_scale = _pair_scale(scale)
        self.mlp = mlp(3 * hidden, hidden, 4)

    def forward(self, h: Tensor, e: Tensor, pairs: Tensor, frame: PairFrame, inv_mass: Tensor,
                vel_scale: Tensor, dt: float, prior: PairPrior | None = None) -> tuple[Tensor, Tensor, None]:
        i, j = pairs
        p = pairs.shape[1]
        target = torch.cat([i, j])  # edge j→i has target i: e[p:]; edge i→j has target j: e[:p]
        source = torch.cat([j, i])
        out = self.mlp(torch.cat([h[target], h[source], torch.cat([e[p:], e[:p]])], dim=-1)).double()
        u = torch.cat([frame.n, -frame.n])  # towards the other body, seen from the target
        w = torch.stack([-u[:, 1], u[:, 0]], dim=1)
        t_star = torch.cat([frame.t_star, frame.t_star])[:, None]
        speed = pair_speed_scale(frame, vel_scale).repeat(2)[:, None] if self.pair_scale else vel_scale
        dv_edge = speed * (out[:, :1] * u + out[:, 1:2] * w)
        dp_edge = -t_star * dv_edge + speed * dt * (out[:, 2:3] * u + out[:, 3:4] * w)
        dv = dv_edge.new_zeros(len(h), 2).index_add_(0, target, dv_edge)
        dp = dv_edge.new_zeros(len(h), 2).index_add_(0, target, dp_edge)
        return dv, dp, None


DECODERS["equivariant"] = EquivariantNodeDecoder

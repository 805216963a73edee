"""Node and edge features, and the physics-informed pair frame (float64 throughout).

Walls are mirror images ("ghosts"): a body that can reach a wall within dt gets
a ghost node — its reflection across that wall, with the reflected velocity and
infinite mass — joined to it by one pair of edges. The body–ghost pair then
goes through exactly the same pair frame, features and impulse head as a
body–body pair: the contact happens when the centre is r from the wall, i.e.
when the body and its ghost (distance 2 × centre-to-wall) touch. The ghost
takes no impulse (1/m = 0), so walls change momentum and pairs do not. The
ghost mirrors the body, so a wall pair's dv·n is twice the approach speed: the
analytic wall impulse is half the pair formula's, which the is_wall feature lets
the network learn (tests/model/test_oracle.py checks both against the exact engine).

Pair frame of an undirected pair (i, j), dp = p_j − p_i, dv = v_j − v_i,
R = r_i + r_j:
    t*  = first contact time along current velocities if it lies in [0, dt] (the contact
          kernel's, the frame solver's own), else the time of closest approach clipped to [0, dt];
    n   = unit(dp + dv t*)   (from i to j: the normal at the predicted contact),
    tan = rot90(n).
Everything expressed in (n, tan) is invariant under rotations and translations.
"""
from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor

from ..physics.contact_kernel import closest_approach, contact_time
from ..physics.neighbours import dot, safe_norm

EPS_LEN = 1e-12  # m; guards unit() when two centres coincide
FEATURE_KINDS = ("invariant", "paper")
NODE_DIM = {"invariant": 5, "paper": 7}
EDGE_DIM = {"invariant": 12, "paper": 4}


@dataclass
class Ghosts:
    """Wall images of the bodies that can reach a wall: K ghosts, appended after the N bodies."""

    body: Tensor  # (K,) long, the body each ghost mirrors
    side: Tensor  # (K,) long, 0..3 = xmin, ymin, xmax, ymax
    pos: Tensor  # (K, 2)
    vel: Tensor  # (K, 2)


def make_ghosts(pos: Tensor, vel: Tensor, batch: Tensor, box: Tensor | None,
                body: Tensor, side: Tensor) -> Ghosts:
    """Reflect ``pos``/``vel`` of ``body`` across wall ``side`` of their scene's box."""
    axis = side % 2
    wall = box[batch[body], side].to(pos.dtype) if len(body) else pos.new_zeros(0)
    gp, gv = pos[body].clone(), vel[body].clone()
    rows = torch.arange(len(body), device=pos.device)
    gp[rows, axis] = 2 * wall - gp[rows, axis]
    gv[rows, axis] = -gv[rows, axis]
    return Ghosts(body, side, gp, gv)


@dataclass
class PairFrame:
    """Geometry of P undirected pairs (i, j), float64; see the module docstring."""

    n: Tensor  # (P, 2) unit normal at the predicted contact, from i to j
    tan: Tensor  # (P, 2) rot90(n)
    t_star: Tensor  # (P,) s
    gap_star: Tensor  # (P,) m, |dp + dv t*| − R
    gap_now: Tensor  # (P,) m, |dp| − R
    dvn: Tensor  # (P,) m/s, dv·n (< 0: approaching)
    dvt: Tensor  # (P,) m/s, dv·tan
    closing: Tensor  # (P,) m/s, −dv·unit(dp) (> 0: approaching now)
    speed: Tensor  # (P,) m/s, |dv|
    R: Tensor  # (P,) m, r_i + r_j


def pair_frame(pos: Tensor, vel: Tensor, radius: Tensor, i: Tensor, j: Tensor, dt: float) -> PairFrame:
    """The pair frame of pairs (i, j) over node arrays pos/vel (N', 2), radius (N',)."""
    dp, dv = (pos[j] - pos[i]).double(), (vel[j] - vel[i]).double()
    R = (radius[i] + radius[j]).double()
    _, t_ca = closest_approach(dp, dv, dt)
    t_hit = contact_time(dp, dv, R)
    t_star = torch.where(t_hit <= dt, t_hit, t_ca)
    at = dp + dv * t_star[:, None]
    dist = safe_norm(at)
    n = at / dist.clamp_min(EPS_LEN)[:, None]
    tan = torch.stack([-n[:, 1], n[:, 0]], dim=1)
    now = safe_norm(dp)
    closing = -dot(dp, dv) / now.clamp_min(EPS_LEN)
    return PairFrame(n, tan, t_star, dist - R, now - R, dot(dv, n), dot(dv, tan),
                     closing, safe_norm(dv), R)


def edge_features(kind: str, frame: PairFrame, pos: Tensor, i: Tensor, j: Tensor, inv_mass: Tensor,
                  e: Tensor, is_wall: Tensor, dt: float) -> Tensor:
    """Features of the directed edges [i→j ..., j→i ...] (the builders' layout); (2P, F).

    ``invariant`` (12): gap*/R, t*/dt, dv·n, dv·tan, gap_now/R, closing speed, |dv|, R,
    reduced mass, source mass fraction, e, is_wall. All but the mass fraction are the
    same in both directions. ``paper`` (4): d, θ of the source seen from the target, is_wall, e.
    """
    if kind == "paper":
        d_ij = (pos[i] - pos[j]).double()  # source i seen from target j
        d_ji = -d_ij
        def one(d):
            return torch.stack([safe_norm(d), torch.atan2(d[:, 1], d[:, 0]), is_wall, e], dim=1)
        return torch.cat([one(d_ij), one(d_ji)])
    inv_i, inv_j = inv_mass[i], inv_mass[j]
    m_r = 1.0 / (inv_i + inv_j)
    frac_i = inv_j / (inv_i + inv_j)  # m_i / (m_i + m_j); 1 for a ghost (infinite mass) source
    f = frame
    sym = [f.gap_star / f.R, f.t_star / dt, f.dvn, f.dvt, f.gap_now / f.R, f.closing, f.speed,
           f.R, m_r]
    fwd = torch.stack(sym + [frac_i, e, is_wall], dim=1)  # edge i→j: source i
    bwd = torch.stack(sym + [1.0 - frac_i, e, is_wall], dim=1)
    return torch.cat([fwd, bwd])


def node_features(kind: str, pos: Tensor, vel: Tensor, mass: Tensor, radius: Tensor, e: Tensor,
                  is_ghost: Tensor) -> Tensor:
    """``invariant`` (5): |v|, m, r, e, is_ghost. ``paper`` (7): p, v, m, r, is_ghost; (N', F)."""
    if kind == "paper":
        return torch.cat([pos.double(), vel.double(),
                          torch.stack([mass, radius, is_ghost], dim=1).double()], dim=1)
    return torch.stack([safe_norm(vel.double()), mass, radius, e, is_ghost], dim=1).double()

"""The torch contact kernel: when two disks (or a disk and a wall) touch, whether they can touch
within a frame, what a contact's impulse is, and the conserved quantities a loss compares.

Every torch caller uses these: the frame solver's event loop (``event_loop.py``), the graph
builders and features, the training windows and the losses. ``exact.py`` states the contact
and wall times again in NumPy on purpose: it is the independent reference, and
``tests/physics/test_kernel_vs_exact.py`` holds the kernel against it.
"""
from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor

from .exact import APPROACH_TOL
from .neighbours import dot, safe_norm


def contact_time(dp: Tensor, dv: Tensor, sigma: Tensor) -> Tensor:
    """Time (s) until ``|dp + dv t| = sigma``; inf for pairs not approaching (normal approach
    slower than ``APPROACH_TOL``). dp = p_j − p_i, dv = v_j − v_i (P, 2), sigma = r_i + r_j (P,).
    0 for pairs already touching or overlapping and approaching; the discriminant
    ``|dv|² σ² − (dp × dv)²`` has no cancellation, so grazing hits are decided to round-off.
    Every branch is finite, so gradients through dp, dv and sigma are NaN-free (for dp ≠ 0).
    Under ``torch.inference_mode`` (no gradient can be asked) the guards are left out: the same
    values, bit for bit, in about half the torch calls (``test_kernel_fast_paths.py``).
    """
    if torch.is_inference_mode_enabled():
        return _contact_time_unguarded(dp, dv, sigma)
    dist = torch.hypot(dp[:, 0], dp[:, 1])
    b = dot(dp, dv)
    a = dot(dv, dv)
    cross = dp[:, 0] * dv[:, 1] - dp[:, 1] * dv[:, 0]
    disc = a * sigma**2 - cross**2
    c = (dist - sigma) * (dist + sigma)
    hit = (b.detach() < -APPROACH_TOL * dist.detach()) & ((disc >= 0) | (c <= 0))  # a choice: no tangent
    # every branch torch.where leaves out still gets a finite value, so no NaN reaches a gradient
    root = torch.where(disc > 0, torch.where(disc > 0, disc, torch.ones_like(disc)).sqrt(), torch.zeros_like(disc))
    denom = torch.where(hit, root - b, torch.ones_like(b))
    t = torch.where(c <= 0, torch.zeros_like(c), c / denom)  # the smaller root, in its stable form
    return torch.where(hit, t, torch.full_like(t, torch.inf))


def _contact_time_unguarded(dp: Tensor, dv: Tensor, sigma: Tensor) -> Tensor:
    """:func:`contact_time` without the guards a gradient needs: a branch ``torch.where`` leaves
    out may hold inf or NaN here, and the values it keeps are the same operations on the same
    numbers (the event loop calls this once an iteration: per-call overhead is its cost)."""
    dx, dy = dp.unbind(1)
    ux, uy = dv.unbind(1)
    dist = torch.hypot(dx, dy)
    b = dx * ux + dy * uy
    cross = dx * uy - dy * ux
    disc = (ux * ux + uy * uy) * sigma**2 - cross**2
    c = (dist - sigma) * (dist + sigma)
    hit = (b < -APPROACH_TOL * dist) & ((disc >= 0) | (c <= 0))
    t = torch.where(c <= 0, 0.0, c / (disc.clamp_min(0.0).sqrt() - b))
    return torch.where(hit, t, torch.inf)


def wall_time(pos: Tensor, vel: Tensor, radius: Tensor, box: Tensor) -> Tensor:
    """Time (s) until each disk touches each wall of its box, (M, 4) for xmin, ymin, xmax, ymax;
    inf where it does not move at that wall or has no box (NaN row). pos, vel (M, 2); radius (M,);
    box (M, 4), each body's box row."""
    return wall_time_within(pos, vel, *wall_limits(radius, box))


def wall_limits(radius: Tensor, box: Tensor) -> tuple[Tensor, Tensor]:
    """Where each disk's centre touches the walls of its box: lo (M, 2) for xmin, ymin and hi (M, 2)
    for xmax, ymax (NaN for a free-space body). They do not move: the event loop makes them once."""
    return box[:, :2] + radius[:, None], box[:, 2:] - radius[:, None]


def wall_time_within(pos: Tensor, vel: Tensor, lo: Tensor, hi: Tensor) -> Tensor:
    """:func:`wall_time` from :func:`wall_limits` (M, 2) each."""
    if torch.is_inference_mode_enabled():  # no gradient: no guard against 1/0 in a branch left out
        t = torch.cat([torch.where(vel < -APPROACH_TOL, ((lo - pos) / vel).clamp_min(0.0), torch.inf),
                       torch.where(vel > APPROACH_TOL, ((hi - pos) / vel).clamp_min(0.0), torch.inf)], dim=1)
        return torch.where(torch.isnan(t), torch.inf, t)
    inf = torch.full_like(pos, torch.inf)
    to_lo, to_hi = vel < -APPROACH_TOL, vel > APPROACH_TOL
    moving = torch.where(to_lo | to_hi, vel, torch.ones_like(vel))  # no 1/0 in a branch left out
    t_lo = torch.where(to_lo, ((lo - pos) / moving).clamp_min(0.0), inf)
    t_hi = torch.where(to_hi, ((hi - pos) / moving).clamp_min(0.0), inf)
    t = torch.cat([t_lo, t_hi], dim=1)
    return torch.where(torch.isnan(t), torch.inf, t)  # NaN: a free-space body (no box)


def pair_impulse(dp: Tensor, dv: Tensor, m_r: Tensor, restitution: Tensor) -> Tensor:
    """Paper eq. 4 at contact: the impulse on body j (−it on i), (P, 2); dp = p_j − p_i, dv = v_j − v_i."""
    return eq4_impulse(eq4_factor(restitution, m_r), dv, dp / safe_norm(dp).clamp_min(1e-300)[:, None])


def closest_approach(dp: Tensor, dv: Tensor, dt: float) -> tuple[Tensor, Tensor]:
    """min over t in [0, dt] of |dp + dv t|, and the t that attains it; each (P,).

    Every division and root is guarded on both branches of ``torch.where`` so that
    gradients through the state (multi-step training) are never NaN.
    """
    dv2 = dot(dv, dv)
    moving = dv2 > 0
    t = torch.where(moving, -dot(dp, dv) / torch.where(moving, dv2, torch.ones_like(dv2)),
                    torch.zeros_like(dv2))
    t = t.clamp(0.0, dt)
    return safe_norm(dp + dv * t[:, None]), t


def pairs_can_touch(dp: Tensor, dv: Tensor, sigma: Tensor, dt: float, margin: float) -> Tensor:
    """The swept-disk test, (P,) bool: do two disks flying ballistically for ``dt`` come within
    ``sigma + margin`` of each other (centre to centre)? dp, dv (P, 2), sigma = r_i + r_j (P,)."""
    closest, _ = closest_approach(dp, dv, dt)
    return closest <= sigma + margin


def walls_can_touch(pos: Tensor, vel: Tensor, radius: Tensor, box: Tensor, dt: float, margin: float,
                    extra_speed: Tensor | None = None) -> Tensor:
    """The swept wall test, (M, 4) bool for xmin, ymin, xmax, ymax: can each disk come within
    ``margin`` of each wall of its box within ``dt``? Only motion toward a wall counts (a disk
    moving away cannot reach it); ``extra_speed (M,)`` adds to that approach speed (a body a pair
    may kick inside the frame). pos, vel (M, 2); radius (M,); box (M, 4), NaN rows (free space)
    give False."""
    r = radius[:, None]
    gap = torch.cat([pos - box[:, :2] - r, box[:, 2:] - pos - r], dim=1)
    toward = torch.cat([-vel, vel], dim=1).clamp_min(0.0)
    if extra_speed is not None:
        toward = toward + extra_speed.to(toward)[:, None]
    return (gap - toward * dt) <= margin


def kinetic_energy(vel: Tensor, mass: Tensor, batch: Tensor, num_scenes: int) -> Tensor:
    """E = ½ Σ m |v|² per scene (B,); vel (N, 2), mass (N,), batch (N,) long."""
    per_body = 0.5 * mass * dot(vel, vel)
    return per_body.new_zeros(num_scenes).index_add(0, batch, per_body)


def momentum(vel: Tensor, mass: Tensor, batch: Tensor, num_scenes: int) -> Tensor:
    """P = Σ m v per scene (B, 2)."""
    per_body = mass[:, None] * vel
    return per_body.new_zeros(num_scenes, 2).index_add(0, batch, per_body)


def momentum_scale(vel: Tensor, mass: Tensor, batch: Tensor, num_scenes: int) -> Tensor:
    """Σ m_i |v_i| per scene (B,): the denominator of the momentum error (DESIGN §6)."""
    per_body = mass * vel.norm(dim=-1)
    return per_body.new_zeros(num_scenes).index_add(0, batch, per_body)


# Unit normal from each wall into the box, sides 0..3 = xmin, ymin, xmax, ymax.
WALL_NORMALS = ((1.0, 0.0), (0.0, 1.0), (-1.0, 0.0), (0.0, -1.0))


@dataclass
class Contacts:
    """The contacts a loop iteration resolves, (K,) each, handed to a ``response`` in one call.

    normal (K, 2) unit, from the first body to the second; rel_vel (K, 2) = v_second − v_first at
    contact (approaching: rel_vel · normal < 0); m_first, m_second, restitution (K,); first,
    second (K,) body indices, first = −1 for a wall (infinite mass: m_first = inf); scene (K,).
    Rough disks (None for a smooth batch): friction μ (K,), spin_first, spin_second ω (K,) rad/s
    and r_first, r_second (K,) m (a wall: ω = 0, r = 0).
    A response returns the impulse on the second body (K, 2) (−it on the first), so the pair's
    momentum is conserved whatever it returns; its tangential part J·t turns both disks by
    −r J·t / I (the loop applies it), so angular momentum is conserved too.
    """

    normal: Tensor
    rel_vel: Tensor
    m_first: Tensor
    m_second: Tensor
    restitution: Tensor
    first: Tensor
    second: Tensor
    scene: Tensor
    friction: Tensor | None = None
    spin_first: Tensor | None = None
    spin_second: Tensor | None = None
    r_first: Tensor | None = None
    r_second: Tensor | None = None

    @property
    def is_rough(self) -> bool:
        return self.friction is not None

    @property
    def tangent(self) -> Tensor:
        """t = (−n_y, n_x) (K, 2): the normal turned a quarter anticlockwise."""
        return tangent_of(self.normal)

    @property
    def slip(self) -> Tensor:
        """s = (v₂ − v₁)·t − ω₁ r₁ − ω₂ r₂ (K,): how fast the contact points slide past each other."""
        return contact_slip(self.rel_vel, self.normal, self.spin_first, self.spin_second, self.r_first,
                            self.r_second)

    @property
    def is_wall(self) -> Tensor:
        return self.first < 0

    @property
    def reduced_mass(self) -> Tensor:
        """m_r = m₁m₂/(m₁+m₂), written so that a wall (m₁ = inf) gives m₂."""
        return reduced_mass(self.m_first, self.m_second)


def reduced_mass(m_first: Tensor, m_second: Tensor) -> Tensor:
    """m₁m₂/(m₁+m₂); m₁ = inf (a wall) gives m₂."""
    return m_second / (1.0 - m_second / -m_first)  # 1 + m₂/m₁ (event_loop.py: forward mode)


def tangent_of(normal: Tensor) -> Tensor:
    """t = (−n_y, n_x) for unit normals (K, 2): ẑ × n, the direction a spin ω moves a rim point at +r n."""
    return torch.stack([-normal[:, 1], normal[:, 0]], dim=1)


def contact_slip(rel_vel: Tensor, normal: Tensor, spin_first: Tensor, spin_second: Tensor, r_first: Tensor,
                 r_second: Tensor) -> Tensor:
    """s = (v₂ − v₁)·t − ω₁ r₁ − ω₂ r₂ (K,): the second contact point's velocity along t minus the
    first's (rim of 1 at +r₁ n moves by ω₁ r₁ t, rim of 2 at −r₂ n by −ω₂ r₂ t)."""
    return dot(rel_vel, tangent_of(normal)) - spin_first * r_first - spin_second * r_second


def tangential_mass(reduced_mass: Tensor) -> Tensor:
    """m_t with 1/m_t = 1/m₁ + 1/m₂ + r₁²/I₁ + r₂²/I₂: uniform disks have r²/I = 2/m, so m_t = m_r / 3
    (a wall's infinite mass drops its terms, as m_r = m₂ does)."""
    return reduced_mass / 3.0


def coulomb_impulse(normal_impulse: Tensor, slip: Tensor, tangential_mass: Tensor, friction: Tensor) -> Tensor:
    """J_t = −sign(s) min(μ J_n, m_t |s|) (K,) on the second body along t: the impulse that stops the
    slip if that needs at most μ J_n (stick), else μ J_n against it (slide); no tangential restitution
    (β₀ = 0). Written as a clamp, so its gradient is m_t or μ on each side, never NaN."""
    bound = friction * normal_impulse
    return torch.maximum(torch.minimum(-tangential_mass * slip, bound), -bound)


def rough_response(c: Contacts) -> Tensor:
    """Eq. 4 along n and Coulomb friction along t (DESIGN §1 *Rough disks*): the rough hard-disk
    answer, and the solver's default for a rough batch. μ = 0 gives eq. 4's impulse plus 0·t."""
    m_r = c.reduced_mass
    j_n = eq4_factor(c.restitution, m_r) * dot(c.rel_vel, c.normal)
    j_t = coulomb_impulse(j_n, c.slip, tangential_mass(m_r), c.friction)
    return j_n[:, None] * c.normal + j_t[:, None] * c.tangent


def angular_momentum(pos: Tensor, vel: Tensor, spin: Tensor, mass: Tensor, radius: Tensor, batch: Tensor,
                     num_scenes: int) -> Tensor:
    """L = Σ m p × v + Σ I ω about the origin per scene (B,), I = ½ m r²."""
    per_body = mass * (pos[:, 0] * vel[:, 1] - pos[:, 1] * vel[:, 0]) + 0.5 * mass * radius**2 * spin
    return per_body.new_zeros(num_scenes).index_add(0, batch, per_body)


def rotational_energy(spin: Tensor, mass: Tensor, radius: Tensor, batch: Tensor, num_scenes: int) -> Tensor:
    """½ Σ I ω² per scene (B,), I = ½ m r²."""
    per_body = 0.25 * mass * radius**2 * spin**2
    return per_body.new_zeros(num_scenes).index_add(0, batch, per_body)


def eq4_response(c: Contacts) -> Tensor:
    """Paper eq. 4, J = −(1+e) m_r (u·n) n: the hard-disk answer, and the solver's default."""
    return eq4_impulse(eq4_factor(c.restitution, c.reduced_mass), c.rel_vel, c.normal)


def eq4_factor(restitution: Tensor, reduced_mass: Tensor) -> Tensor:
    """−(1+e) m_r, the part of eq. 4 a pair keeps all frame (the event loop makes it once a window)."""
    return (-1.0 - restitution) * reduced_mass  # −1 − e: off forward mode's slow path (event_loop.py)


def eq4_impulse(factor: Tensor, rel_vel: Tensor, normal: Tensor) -> Tensor:
    """Eq. 4 from :func:`eq4_factor`: J = factor (u·n) n on the second body (K, 2)."""
    return (factor * dot(rel_vel, normal))[:, None] * normal

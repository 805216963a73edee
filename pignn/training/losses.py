"""The loss terms of DESIGN §5, in torch, per scene of a PyG batch.

Each term is dimensionless so that the λ weights in ``conf/loss`` mean the
same thing whatever the units:

- pred: |v̂ − v|² / v_scale² + |p̂ − p|² / r², per body;
- velocity_l1: |v̂ − v| / v_scale per body, not squared: its gradient keeps its size as the error
  shrinks, so it keeps pushing a learned contact towards ~0.1 % where the squared term has faded
  (the linear impulse form gets that push from the energy term; the polar form, whose energy is
  exact, does not);
- energy: |E(v̂) − E(v)| / E_scale per scene (E_scale: the window's initial energy);
- momentum: |P̂ − P| / Σ m|v| per scene (zero by construction with the impulse decoder);
- collision: Σ over contact edges of ((r_i + r_j − d_ij)⁺ / min r)², plus wall excursions;
- contact (event models): |J − J*| / (m_r √(|u|² + s²)) per contact the learned response answers, J* the exact
  engine's answer to the same contact (eq. 4 along n, Coulomb along t), averaged over the frame's
  contacts. Truth at the level of one contact, from the exact engine (the data source DESIGN allows
  besides pymunk): a sliding contact is a small share of a frame's bodies, and the trajectory terms
  reach its law only through them. The learned response does not see J*; it is only scored by it.
"""
from __future__ import annotations

import torch

from ..physics.contact_kernel import eq4_response, kinetic_energy, momentum, rotational_energy, rough_response
from ..physics.neighbours import dot

VELOCITY_SCALE = 1.0  # m/s: speeds in the default data are 0.5–3 m/s
TERMS = ("pred", "velocity_l1", "energy", "momentum", "collision", "contact")
WEIGHTED_TERMS = TERMS[1:]  # each weighted by conf/loss/<term>; pred has weight 1
CONTACT_SPEED_FLOOR = 0.01  # m/s: below it a contact's relative error means nothing (loss.contact)
L1_SMOOTH = 1e-6  # m/s: √(|x|² + ε²) − ε has a finite gradient at a zero error


def pair_penetration(pos, radius, edge_index):
    """(r_i + r_j − d_ij)⁺ / min(r_i, r_j) per edge (E,)."""
    if edge_index.numel() == 0:
        return pos.new_zeros(0)
    i, j = edge_index
    d = (pos[j] - pos[i]).norm(dim=-1)
    return torch.relu(radius[i] + radius[j] - d) / torch.minimum(radius[i], radius[j])


def wall_penetration(pos, radius, box, batch):
    """Deepest excursion past a wall per body, divided by its radius (N,); 0 in free space."""
    depth = pos.new_zeros(len(pos))
    if box is None:
        return depth
    b = box[batch]  # (N, 4), NaN rows for free-space scenes
    boxed = torch.isfinite(b).all(-1)  # select first: a NaN anywhere in the graph poisons the gradient
    b, p, r = b[boxed], pos[boxed], radius[boxed]
    lo = b[:, :2] + r[:, None] - p
    hi = p - (b[:, 2:] - r[:, None])
    return depth.index_put((torch.nonzero(boxed).flatten(),), torch.relu(torch.maximum(lo, hi)).amax(-1) / r)


def step_terms(pred_pos, pred_vel, true_pos, true_vel, mass, radius, batch, num_graphs,
               edge_index, box, energy_scale, momentum_scale, spins=None) -> dict:
    """Every loss term for one predicted frame, each a scalar tensor. ``spins``: (predicted ω, true ω)
    (N,) each for rough disks: the rim-speed error |ω̂ − ω| r joins the velocity error, and the energy
    counts ½ I ω²."""
    miss = ((pred_vel - true_vel) ** 2).sum(-1) / VELOCITY_SCALE**2
    if spins is not None:
        miss = miss + ((spins[0] - spins[1]) * radius) ** 2 / VELOCITY_SCALE**2
    pred = miss + ((pred_pos - true_pos) ** 2).sum(-1) / radius**2
    velocity_l1 = (miss + L1_SMOOTH**2).sqrt() - L1_SMOOTH
    d_energy = kinetic_energy(pred_vel, mass, batch, num_graphs) - kinetic_energy(true_vel, mass, batch, num_graphs)
    if spins is not None:
        d_energy = d_energy + (rotational_energy(spins[0], mass, radius, batch, num_graphs)
                               - rotational_energy(spins[1], mass, radius, batch, num_graphs))
    d_energy = d_energy.abs() / energy_scale
    d_mom = (momentum(pred_vel, mass, batch, num_graphs)
             - momentum(true_vel, mass, batch, num_graphs)).norm(dim=-1) / momentum_scale
    pen = pair_penetration(pred_pos, radius, edge_index)
    collision = (pen**2).sum() / num_graphs + (wall_penetration(pred_pos, radius, box, batch) ** 2).sum() / num_graphs
    return {"pred": pred.mean(), "velocity_l1": velocity_l1.mean(), "energy": d_energy.mean(),
            "momentum": d_mom.mean(), "collision": collision}


def contact_errors(c, impulse: torch.Tensor) -> torch.Tensor:
    """|J − J*| / (m_r w) (K,) of each contact's impulse from the exact engine's answer J* to the same
    contact (:func:`rough_response`, or eq. 4 for a smooth batch), J* held fixed; smooth at 0 as velocity_l1.

    w = √(|u|² + s²), floored at CONTACT_SPEED_FLOOR: the contact's speed with its slip. Divided by |u|
    alone, a disk that spins against a resting neighbour (u ≈ 0, s large) gives an error without bound,
    and such contacts of a crowded box would be all the term sees."""
    return contact_miss(impulse, *exact_contact_answer(c))


def exact_contact_answer(c) -> tuple[torch.Tensor, torch.Tensor]:
    """(J* (K, 2), m_r w (K,)) of :func:`contact_errors`: the exact engine's answer to each contact and the
    impulse scale its error is measured in, without a gradient."""
    with torch.no_grad():
        exact = rough_response(c) if c.is_rough else eq4_response(c)
        speed2 = dot(c.rel_vel, c.rel_vel) + (c.slip**2 if c.is_rough else 0.0)
        return exact, c.reduced_mass * speed2.sqrt().clamp_min(CONTACT_SPEED_FLOOR)


def contact_miss(impulse: torch.Tensor, exact: torch.Tensor, scale: torch.Tensor) -> torch.Tensor:
    """|J − J*| / scale (K,), smooth at 0 (:func:`contact_errors`)."""
    miss = ((impulse - exact) ** 2).sum(-1) / scale**2
    return (miss + L1_SMOOTH**2).sqrt() - L1_SMOOTH

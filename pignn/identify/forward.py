"""The differentiable half of the fit's forward model: the window's frames as a function of θ.

θ = [p0 (N·2), v0 (N·2), log m (N), e] (float64). Given the contact sequence the exact engine
found at the current θ (``events.run_logged``), :func:`replay` recomputes every contact time
from the state in closed form and applies paper eq. 4, in torch, with no branch that depends on
the values: so ``torch.func.jacfwd`` gives the whole Jacobian of the frames in one vectorised
pass. Where the sequence changes (a contact appears or vanishes) the frames are not smooth; the
Gauss–Newton step then re-runs the engine at the new θ, which is why the sequence is an input.

Temporary until ``resolve_frame`` (``physics/frame_solver.py``) is differentiable: the contact
time and the impulse are the frame solver's own functions, so no physics fact is written here.
"""
from __future__ import annotations

import numpy as np
import torch
from torch import Tensor

from pignn.physics.frame_solver import contact_time, pair_impulse, wall_time

from .events import Contact


def pack(pos, vel, log_mass, restitution) -> np.ndarray:
    """θ (4N + 1,) from pos, vel (N, 2), log m (N,), e."""
    return np.concatenate([np.ravel(pos), np.ravel(vel), np.ravel(log_mass), [restitution]]).astype(float)


def unpack(theta, n: int):
    """pos (N, 2), vel (N, 2), log m (N,), e from θ (works on arrays and tensors)."""
    return theta[:2 * n].reshape(n, 2), theta[2 * n:4 * n].reshape(n, 2), theta[4 * n:5 * n], theta[5 * n]


def replay(theta: Tensor, radii: Tensor, box: Tensor | None, dt: float, frames: int,
           contacts: list[Contact]) -> Tensor:
    """Positions (frames+1, N, 2) of the frames 0..frames, through the given contact sequence."""
    n = len(radii)
    radii = radii.to(theta.dtype)
    box = None if box is None else box.to(theta.dtype)  # a float32 box moves a wall by ~1e-7 m
    p, v, log_m, e = unpack(theta, n)
    m = log_m.exp()
    eye = torch.eye(n, dtype=theta.dtype)
    clock, out, queue = 0.0, [p], list(contacts)
    for k in range(1, frames + 1):
        while queue and queue[0].frame == k:
            c = queue.pop(0)
            tau = _time_to(c, p, v, radii, box)
            p, clock = p + v * tau, clock + tau
            v = _kick(c, p, v, m, e, eye)
        p = p + v * (k * dt - clock)
        clock = k * dt
        out.append(p)
    return torch.stack(out)


def _time_to(c: Contact, p, v, radii, box) -> Tensor:
    """Time from now to contact ``c``, recomputed from the state (so it carries the gradient)."""
    i, j = c.body, c.partner
    if j >= 0:
        return contact_time((p[j] - p[i])[None], (v[j] - v[i])[None], (radii[i] + radii[j])[None])[0]
    return wall_time(p[i][None], v[i][None], radii[i][None], box[None])[0, -j - 1]


def _kick(c: Contact, p, v, m, e, eye) -> Tensor:
    """Velocities after contact ``c``: eq. 4 for a pair, the normal component × −e at a wall."""
    i, j = c.body, c.partner
    if j >= 0:
        m_r = m[i] * m[j] / (m[i] + m[j])
        jv = pair_impulse((p[j] - p[i])[None], (v[j] - v[i])[None], m_r[None], e[None])[0]
        return v + eye[j][:, None] * (jv / m[j]) - eye[i][:, None] * (jv / m[i])
    axis = (-j - 1) % 2
    dv = -(1.0 + e) * v[i, axis]
    unit = torch.eye(2, dtype=v.dtype)[axis]
    return v + eye[i][:, None] * (dv * unit)[None, :]

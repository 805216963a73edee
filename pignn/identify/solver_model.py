"""The fit's gradient: the window's frames through the frame solver (``physics/frame_solver.py``).

θ = [p, v (N, 2) at frame H, log m (N,), e] (see ``fit.py``). :func:`window_frames` runs
``resolve_frame`` frame by frame backwards from frame H (velocities negated, restitution 1/e)
and returns frames 0..H; it is differentiable in θ, contact times included.

:func:`window_jacobian` gets the whole Jacobian (M, P), M = 2N(H+1) residuals, from ONE backward
pass: the solver is batched over scenes, so M copies of the scene run side by side and copy k
back-propagates only its own output k (the sum of the diagonal). On a 5-disk window (H = 10)
that is 110 copies in ≈ 25 ms, one core, against ≈ 10 ms for a single scene's forward. The fit's
starts run in lockstep, so their copies share the pass too.
"""
from __future__ import annotations

import numpy as np
import torch
from torch import Tensor

from pignn.physics.frame_solver import resolve_frame


def pack(pos, vel, log_mass, restitution) -> np.ndarray:
    """θ (5N + 1,) from pos, vel (N, 2), log m (N,), e."""
    return np.concatenate([np.ravel(pos), np.ravel(vel), np.ravel(log_mass), [restitution]]).astype(float)


def unpack(theta, n: int):
    """pos (N, 2), vel (N, 2), log m (N,), e from θ."""
    return theta[:2 * n].reshape(n, 2), theta[2 * n:4 * n].reshape(n, 2), theta[4 * n:5 * n], theta[5 * n]


def window_frames(theta: Tensor, radii: Tensor, box: Tensor | None, dt: float, frames: int) -> Tensor:
    """Frames 0..H, (B, H+1, N, 2), for a batch of θ (B, 5N+1), run backwards from frame H."""
    b, n = theta.shape[0], len(radii)
    p = theta[:, :2 * n].reshape(b * n, 2)
    v = -theta[:, 2 * n:4 * n].reshape(b * n, 2)  # time reversed
    m = theta[:, 4 * n:5 * n].exp().reshape(-1)
    e = (1.0 / theta[:, 5 * n:]).expand(b, n).reshape(-1)  # u_n = −u_n'/e: restitution 1/e backwards
    r = radii.to(theta.dtype).repeat(b)
    batch = torch.arange(b).repeat_interleave(n)
    boxes = None if box is None else box.to(theta.dtype).expand(b, 4)
    out = [p]
    for _ in range(frames):
        step = resolve_frame(p, v, m, r, e, batch, boxes, dt, b)
        p, v = step.pos, step.vel
        out.append(p)
    return torch.stack(out[::-1]).reshape(frames + 1, b, n, 2).transpose(0, 1)


def window_jacobian(theta: np.ndarray, radii: np.ndarray, box, dt: float, frames: int) -> tuple[np.ndarray, np.ndarray]:
    """Frames 0..H flattened (M,) and their Jacobian (M, P) at θ (P,), from one backward pass; for a
    stack θ (S, P) of starts, (S, M) and (S, M, P), all S × M copies in the same pass."""
    theta = np.asarray(theta, dtype=float)
    stack = theta.reshape(-1, theta.shape[-1])
    s, n = len(stack), len(radii)
    m = 2 * n * (frames + 1)
    copies = torch.tensor(stack, dtype=torch.float64).repeat_interleave(m, dim=0).requires_grad_()
    out = window_frames(copies, torch.tensor(radii, dtype=torch.float64),
                        None if box is None else torch.tensor(box, dtype=torch.float64)[None], dt, frames)
    out = out.reshape(s, m, m)  # start, copy, residual: copy k of a start back-propagates residual k
    out.diagonal(dim1=1, dim2=2).sum().backward()
    frames_flat, jac = out[:, 0].detach().numpy(), copies.grad.reshape(s, m, -1).numpy()
    return (frames_flat[0], jac[0]) if theta.ndim == 1 else (frames_flat, jac)

"""The fit's gradient: the window's frames through the frame solver (``physics/frame_solver.py``).

θ = [p, v (N, 2) at frame H, log m (N,), e] (see ``fit.py``). :func:`window_frames` runs
``resolve_frame`` frame by frame backwards from frame H (velocities negated, restitution 1/e)
and returns frames 0..H; it is differentiable in θ, contact times included.

:func:`window_jacobian` gets the whole Jacobian (M, P), M = 2N(H+1) residuals, P = 5N+1, from ONE
run: the solver is batched over scenes, so copies of the scene run side by side, either M of them
each back-propagating only its own residual (reverse mode) or P each carrying the tangent of one
parameter (forward mode, ``torch.autograd.forward_ad``, the default). The fit's starts run in
lockstep, and ``refine``'s windows side by side, so their copies share the run too.
"""
from __future__ import annotations

from typing import Sequence

import numpy as np
import torch
import torch.autograd.forward_ad as fwAD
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
    return stacked_frames([theta], [radii], [box], dt, frames)[0]


def stacked_frames(thetas: Sequence[Tensor], radii: Sequence, boxes: Sequence, dt: float, frames: int) -> list[Tensor]:
    """:func:`window_frames` of several scenes at once: stack k is θ (B_k, 5N_k+1) of a scene with
    radii (N_k,) and box (4,) or None; every copy of every scene is one scene of the same run of
    the solver, so the per-operation cost is paid once, not once a scene. Frames (B_k, H+1, N_k, 2)
    per stack."""
    run = _Bodies(thetas, radii, boxes, backwards=True)
    out = [run.pos]
    for _ in range(frames):
        run.step(dt)
        out.append(run.pos)
    return [f.transpose(0, 1) for f in run.per_stack(torch.stack(out[::-1]), dim=1)]  # (B_k, H+1, N_k, 2)


def forward_states(thetas: Sequence[Tensor], radii: Sequence, boxes: Sequence, dt: float, frames: int
                   ) -> list[tuple[Tensor, Tensor]]:
    """The state (pos, vel), each (B_k, N_k, 2), ``frames`` frames FORWARD from each stack of θ (a state
    at frame 0, log m, e), all in one run of the solver: the restarts' line-fit states from frame 0."""
    run = _Bodies(thetas, radii, boxes, backwards=False)
    for _ in range(frames):
        run.step(dt)
    return list(zip(run.per_stack(run.pos, dim=0), run.per_stack(run.vel, dim=0)))


class _Bodies:
    """Every copy of every stack as one batch of bodies for ``resolve_frame``; run backwards in time
    (velocities negated, restitution 1/e: u_n = −u_n'/e) or forwards."""

    def __init__(self, thetas: Sequence[Tensor], radii: Sequence, boxes: Sequence, backwards: bool):
        pos, vel, mass, rest, rad, box_rows, self.shapes = [], [], [], [], [], [], []
        for theta, r, box in zip(thetas, radii, boxes):
            b, n = theta.shape[0], len(r)
            pos.append(theta[:, :2 * n].reshape(b * n, 2))
            v = theta[:, 2 * n:4 * n].reshape(b * n, 2)
            vel.append(v.neg() if backwards else v)
            mass.append(theta[:, 4 * n:5 * n].exp().reshape(-1))
            e = theta[:, 5 * n:]
            rest.append((e.reciprocal() if backwards else e).expand(b, n).reshape(-1))
            rad.append(torch.tensor(np.asarray(r), dtype=theta.dtype).repeat(b))
            row = torch.full((4,), torch.nan, dtype=theta.dtype) if box is None else torch.as_tensor(box, dtype=theta.dtype)
            box_rows.append(row.reshape(1, 4).expand(b, 4))  # NaN: free space
            self.shapes.append((b, n))
        self.scenes = sum(b for b, _ in self.shapes)
        counts = torch.tensor([n for b, n in self.shapes for _ in range(b)])
        self.batch = torch.repeat_interleave(torch.arange(self.scenes), counts)
        self.pos, self.vel, self.mass, self.rest, self.rad = (torch.cat(x) for x in (pos, vel, mass, rest, rad))
        self.boxes = None if all(box is None for box in boxes) else torch.cat(box_rows)
        if fwAD.unpack_dual(self.pos).tangent is not None:
            # forward mode: the constants get a zero tangent too. torch 2.13 gives a dual-by-plain operation
            # (dual r_i + r_j beside plain radii) a ZeroTensor tangent, whose kernels run in Python:
            # ~300 µs a call against ~7; with these, the forward Jacobians of 60 windows take 91 ms, not 194
            self.rad, self.boxes = (None if x is None else fwAD.make_dual(x, torch.zeros_like(x))
                                    for x in (self.rad, self.boxes))

    def step(self, dt: float) -> None:
        out = resolve_frame(self.pos, self.vel, self.mass, self.rad, self.rest, self.batch, self.boxes, dt, self.scenes)
        self.pos, self.vel = out.pos, out.vel

    def per_stack(self, x: Tensor, dim: int) -> list[Tensor]:
        """x, with bodies along ``dim``, cut back into stacks: (..., B_k, N_k, ...) each."""
        parts = x.split([b * n for b, n in self.shapes], dim=dim)
        return [part.unflatten(dim, (b, n)) for part, (b, n) in zip(parts, self.shapes)]


def window_jacobian(theta: np.ndarray, radii: np.ndarray, box, dt: float, frames: int) -> tuple[np.ndarray, np.ndarray]:
    """Frames 0..H flattened (M,) and their Jacobian (M, P) at θ (P,), from one run of
    :func:`stacked_jacobians`; for a stack θ (S, P) of starts, (S, M) and (S, M, P), all copies in
    the same run."""
    theta = np.asarray(theta, dtype=float)
    frames_flat, jac = stacked_jacobians([theta.reshape(-1, theta.shape[-1])], [radii], [box], dt, frames)[0]
    return (frames_flat[0], jac[0]) if theta.ndim == 1 else (frames_flat, jac)


def stacked_jacobians(stacks: Sequence[np.ndarray], radii: Sequence, boxes: Sequence, dt: float, frames: int,
                      mode: str = "forward") -> list[tuple[np.ndarray, np.ndarray]]:
    """(frames (S_k, M_k), Jacobians (S_k, M_k, P_k)) of each stack of θ (S_k, P_k) of a scene, all in ONE
    run of the solver. ``mode`` "forward": each θ runs as P_k copies, copy j carrying the tangent of
    parameter j; "reverse": as M_k copies, copy i back-propagating only its residual i (the same
    numbers to round-off: a check). A window has fewer parameters than residuals (26 against 110 for
    5 disks, H = 10), so forward mode runs a quarter of the bodies. One thread, best of 3, reverse /
    forward time (dev draw seed=2000, σ = 0.01 m): one window of 2, 3, 5 disks 0.99, 1.03, 1.11; 8
    starts of 2, 5 disks 1.07, 1.76; 60 windows 2.09. Forward mode pays off only because ``_Bodies``
    gives the constants zero tangents and the kernel keeps off torch's slow path for dual-by-plain
    arithmetic (``physics/event_loop.py``)."""
    if mode not in ("forward", "reverse"):
        raise ValueError(f"mode must be forward or reverse, got {mode!r}")
    return (_forward_jacobians if mode == "forward" else _reverse_jacobians)(stacks, radii, boxes, dt, frames)


def _reverse_jacobians(stacks, radii, boxes, dt, frames) -> list[tuple[np.ndarray, np.ndarray]]:
    copies, sizes = [], []
    for stack, r in zip(stacks, radii):
        m = 2 * len(r) * (frames + 1)
        copies.append(torch.tensor(stack, dtype=torch.float64).repeat_interleave(m, dim=0).requires_grad_())
        sizes.append((len(stack), m))
    outs = stacked_frames(copies, radii, boxes, dt, frames)
    outs = [out.reshape(s, m, m) for out, (s, m) in zip(outs, sizes)]  # θ, copy, residual
    sum(out.diagonal(dim1=1, dim2=2).sum() for out in outs).backward()
    return [(out[:, 0].detach().numpy(), c.grad.reshape(s, m, -1).numpy()) for out, c, (s, m) in zip(outs, copies, sizes)]


def _forward_jacobians(stacks, radii, boxes, dt, frames) -> list[tuple[np.ndarray, np.ndarray]]:
    duals, sizes, out = [], [], []
    with torch.no_grad(), fwAD.dual_level():
        for stack in stacks:
            s, p = stack.shape
            primal = torch.tensor(stack, dtype=torch.float64).repeat_interleave(p, dim=0)  # θ, copy
            duals.append(fwAD.make_dual(primal, torch.eye(p, dtype=torch.float64).repeat(s, 1)))
            sizes.append((s, p))
        for run, (s, p) in zip(stacked_frames(duals, radii, boxes, dt, frames), sizes):
            primal, tangent = fwAD.unpack_dual(run)
            flat, jac = primal.reshape(s, p, -1)[:, 0], tangent.reshape(s, p, -1).transpose(1, 2)  # (S, M), (S, M, P)
            out.append((flat.numpy().copy(), jac.numpy().copy()))
    return out

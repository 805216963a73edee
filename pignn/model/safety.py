"""Postprocess guards of a learned simulator: the box safety nets and the divergence guard of a rollout.

A trained model should never need them; they guarantee that no body ends outside its box and that
a rollout that blows up is held and reported, whatever the network predicts.
"""
from __future__ import annotations

import warnings
from dataclasses import replace
from typing import Callable

import torch
from torch import Tensor

from ..physics.neighbours import NeighbourList
from .state import State, StepOutput

DIVERGE_FACTOR = 100.0  # a scene whose speed exceeds this × its initial max speed has diverged


def guarded_rollout(step: Callable[[State], StepOutput], state: State, steps: int,
                    vel_scale: Tensor) -> tuple[Tensor, Tensor, Tensor]:
    """positions (T+1, N, 2), velocities (T+1, N, 2) float64, diverged (B,) bool; frame 0 = input.

    A scene whose state turns non-finite or whose speed exceeds DIVERGE_FACTOR × its initial max
    speed (at least × the fitted velocity scale ``vel_scale``) is marked diverged and held at its
    last good state; one warning names how many scenes diverged.
    """
    b = state.num_scenes
    speed0 = state.vel.double().norm(dim=1)
    vmax = torch.zeros(b, dtype=torch.float64, device=speed0.device)
    vmax = vmax.scatter_reduce(0, state.batch, speed0, "amax")
    limit = DIVERGE_FACTOR * torch.maximum(vmax, vel_scale.to(vmax))
    diverged = torch.zeros(b, dtype=torch.bool, device=speed0.device)
    cur = replace(state, pos=state.pos.double(), vel=state.vel.double(), neighbours=NeighbourList())
    ps, vs = [cur.pos], [cur.vel]
    for _ in range(steps):
        out = step(cur)
        ok = torch.isfinite(out.pos).all(1) & torch.isfinite(out.vel).all(1)
        ok &= out.vel.norm(dim=1) <= limit[state.batch]  # NaN compares False
        bad = torch.zeros(b, dtype=torch.bool, device=ok.device).index_put(
            (state.batch[~ok],), torch.tensor(True, device=ok.device))
        diverged |= bad
        hold = diverged[state.batch][:, None]
        cur = replace(cur, pos=torch.where(hold, cur.pos, out.pos), vel=torch.where(hold, cur.vel, out.vel))
        ps.append(cur.pos)
        vs.append(cur.vel)
    if diverged.any():
        warnings.warn(f"learned rollout: {int(diverged.sum())} of {b} scenes diverged "
                      f"(non-finite or > {DIVERGE_FACTOR:g}x initial speed); held at their "
                      "last good state", RuntimeWarning, stacklevel=3)
    return torch.stack(ps), torch.stack(vs), diverged


def clamp_to_box(pos: Tensor, state: State) -> Tensor:
    """Safety net of a model with exact kinematics: positions clamped into the box, nothing else.

    The event loop finds every wall contact, so a body can only be outside by round-off; the net
    reads no e and touches no velocity (a body left moving outward meets the wall at the start
    of the next frame, and the learned response answers it). Free-space scenes are untouched."""
    if state.box is None:
        return pos
    bb = state.box[state.batch].to(pos)
    r = state.radius.to(pos)[:, None]
    lo, hi = bb[:, :2] + r, bb[:, 2:] - r
    return torch.where(torch.isfinite(bb[:, :2]), torch.minimum(torch.maximum(pos, lo), hi), pos)


def keep_in_box(pos: Tensor, vel: Tensor, state: State) -> tuple[Tensor, Tensor]:
    """Safety net: a body past a wall is reflected back inside (by e × its excursion, then
    clamped to the box) and its outward normal velocity reversed and scaled by e.

    The wall ghosts should make this a no-op for a trained model; it guarantees that no
    body ends outside the box whatever the network predicts. Free-space scenes (NaN box
    rows) and ``box=None`` are untouched.
    """
    if state.box is None:
        return pos, vel
    bb = state.box[state.batch].to(pos)
    r, e = state.radius.to(pos)[:, None], state.restitution.to(pos)[:, None]
    lo, hi = bb[:, :2] + r, bb[:, 2:] - r
    below, above = pos < lo, pos > hi  # NaN bounds compare False
    pos = torch.where(below, lo + e * (lo - pos), pos)
    pos = torch.where(above, hi - e * (pos - hi), pos)
    boxed = torch.isfinite(bb[:, :2])
    pos = torch.where(boxed, torch.minimum(torch.maximum(pos, lo), hi), pos)
    vel = torch.where(below & (vel < 0), -e * vel, vel)
    vel = torch.where(above & (vel > 0), -e * vel, vel)
    return pos, vel

"""Postprocess guards of a learned simulator: the box safety nets and the divergence guard of a rollout.

A trained model should never need them; they guarantee that no body ends outside its box and that
a rollout that blows up is held and reported, whatever the network predicts.
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass, replace
from typing import Callable

import torch
from torch import Tensor

from ..physics.neighbours import NeighbourList
from .state import State, StepOutput

DIVERGE_FACTOR = 100.0  # a scene whose speed exceeds this × its initial max speed has diverged


@dataclass
class RolloutFrames:
    """A batched rollout: pos, vel (T+1, N, 2) float64, diverged (B,) bool; frame 0 = input. Rough
    disks: spin (T+1, N) and angle (T+1, N) (0 at frame 0); None for a smooth batch."""

    pos: Tensor
    vel: Tensor
    diverged: Tensor
    spin: Tensor | None = None
    angle: Tensor | None = None


def guarded_rollout(step: Callable[[State], StepOutput], state: State, steps: int,
                    vel_scale: Tensor) -> RolloutFrames:
    """The frames of ``steps`` calls of ``step`` from ``state`` (see :class:`RolloutFrames`).

    A scene whose state turns non-finite or whose speed exceeds DIVERGE_FACTOR × its initial max
    speed (at least × the fitted velocity scale ``vel_scale``) is marked diverged and held at its
    last good state; one warning names how many scenes diverged. A model that does not turn disks
    (its step gives no spin) keeps each ω and turns it at that rate.
    """
    b = state.num_scenes
    speed0 = state.vel.double().norm(dim=1)
    vmax = torch.zeros(b, dtype=torch.float64, device=speed0.device)
    vmax = vmax.scatter_reduce(0, state.batch, speed0, "amax")
    limit = DIVERGE_FACTOR * torch.maximum(vmax, vel_scale.to(vmax))
    diverged = torch.zeros(b, dtype=torch.bool, device=speed0.device)
    cur = replace(state, pos=state.pos.double(), vel=state.vel.double(), neighbours=NeighbourList())
    ps, vs = [cur.pos], [cur.vel]
    rough = state.spin is not None
    if rough:
        cur = replace(cur, spin=state.spin.double(), friction=state.friction.double())
        ws, angles = [cur.spin], [torch.zeros_like(cur.spin)]
    for _ in range(steps):
        out = step(cur)
        ok = torch.isfinite(out.pos).all(1) & torch.isfinite(out.vel).all(1)
        ok &= out.vel.norm(dim=1) <= limit[state.batch]  # NaN compares False
        if rough:
            spin, turn = (cur.spin, cur.spin * step.dt) if out.spin is None else (out.spin, out.turn)
            ok &= torch.isfinite(spin) & torch.isfinite(turn)
        bad = torch.zeros(b, dtype=torch.bool, device=ok.device).index_put(
            (state.batch[~ok],), torch.tensor(True, device=ok.device))
        diverged |= bad
        hold = diverged[state.batch][:, None]
        cur = replace(cur, pos=torch.where(hold, cur.pos, out.pos), vel=torch.where(hold, cur.vel, out.vel))
        ps.append(cur.pos)
        vs.append(cur.vel)
        if rough:
            cur = replace(cur, spin=torch.where(hold[:, 0], cur.spin, spin))
            ws.append(cur.spin)
            angles.append(torch.where(hold[:, 0], angles[-1], angles[-1] + turn))
    if diverged.any():
        warnings.warn(f"learned rollout: {int(diverged.sum())} of {b} scenes diverged "
                      f"(non-finite or > {DIVERGE_FACTOR:g}x initial speed); held at their "
                      "last good state", RuntimeWarning, stacklevel=3)
    if not rough:
        return RolloutFrames(torch.stack(ps), torch.stack(vs), diverged)
    return RolloutFrames(torch.stack(ps), torch.stack(vs), diverged, torch.stack(ws), torch.stack(angles))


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

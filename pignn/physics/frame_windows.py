"""A frame solver window's results for the whole batch, and the frame's contacts merged from them.

``frame_solver._Frame`` solves a frame window by window; each window's contacts are kept as
records keyed by pair (i·N + j) and by wall (body·4 + side), so a local re-solve can drop a
cluster's records whole and the frame can sum them per pair at the end.
"""
from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor


@dataclass
class Window:
    """A window solved for the whole batch: pos, vel, peak speed (N,); the contacts as records, one a
    contact in event order (pair keys i·N + j, wall keys body·4 + side, each with impulse, shift −t·J,
    time; a key repeats where a pair touched twice); per unit its representative body (the lowest),
    events and capped. Records of a unit are kept or dropped whole. Rough disks: spin ω and the angle
    turned in the window (N,) each (None for a smooth batch)."""

    pos: Tensor
    vel: Tensor
    peak: Tensor
    pair_key: Tensor
    pair_rec: tuple
    wall_key: Tensor
    wall_rec: tuple
    unit_rep: Tensor
    unit_count: Tensor
    unit_capped: Tensor
    spin: Tensor | None = None
    turn: Tensor | None = None

    def spliced(self, new: "Window", redo: Tensor, n: int) -> "Window":
        """This window with the bodies ``redo`` (N,) bool (whole units) taken from ``new``."""
        keep_p, keep_w, keep_u = ~redo[self.pair_key // n], ~redo[self.wall_key // 4], ~redo[self.unit_rep]
        cat = lambda old, fresh, keep: torch.cat([old[keep], fresh])
        recs = lambda old, fresh, keep: tuple(cat(a, c, keep) for a, c in zip(old, fresh))
        rough = () if self.spin is None else (torch.where(redo, new.spin, self.spin), torch.where(redo, new.turn, self.turn))
        return Window(torch.where(redo[:, None], new.pos, self.pos), torch.where(redo[:, None], new.vel, self.vel),
                      torch.where(redo, new.peak, self.peak), cat(self.pair_key, new.pair_key, keep_p),
                      recs(self.pair_rec, new.pair_rec, keep_p), cat(self.wall_key, new.wall_key, keep_w),
                      recs(self.wall_rec, new.wall_rec, keep_w), cat(self.unit_rep, new.unit_rep, keep_u),
                      cat(self.unit_count, new.unit_count, keep_u), cat(self.unit_capped, new.unit_capped, keep_u),
                      *rough)


def merged(keys: list[Tensor], records: list[tuple], width: int) -> tuple[Tensor, ...]:
    """Records of several windows summed per key, in the order given: (key // width, key % width, impulse
    (K, 2) summed, shift (K, 2) summed, first time (K,)), keys ascending. Records that already hold each
    key once, in order (one window, one contact a pair), are returned as they are."""
    if len(keys) == 1 and bool((keys[0][1:] > keys[0][:-1]).all()):
        return (keys[0] // width, keys[0] % width, *records[0])
    key, at = torch.unique(torch.cat(keys), return_inverse=True)
    imp, shift, time = (torch.cat(x) for x in zip(*records))
    zero = torch.zeros(len(key), 2, dtype=imp.dtype, device=imp.device)
    first = torch.full((len(key),), torch.inf, dtype=imp.dtype, device=imp.device)
    return (key // width, key % width, zero.index_add(0, at, imp), zero.index_add(0, at, shift),
            first.scatter_reduce(0, at, time, "amin"))

"""Observed scenes (DESIGN §1, §7): radii and noisy positions of frames 0..H, nothing else.

An :class:`Observation` is validated where it is built, like a ``Scene``: bad input raises
``ValueError`` naming the source (``file`` or ``file:line``), the frame or body, and the field,
so the CLI can show it as one line and exit 2. Observations the program makes itself (the
observed suite, with its own noise) are built with :meth:`Observation.trusted` and move on
unchecked (STYLE: check user input where it enters).
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from pignn.physics.scene import DEFAULT_DT

H_RANGE = (3, 20)  # supported windows: frames 0..H with H in this range (4 to 21 frames)
OVERLAP_SHARE = 0.10  # an observed overlap deeper than this share of the smaller radius is refused
FIELDS = ("radii", "observed", "dt", "box", "noise")


@dataclass(frozen=True, eq=False)
class Observation:
    """radii (N,) m; observed (H+1, N, 2) m, frame k at t = k·dt; box (xmin, ymin, xmax, ymax) or
    None; noise σ (m) if the tracker knows it, else None."""

    radii: np.ndarray
    observed: np.ndarray
    dt: float = DEFAULT_DT
    box: tuple | None = None
    noise: float | None = None
    source: str = field(default="observation", compare=False, repr=False)

    def __post_init__(self):
        where = self.source
        radii = _radii(self.radii, where)
        observed = _frames(self.observed, len(radii), where)
        dt = _scalar(self.dt, "dt", where)
        if dt <= 0:
            raise ValueError(f"{where}: field 'dt' must be > 0, got {dt:g}")
        noise = None if self.noise is None else _scalar(self.noise, "noise", where)
        if noise is not None and noise < 0:
            raise ValueError(f"{where}: field 'noise' must be >= 0, got {noise:g}")
        box = None if self.box is None else _box(self.box, where)
        _check_overlaps(observed, radii, where)
        self._freeze(radii, observed, dt, box, noise)

    @classmethod
    def trusted(cls, radii, observed, dt=DEFAULT_DT, box=None, noise=None, source="observation"):
        """An observation the program made itself (noise drawn on exact frames): not validated,
        since σ = 0.02 m on a 0.2 m disk at contact makes overlaps the user check would refuse."""
        obs = object.__new__(cls)
        object.__setattr__(obs, "source", source)
        obs._freeze(np.array(radii, float), np.array(observed, float), float(dt),
                    None if box is None else tuple(map(float, box)), noise)
        return obs

    def _freeze(self, radii, observed, dt, box, noise) -> None:
        for name, value in (("radii", radii), ("observed", observed)):
            value.setflags(write=False)
            object.__setattr__(self, name, value)
        object.__setattr__(self, "dt", dt)
        object.__setattr__(self, "box", box)
        object.__setattr__(self, "noise", None if noise is None else float(noise))

    @property
    def n(self) -> int:
        return len(self.radii)

    @property
    def window(self) -> int:
        """H: the last observed frame."""
        return len(self.observed) - 1

    @classmethod
    def from_dict(cls, data, source: str = "observation") -> "Observation":
        if not isinstance(data, dict):
            raise ValueError(f"{source}: an observation must be a JSON object")
        for key in ("radii", "observed"):
            if key not in data:
                raise ValueError(f"{source}: missing field '{key}'")
        unknown = sorted(set(data) - set(FIELDS))
        if unknown:
            raise ValueError(f"{source}: unknown field '{unknown[0]}'")
        return cls(data["radii"], data["observed"], data.get("dt", DEFAULT_DT), data.get("box"),
                   data.get("noise"), source)

    def to_dict(self) -> dict:
        d = {"radii": self.radii.tolist(), "observed": self.observed.tolist(), "dt": self.dt,
             "box": None if self.box is None else list(self.box)}
        if self.noise is not None:
            d["noise"] = self.noise
        return d


def _scalar(value, name: str, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ValueError(f"{where}: field '{name}' must be a number, got {value!r:.40}")
    try:
        value = float(value)
    except OverflowError:
        raise ValueError(f"{where}: field '{name}' holds a number too large for a float") from None
    if not math.isfinite(value):
        raise ValueError(f"{where}: field '{name}' is not finite (NaN or inf)")
    return value


def _radii(value, where: str) -> np.ndarray:
    if not isinstance(value, (list, tuple, np.ndarray)) or len(value) == 0:
        raise ValueError(f"{where}: field 'radii' must be a non-empty list of numbers")
    radii = np.array([_scalar(r, "radii", f"{where}: body {i}") for i, r in enumerate(value)])
    bad = np.flatnonzero(radii <= 0)
    if bad.size:
        raise ValueError(f"{where}: body {bad[0]}: field 'radii' must be > 0, got {radii[bad[0]]:g}")
    return radii


def _frames(value, n: int, where: str) -> np.ndarray:
    """(H+1, N, 2) from nested lists; ragged frames, a bad [x, y] or a window outside H_RANGE refused."""
    lo, hi = H_RANGE
    if not isinstance(value, (list, tuple, np.ndarray)):
        raise ValueError(f"{where}: field 'observed' must be a list of frames, each [[x, y] × N]")
    if not lo + 1 <= len(value) <= hi + 1:
        raise ValueError(f"{where}: field 'observed' holds {len(value)} frames (H = {len(value) - 1}); "
                         f"supported windows are H = {lo}..{hi} ({lo + 1} to {hi + 1} frames)")
    frames = np.empty((len(value), n, 2))
    for k, frame in enumerate(value):
        here = f"{where}: frame {k}"
        if not isinstance(frame, (list, tuple, np.ndarray)) or len(frame) != n:
            got = len(frame) if isinstance(frame, (list, tuple, np.ndarray)) else repr(frame)[:40]
            raise ValueError(f"{here}: field 'observed' has {got} positions for {n} radii")
        for i, xy in enumerate(frame):
            if not isinstance(xy, (list, tuple, np.ndarray)) or len(xy) != 2:
                raise ValueError(f"{here}: body {i}: field 'observed' must be [x, y], got {xy!r:.40}")
            frames[k, i] = [_scalar(c, "observed", f"{here}: body {i}") for c in xy]
    return frames


def _box(box, where: str) -> tuple:
    if not isinstance(box, (list, tuple, np.ndarray)) or len(box) != 4:
        raise ValueError(f"{where}: field 'box' must be [xmin, ymin, xmax, ymax] or null")
    xmin, ymin, xmax, ymax = (_scalar(b, "box", where) for b in box)
    if xmax <= xmin or ymax <= ymin:
        raise ValueError(f"{where}: field 'box' must have xmax > xmin and ymax > ymin")
    return xmin, ymin, xmax, ymax


def _check_overlaps(observed: np.ndarray, radii: np.ndarray, where: str) -> None:
    """Refuse a frame where two disks overlap by more than OVERLAP_SHARE of the smaller radius:
    tracker noise makes shallow overlaps at contact, a deep one is a wrong track or wrong radii."""
    i, j = np.triu_indices(len(radii), k=1)
    if not len(i):
        return
    dist = np.linalg.norm(observed[:, j] - observed[:, i], axis=-1)  # (H+1, P)
    depth = radii[i] + radii[j] - dist
    bad = depth > OVERLAP_SHARE * np.minimum(radii[i], radii[j])
    if bad.any():
        k, p = np.argwhere(bad)[0]
        share = depth[k, p] / min(radii[i[p]], radii[j[p]])
        raise ValueError(f"{where}: frame {k}: bodies {i[p]} and {j[p]} overlap by {depth[k, p]:.3g} m "
                         f"({100 * share:.0f} % of the smaller radius; at most {100 * OVERLAP_SHARE:.0f} %) "
                         f"(field 'observed')")


def read_observations(path) -> list[Observation]:
    """Observations from a ``.json`` (one) or ``.jsonl`` (one a line) file; a bad line raises
    ValueError naming ``file:line`` before anything is returned."""
    path = Path(path)
    if path.suffix not in (".json", ".jsonl"):
        raise ValueError(f"observed={path}: must end in .json or .jsonl")
    if not path.is_file():
        raise ValueError(f"{path}: no such file")
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError as err:
        raise ValueError(f"{path}: unreadable JSON (not UTF-8 text: byte {err.start})") from None
    if path.suffix == ".json":
        return [Observation.from_dict(_json(text, str(path)), str(path))]
    out = []
    for lineno, line in enumerate(text.split("\n"), start=1):  # "\n" only: keeps line numbers honest
        if line.strip():
            where = f"{path}:{lineno}"
            out.append(Observation.from_dict(_json(line, where), where))
    if not out:
        raise ValueError(f"{path}: holds no observations")
    return out


def _json(text: str, where: str):
    try:
        return json.loads(text)
    except json.JSONDecodeError as err:
        raise ValueError(f"{where}: unreadable JSON ({err.msg} at line {err.lineno} column {err.colno})") from None

"""Scenes and trajectories: the state of DESIGN §1 and the file formats of §7.

A :class:`Scene` is validated when it is built: every bad input raises
``ValueError`` with a message that names the source, the body and the field,
so the CLIs can print it as one line and exit with status 2.
"""
from __future__ import annotations

import copy
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, Sequence

import numpy as np

DEFAULT_DT = 0.1  # s, one frame
DEFAULT_STEPS = 50  # frames in a rollout
OVERLAP_TOL = 1e-9  # m; touching disks (gap within this) are allowed, overlapping ones are not
ELASTIC_TOL = 1e-12  # restitution this close to 1 counts as elastic (a value read back from text may miss 1)


def is_elastic(restitution: float) -> bool:
    """Whether a scene's e counts as elastic: the one rule of the audit, the metrics and the tests."""
    return abs(float(restitution) - 1.0) < ELASTIC_TOL


def _number(x, name: str, where: str) -> float:
    """One JSON number as a float; strings, booleans and ints too big for a float are refused."""
    if isinstance(x, (bool, np.bool_)) or not isinstance(x, (int, float, np.integer, np.floating)):
        raise ValueError(f"{where}: field '{name}' must hold numbers, got {x!r:.40}")
    try:
        return float(x)
    except OverflowError:
        raise ValueError(f"{where}: field '{name}' holds a number too large for a float") from None


def _as_array(value, name: str, shape_tail: tuple, where: str) -> np.ndarray:
    """Float64 array (a copy) with a trailing shape, or a ValueError naming the field and the body."""
    if (isinstance(value, np.ndarray) and value.dtype.kind in "fiu"
            and value.ndim == 1 + len(shape_tail) and value.shape[1:] == shape_tail):
        arr = np.array(value, dtype=np.float64)  # a copy: the Scene freezes its arrays, not the caller's
    else:
        arr = _rows_as_array(value, name, shape_tail, where)
    bad = np.flatnonzero(~np.isfinite(arr).all(axis=tuple(range(1, arr.ndim))))  # per body; safe for N = 0
    if bad.size:
        raise ValueError(f"{where}: body {bad[0]}: field '{name}' is not finite (NaN or inf)")
    return arr


def _rows_as_array(value, name: str, shape_tail: tuple, where: str) -> np.ndarray:
    """The slow path, row by row, so that the message names the first bad body.

    ``np.asarray(..., dtype=float)`` alone would quietly accept ``"1.5"`` and ``true``.
    """
    if isinstance(value, np.ndarray):
        value = value.tolist()
    want = "a list of numbers" if not shape_tail else "a list of [x, y] pairs"
    if not isinstance(value, (list, tuple)):
        raise ValueError(f"{where}: field '{name}' must be {want}, got {value!r:.40}")
    rows = []
    for i, row in enumerate(value):
        here = f"{where}: body {i}"
        if not shape_tail:
            rows.append(_number(row, name, here))
            continue
        if isinstance(row, np.ndarray):
            row = row.tolist()
        if not isinstance(row, (list, tuple)) or len(row) != shape_tail[0]:
            raise ValueError(f"{here}: field '{name}' must be [x, y], got {row!r:.40}")
        rows.append([_number(x, name, here) for x in row])
    return np.array(rows, dtype=np.float64).reshape((len(rows),) + shape_tail)


@dataclass(frozen=True, eq=False)
class Scene:
    """N disks in the plane.

    positions (N, 2) m, velocities (N, 2) m/s, masses (N,) kg, radii (N,) m,
    restitution e in [0, 1] for every contact (pairs and walls), optional box
    (xmin, ymin, xmax, ymax) m. ``steps`` and ``dt`` are the rollout the scene asks for.
    Rough disks (DESIGN §1): ``friction`` μ ≥ 0 (Coulomb, pairs and walls alike) and
    ``angular_velocities`` ω (N,) rad/s; both default to 0, a smooth scene. Disks are uniform,
    I = ½ m r² (:attr:`inertia`).
    """

    positions: np.ndarray
    velocities: np.ndarray
    masses: np.ndarray
    radii: np.ndarray
    restitution: float = 1.0
    box: tuple | None = None
    steps: int = DEFAULT_STEPS
    dt: float = DEFAULT_DT
    source: str = field(default="scene", compare=False, repr=False)
    friction: float = 0.0
    angular_velocities: np.ndarray | None = None

    def __post_init__(self):
        where = self.source
        pos = _as_array(self.positions, "positions", (2,), where)
        n = len(pos)
        if n == 0:
            raise ValueError(f"{where}: field 'positions' holds no bodies")
        vel = _as_array(self.velocities, "velocities", (2,), where)
        mass = _as_array(self.masses, "masses", (), where)
        rad = _as_array(self.radii, "radii", (), where)
        for name, arr in (("velocities", vel), ("masses", mass), ("radii", rad)):
            if len(arr) != n:
                raise ValueError(f"{where}: body {min(len(arr), n)}: field '{name}' has "
                                 f"{len(arr)} entries for {n} bodies")
        for name, arr in (("masses", mass), ("radii", rad)):
            bad = np.flatnonzero(arr <= 0)
            if bad.size:
                raise ValueError(f"{where}: body {bad[0]}: field '{name}' must be > 0, got {arr[bad[0]]:g}")
        e = _scalar(self.restitution, "restitution", where)
        if not 0.0 <= e <= 1.0:
            raise ValueError(f"{where}: field 'restitution' must lie in [0, 1], got {e:g}")
        steps = self.steps
        if isinstance(steps, bool) or not isinstance(steps, (int, np.integer)) or steps <= 0:
            raise ValueError(f"{where}: field 'steps' must be a positive integer, got {steps!r}")
        dt = _scalar(self.dt, "dt", where)
        if dt <= 0:
            raise ValueError(f"{where}: field 'dt' must be > 0, got {dt:g}")
        mu = _scalar(self.friction, "friction", where)
        if mu < 0:
            raise ValueError(f"{where}: field 'friction' must be >= 0, got {mu:g}")
        spin = (np.zeros(n) if self.angular_velocities is None
                else _as_array(self.angular_velocities, "angular_velocities", (), where))
        if len(spin) != n:
            raise ValueError(f"{where}: body {min(len(spin), n)}: field 'angular_velocities' has "
                             f"{len(spin)} entries for {n} bodies")
        box = None if self.box is None else _check_box(self.box, pos, rad, where)
        _check_overlaps(pos, rad, where)
        for name, value in (("positions", pos), ("velocities", vel), ("masses", mass), ("radii", rad),
                            ("angular_velocities", spin)):
            value.setflags(write=False)
            object.__setattr__(self, name, value)
        object.__setattr__(self, "friction", mu)
        object.__setattr__(self, "restitution", e)
        object.__setattr__(self, "box", box)
        object.__setattr__(self, "steps", int(steps))
        object.__setattr__(self, "dt", dt)

    @property
    def n(self) -> int:
        return len(self.positions)

    @property
    def is_rough(self) -> bool:
        """Friction or spin: the engines then track ω and angles (a smooth scene has neither)."""
        return self.friction > 0 or bool(np.any(self.angular_velocities != 0))

    @property
    def inertia(self) -> np.ndarray:
        """I = ½ m r² (N,) kg m², uniform disks."""
        return 0.5 * self.masses * self.radii**2

    # --- JSON -----------------------------------------------------------------
    @classmethod
    def from_dict(cls, data, source: str = "scene") -> "Scene":
        if not isinstance(data, dict):
            raise ValueError(f"{source}: a scene must be a JSON object")
        missing = [k for k in ("positions", "velocities", "masses", "radii") if k not in data]
        if missing:
            raise ValueError(f"{source}: missing field '{missing[0]}'")
        unknown = sorted(set(data) - {"positions", "velocities", "masses", "radii",
                                      "restitution", "box", "steps", "dt", "friction", "angular_velocities"})
        if unknown:
            raise ValueError(f"{source}: unknown field '{unknown[0]}'")
        return cls(positions=data["positions"], velocities=data["velocities"],
                   masses=data["masses"], radii=data["radii"],
                   restitution=data.get("restitution", 1.0), box=data.get("box"),
                   steps=data.get("steps", DEFAULT_STEPS), dt=data.get("dt", DEFAULT_DT),
                   source=source, friction=data.get("friction", 0.0),
                   angular_velocities=data.get("angular_velocities"))

    @classmethod
    def from_json(cls, path) -> "Scene":
        """Read one scene from a ``.json`` file (see :func:`read_scenes` for ``.jsonl``)."""
        path = Path(path)
        return cls.from_dict(_load_json(_read_text(path), str(path)), str(path))

    def to_dict(self) -> dict:
        d = {"positions": self.positions.tolist(), "velocities": self.velocities.tolist(),
             "masses": self.masses.tolist(), "radii": self.radii.tolist(),
             "restitution": self.restitution, "box": None if self.box is None else list(self.box)}
        if self.steps != DEFAULT_STEPS:
            d["steps"] = self.steps
        if self.dt != DEFAULT_DT:
            d["dt"] = self.dt
        if self.is_rough:
            d["friction"] = self.friction
            d["angular_velocities"] = self.angular_velocities.tolist()
        return d

    def to_json(self, path=None) -> str:
        text = json.dumps(self.to_dict())
        if path is not None:
            atomic_write_text(path, text + "\n")
        return text

    def with_state(self, positions, velocities, angular_velocities=None) -> "Scene":
        """The same bodies, moved to a new state given by a user: validated like any scene (see
        :meth:`with_state_unchecked` for states from inside the pipeline). ω is kept unless given."""
        spin = self.angular_velocities if angular_velocities is None else angular_velocities
        return Scene(positions, velocities, self.masses, self.radii, self.restitution,
                     self.box, self.steps, self.dt, self.source, self.friction, spin)

    def with_state_unchecked(self, positions, velocities, angular_velocities=None) -> "Scene":
        """The same bodies at a state from inside the pipeline (a truth or rollout frame).

        Not validated: such a state is not user input, and pymunk at corrected settings still
        leaves millimetre overlaps mid-rollout (DESIGN §10), which ``with_state`` would refuse.
        Only the shapes are checked, since a wrong shape is a bug in the caller.
        """
        pos = np.array(positions, dtype=np.float64)
        vel = np.array(velocities, dtype=np.float64)
        if pos.shape != self.positions.shape or vel.shape != self.velocities.shape:
            raise ValueError(f"{self.source}: with_state_unchecked needs ({self.n}, 2) positions and velocities, "
                             f"got {pos.shape} and {vel.shape}")
        spin = self.angular_velocities if angular_velocities is None else np.array(angular_velocities, np.float64)
        if spin.shape != (self.n,):
            raise ValueError(f"{self.source}: with_state_unchecked needs ({self.n},) angular velocities, "
                             f"got {spin.shape}")
        for arr in (pos, vel, spin):
            arr.setflags(write=False)
        moved = copy.copy(self)
        object.__setattr__(moved, "positions", pos)
        object.__setattr__(moved, "velocities", vel)
        object.__setattr__(moved, "angular_velocities", spin)
        return moved


def _scalar(value, name, where) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise ValueError(f"{where}: field '{name}' must be a number, got {value!r}")
    value = _number(value, name, where)
    if not math.isfinite(value):
        raise ValueError(f"{where}: field '{name}' is not finite (NaN or inf)")
    return value


def _check_box(box, pos, rad, where) -> tuple:
    if not isinstance(box, (list, tuple, np.ndarray)) or len(box) != 4:
        raise ValueError(f"{where}: field 'box' must be [xmin, ymin, xmax, ymax] or null")
    box = tuple(_scalar(b, "box", where) for b in box)
    xmin, ymin, xmax, ymax = box
    if xmax <= xmin or ymax <= ymin:
        raise ValueError(f"{where}: field 'box' must have xmax > xmin and ymax > ymin")
    lo = np.array([xmin, ymin]) + rad[:, None]
    hi = np.array([xmax, ymax]) - rad[:, None]
    out = np.flatnonzero(((pos < lo - OVERLAP_TOL) | (pos > hi + OVERLAP_TOL)).any(axis=1))
    if out.size:
        i = out[0]
        raise ValueError(f"{where}: body {i}: field 'positions' puts the disk outside the box "
                         f"({pos[i, 0]:g}, {pos[i, 1]:g}) with radius {rad[i]:g}")
    return box


def _check_overlaps(pos, rad, where) -> None:
    """Refuse overlapping disks; a k-d tree keeps this cheap for 10,000 bodies."""
    from scipy.spatial import cKDTree

    if len(pos) < 2:
        return
    tree = cKDTree(pos)
    pairs = tree.query_pairs(2.0 * rad.max(), output_type="ndarray")
    if len(pairs) == 0:
        return
    i, j = pairs[:, 0], pairs[:, 1]
    depth = rad[i] + rad[j] - np.linalg.norm(pos[i] - pos[j], axis=1)
    bad = np.flatnonzero(depth > OVERLAP_TOL)
    if bad.size:
        k = bad[np.lexsort((j[bad], i[bad]))[0]]
        raise ValueError(f"{where}: bodies {i[k]} and {j[k]} overlap by {depth[k]:.3g} m (field 'positions')")


def _read_text(path: Path) -> str | None:
    """The file's text, None if it does not exist; a file that is not UTF-8 is a ValueError naming it."""
    if not path.exists():
        return None
    try:
        return path.read_text(encoding="utf-8")
    except UnicodeDecodeError as err:
        raise ValueError(f"{path}: unreadable JSON (not UTF-8 text: byte {err.start})") from None


def _load_json(text, where):
    if text is None:
        raise ValueError(f"{where}: no such file")
    try:
        return json.loads(text)
    except json.JSONDecodeError as err:
        raise ValueError(f"{where}: unreadable JSON ({err.msg} at line {err.lineno} column {err.colno})") from None


def read_scenes(path) -> list[Scene]:
    """Scenes from a ``.json`` (one scene) or ``.jsonl`` (one scene a line) file.

    A bad line raises ValueError naming ``file:line``, before anything is returned.
    """
    path = Path(path)
    if path.suffix != ".jsonl":
        return [Scene.from_json(path)]
    text = _read_text(path)
    if text is None:
        raise ValueError(f"{path}: no such file")
    scenes = []
    # split on "\n" only: str.splitlines() also breaks at \x0c, \x1c, U+2028 ..., which would shift line numbers
    for lineno, line in enumerate(text.split("\n"), start=1):
        if not line.strip():
            continue
        where = f"{path}:{lineno}"
        scenes.append(Scene.from_dict(_load_json(line, where), where))
    if not scenes:
        raise ValueError(f"{path}: holds no scenes")
    return scenes


@dataclass
class Trajectory:
    """A rollout: positions (T+1, N, 2), velocities (T+1, N, 2); frame 0 is the input state.
    A rough scene's rollout also holds angular_velocities (T+1, N) rad/s and angles (T+1, N) rad,
    0 at frame 0 (None for a smooth scene).

    ``diverged`` is set by a learned rollout that had to stop trusting itself
    (non-finite or exploding state); the frames after that are held at the last good state.
    The counters and the timing are set by the engines that measure them (None elsewhere).
    """

    positions: np.ndarray
    velocities: np.ndarray
    dt: float = DEFAULT_DT
    diverged: bool = False
    collisions: int | None = None  # pair contacts resolved, where the engine counts them
    wall_collisions: int | None = None  # body-wall contacts resolved, where the engine counts them
    us_per_frame: float | None = None  # µs of engine stepping per frame (pymunk)
    angular_velocities: np.ndarray | None = None  # (T+1, N) rad/s, rough scenes
    angles: np.ndarray | None = None  # (T+1, N) rad turned since frame 0, rough scenes

    @property
    def steps(self) -> int:
        return len(self.positions) - 1

    def to_dict(self) -> dict:
        d = {"dt": self.dt, "positions": np.asarray(self.positions).tolist(),
             "velocities": np.asarray(self.velocities).tolist()}
        if self.angular_velocities is not None:
            d["angular_velocities"] = np.asarray(self.angular_velocities).tolist()
            d["angles"] = np.asarray(self.angles).tolist()
        if self.diverged:
            d["diverged"] = True
        return d

    @classmethod
    def from_dict(cls, d) -> "Trajectory":
        spin = d.get("angular_velocities")
        return cls(np.asarray(d["positions"], float), np.asarray(d["velocities"], float),
                   float(d.get("dt", DEFAULT_DT)), bool(d.get("diverged", False)),
                   angular_velocities=None if spin is None else np.asarray(spin, float),
                   angles=None if spin is None else np.asarray(d["angles"], float))


def write_trajectories(path, trajectories: Sequence[Trajectory]) -> None:
    """``.json`` for one trajectory, ``.jsonl`` for many; written atomically."""
    path = Path(path)
    if path.suffix == ".jsonl":
        text = "".join(json.dumps(t.to_dict()) + "\n" for t in trajectories)
    else:
        if len(trajectories) != 1:
            raise ValueError(f"{path}: {len(trajectories)} trajectories need a .jsonl output")
        text = json.dumps(trajectories[0].to_dict()) + "\n"
    atomic_write_text(path, text)


def atomic_write_text(path, text: str) -> None:
    """Write to a temporary file beside ``path`` and rename: a crash leaves no half file."""
    import os
    import tempfile

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as fh:
            fh.write(text)
        umask = os.umask(0)  # mkstemp makes the file 0600; the output gets the user's usual mode
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def stack_boxes(scenes: Iterable[Scene]):
    """Each scene's box as (B, 4) rows, NaN rows for free space; None when no scene has a box."""
    scenes = list(scenes)
    if not any(s.box is not None for s in scenes):
        return None
    return np.array([s.box if s.box is not None else (np.nan,) * 4 for s in scenes], dtype=np.float64)


def stack_spins(scenes: Iterable[Scene]):
    """Per body ω (N,) and the scene's μ (N,) for a batch, or None when every scene is smooth."""
    scenes = list(scenes)
    if not any(s.is_rough for s in scenes):
        return None
    return (np.concatenate([s.angular_velocities for s in scenes]),
            np.concatenate([np.full(s.n, s.friction) for s in scenes]))


def stack_scenes(scenes: Iterable[Scene]):
    """Concatenate scenes into flat arrays plus a per-body scene index (for batched engines)."""
    scenes = list(scenes)
    counts = np.array([s.n for s in scenes])
    return (np.concatenate([s.positions for s in scenes]), np.concatenate([s.velocities for s in scenes]),
            np.concatenate([s.masses for s in scenes]), np.concatenate([s.radii for s in scenes]),
            np.repeat(np.arange(len(scenes)), counts))

"""Seeded scene sampler: bodies placed without overlap, velocities aimed to collide.

Two layouts (``SamplerConfig.layout``): ``default`` aims most bodies at another body, in free
space or a box; ``pileup`` (DESIGN §6) aims every body at the centre of a square of side
3 + 2.2·√N m, so that contacts chain inside one frame. A crowded box is the default layout with
a box and narrow radii.

Rough disks (DESIGN §1): with ``friction`` (a μ range) or ``spin`` (the std of ω per disk) set, each
scene also draws μ ~ U[friction] and ω_i ~ N(0, spin²), *after* everything else, so a rough scene is the
smooth scene of the same stream plus its μ and ω, and a smooth config draws exactly what it drew before.

The same ``SamplerConfig`` and seed give the same scenes, bit for bit, on any
machine (NumPy's PCG64 stream). Each scene is drawn from its own child stream
(``SeedSequence(seed).spawn``), so scene k does not depend on how many scenes
were drawn before it — which lets generation run in parallel workers.
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from ..physics.scene import Scene

PLACEMENT_GAP = 0.05  # m; free space kept between disks at t = 0
MAX_PLACEMENT_TRIES = 2000
LAYOUTS = ("default", "pileup", "aimed")
AIMED_POINT_SPREAD = 0.15  # DESIGN §6 aimed: the common point is N(0, (0.15·side)²) per axis
AIMED_ANGLE_NOISE = 0.25  # rad, Gaussian, around each body's direction to the common point
AIMED_REDRAWS = 100  # an aimed scene with no contact in its horizon is redrawn, at most this often
# DESIGN §6: a pile-up square has side PILEUP_SIDE + PILEUP_SIDE_PER_ROOT_N·√N m; at N = 20 and the
# default radii that packs ~16 % of the square, loose enough to place and tight enough to chain contacts
PILEUP_SIDE = 3.0  # m
PILEUP_SIDE_PER_ROOT_N = 2.2  # m per sqrt(body)


def _data_defaults() -> dict:
    """conf/data/default.yaml: the one place the generator's ranges are written (DESIGN §1)."""
    from omegaconf import OmegaConf

    return OmegaConf.to_container(OmegaConf.load(Path(__file__).resolve().parents[1] / "conf" / "data" / "default.yaml"))


_DATA = _data_defaults()


@dataclass(frozen=True)
class SamplerConfig:
    """Ranges of the scene distribution; the ranges default to the default dataset's (conf/data/default.yaml)."""

    n_bodies: tuple = tuple(_DATA["n_bodies"])
    mass: tuple = tuple(_DATA["mass"])  # kg
    radius: tuple = tuple(_DATA["radius"])  # m
    speed: tuple = tuple(_DATA["speed"])  # m/s
    restitution: tuple = tuple(_DATA["restitution"])  # drawn uniformly per scene; (1, 1) is elastic
    box: tuple | None = None  # (xmin, ymin, xmax, ymax) or None for free space
    box_share: float = 1.0  # with a box: the share of scenes placed in it (the rest in free space)
    spread: float = 2.5  # m per sqrt(body): free-space placement radius = spread * sqrt(N)
    aim: float = 0.8  # share of bodies aimed at another body (the rest move at random)
    steps: int = 50
    dt: float = 0.1
    layout: str = "default"  # "default" | "pileup" (every body aimed at the square's centre; free space)
    pileup_noise: float = 0.05  # rad; pile-up aim drawn uniformly within ± this of the centre's direction
    # training data for chains: this share of the default layout's free-space scenes is drawn as a
    # pile-up of pileup_n_bodies disks instead (0: none, and the stream is unchanged)
    pileup_share: float = 0.0
    pileup_n_bodies: tuple = tuple(_DATA["pileup_n_bodies"])
    # a mixture of distributions: ((share, {field: value, ...}), ...), each scene drawn from one
    # component (the fields override this config's); shares are normalised; () = this config alone
    mixture: tuple = ()
    # rough disks (DESIGN §1): μ drawn uniformly per scene from this [low, high] (None: smooth disks, and
    # no extra draw), and each disk's ω drawn N(0, spin²) rad/s (0: no spin, and no extra draw)
    friction: tuple | None = _DATA.get("friction")
    spin: float = _DATA.get("spin", 0.0)  # rad/s

    def __post_init__(self):
        object.__setattr__(self, "mixture", tuple(_component(c) for c in self.mixture))
        object.__setattr__(self, "n_bodies", tuple(int(n) for n in self.n_bodies))
        for name in ("mass", "radius", "speed", "restitution"):
            lo, hi = getattr(self, name)
            if not lo <= hi:
                raise ValueError(f"sampler: '{name}' range must be [low, high] with low <= high, got {lo}, {hi}")
            object.__setattr__(self, name, (float(lo), float(hi)))
        if min(self.n_bodies) < 1:
            raise ValueError("sampler: 'n_bodies' must be >= 1")
        if self.mass[0] <= 0 or self.radius[0] <= 0:
            raise ValueError("sampler: mass and radius ranges must be > 0")
        if not (0 <= self.restitution[0] and self.restitution[1] <= 1):
            raise ValueError("sampler: restitution range must lie in [0, 1]")
        if self.box is not None:
            object.__setattr__(self, "box", tuple(float(b) for b in self.box))
        if not 0.0 <= self.box_share <= 1.0:
            raise ValueError(f"sampler: 'box_share' must lie in [0, 1], got {self.box_share}")
        if self.layout not in LAYOUTS:
            raise ValueError(f"sampler: 'layout' must be one of {', '.join(LAYOUTS)}, got {self.layout!r}")
        if self.layout == "pileup" and self.box is not None:
            raise ValueError("sampler: layout 'pileup' places disks in free space; set 'box' to null")
        object.__setattr__(self, "pileup_n_bodies", tuple(int(n) for n in self.pileup_n_bodies))
        if not 0.0 <= self.pileup_share <= 1.0:
            raise ValueError(f"sampler: 'pileup_share' must lie in [0, 1], got {self.pileup_share}")
        if not self.pileup_n_bodies or min(self.pileup_n_bodies) < 1:
            raise ValueError("sampler: 'pileup_n_bodies' must be a list of body counts >= 1")
        if not 0.0 <= self.pileup_noise < np.pi:
            raise ValueError(f"sampler: 'pileup_noise' must lie in [0, pi) rad, got {self.pileup_noise}")
        object.__setattr__(self, "friction", _friction_range(self.friction))
        if isinstance(self.spin, bool) or not isinstance(self.spin, (int, float)) or not 0.0 <= self.spin < np.inf:
            raise ValueError(f"sampler: 'spin' (the std of ω per disk) must be a number >= 0 rad/s, got {self.spin!r}")
        object.__setattr__(self, "spin", float(self.spin))

    @property
    def rough(self) -> bool:
        """Whether its scenes draw μ and ω (rough disks); a smooth config's stream is the one it always was."""
        return self.friction is not None or self.spin > 0


def _friction_range(value) -> tuple | None:
    """None (smooth) from None, 0 or [0, 0]; (μ, μ) from a number; else a checked [low, high]."""
    bounds = (value, value) if isinstance(value, (int, float)) and not isinstance(value, bool) else value
    if bounds is None:
        return None
    ok = (isinstance(bounds, (list, tuple)) and len(bounds) == 2
          and all(isinstance(b, (int, float)) and not isinstance(b, bool) for b in bounds)
          and 0 <= bounds[0] <= bounds[1] < np.inf)
    if not ok:
        raise ValueError("sampler: 'friction' must be null, a number μ >= 0 or [low, high] with "
                         f"0 <= low <= high, got {value!r}")
    return None if bounds[1] == 0 else (float(bounds[0]), float(bounds[1]))


def _component(component) -> tuple:
    """One mixture component as (share, {field: value}), checked when the config is built; given as
    that pair or as the YAML form {share: S, field: value, ...} (conf/data, conf/scene_suites)."""
    if isinstance(component, dict):
        overrides = dict(component)
        if "share" not in overrides:
            raise ValueError(f"sampler: a mixture component needs a 'share', got {component!r}")
        share = overrides.pop("share")
    else:
        share, overrides = component
        overrides = dict(overrides)
    if "mixture" in overrides:
        raise ValueError("sampler: a mixture component cannot hold a mixture of its own")
    if not float(share) > 0:
        raise ValueError(f"sampler: mixture shares must be > 0, got {share}")
    fields = {k: tuple(v) if isinstance(v, list) else v for k, v in overrides.items()}
    unknown = set(fields) - set(SamplerConfig.__dataclass_fields__)
    if unknown:
        raise ValueError(f"sampler: unknown mixture field(s) {', '.join(sorted(unknown))}")
    return float(share), fields


def pileup_half_side(n: int) -> float:
    """Half the side (m) of the square a pile-up of ``n`` disks is placed in, centred on the origin."""
    return 0.5 * (PILEUP_SIDE + PILEUP_SIDE_PER_ROOT_N * np.sqrt(n))


def sample_scene(cfg: SamplerConfig, rng: np.random.Generator) -> Scene:
    """One scene; raises ValueError if the bodies cannot be placed without overlap."""
    if cfg.mixture:
        shares = np.array([share for share, _ in cfg.mixture])
        pick = int(rng.choice(len(shares), p=shares / shares.sum()))
        return sample_scene(replace(cfg, mixture=(), **cfg.mixture[pick][1]), rng)
    scene = _sample_smooth(cfg, rng)
    return _roughen(scene, cfg, rng) if cfg.rough else scene


def _roughen(scene: Scene, cfg: SamplerConfig, rng: np.random.Generator) -> Scene:
    """The scene with μ ~ U[cfg.friction] and ω_i ~ N(0, cfg.spin²), drawn in that order (each only if set).
    Drawn last: spin and friction act only at contacts, so an aimed scene's contact test holds for it too."""
    mu = float(rng.uniform(*cfg.friction)) if cfg.friction is not None else 0.0
    omega = rng.normal(0.0, cfg.spin, scene.n) if cfg.spin > 0 else np.zeros(scene.n)
    return replace(scene, friction=mu, angular_velocities=omega)


def _sample_smooth(cfg: SamplerConfig, rng: np.random.Generator) -> Scene:
    """One smooth scene of ``cfg``'s layout (no mixture)."""
    if cfg.layout == "pileup":
        return _sample_pileup(cfg, rng)
    if cfg.layout == "aimed":
        return _sample_aimed(cfg, rng)
    n = int(rng.choice(cfg.n_bodies))
    # draw only when the share is partial, so that pure-box and free-space streams are unchanged
    boxed = cfg.box is not None and (cfg.box_share >= 1.0 or rng.uniform() < cfg.box_share)
    box = cfg.box if boxed else None
    if not boxed and cfg.pileup_share > 0 and rng.uniform() < cfg.pileup_share:
        return _sample_pileup(replace(cfg, n_bodies=cfg.pileup_n_bodies), rng)
    masses = rng.uniform(*cfg.mass, size=n)
    radii = rng.uniform(*cfg.radius, size=n)
    positions = _place(n, radii, box, cfg.spread, rng)
    speeds = rng.uniform(*cfg.speed, size=n)
    velocities = _aim(positions, speeds, cfg.aim, rng)
    e = float(rng.uniform(*cfg.restitution))
    return Scene(positions, velocities, masses, radii, restitution=e, box=box,
                 steps=cfg.steps, dt=cfg.dt, source="sampler")


def _sample_pileup(cfg: SamplerConfig, rng: np.random.Generator) -> Scene:
    """Disks in the pile-up square, each aimed at its centre (the origin) within ± pileup_noise."""
    n = int(rng.choice(cfg.n_bodies))
    masses = rng.uniform(*cfg.mass, size=n)
    radii = rng.uniform(*cfg.radius, size=n)
    half = pileup_half_side(n)
    positions = _place(n, radii, (-half, -half, half, half), cfg.spread, rng)
    speeds = rng.uniform(*cfg.speed, size=n)
    angles = np.arctan2(-positions[:, 1], -positions[:, 0]) + rng.uniform(-cfg.pileup_noise, cfg.pileup_noise, n)
    velocities = speeds[:, None] * np.stack([np.cos(angles), np.sin(angles)], axis=1)
    e = float(rng.uniform(*cfg.restitution))
    return Scene(positions, velocities, masses, radii, restitution=e, box=None,
                 steps=cfg.steps, dt=cfg.dt, source="sampler:pileup")


def _sample_aimed(cfg: SamplerConfig, rng: np.random.Generator) -> Scene:
    """DESIGN §6 *aimed*: disks placed uniformly (gap ≥ 0.05 m) in the pile-up square, every one aimed
    at one common point drawn near the centre, with Gaussian angular noise; in a box when ``box`` is
    set (then placed in it). Redrawn until the exact engine sees a contact within the horizon."""
    from ..physics.exact import rollout  # the reference engine: an aimed scene is kept only if it collides

    for _ in range(AIMED_REDRAWS):
        n = int(rng.choice(cfg.n_bodies))
        masses, radii = rng.uniform(*cfg.mass, size=n), rng.uniform(*cfg.radius, size=n)
        half = pileup_half_side(n)
        region = cfg.box if cfg.box is not None else (-half, -half, half, half)
        positions = _place(n, radii, region, cfg.spread, rng)
        side = min(region[2] - region[0], region[3] - region[1])
        centre = np.array([(region[0] + region[2]) / 2, (region[1] + region[3]) / 2])
        target = centre + rng.normal(0.0, AIMED_POINT_SPREAD * side, size=2)
        d = target - positions
        angles = np.arctan2(d[:, 1], d[:, 0]) + rng.normal(0.0, AIMED_ANGLE_NOISE, n)
        velocities = rng.uniform(*cfg.speed, size=n)[:, None] * np.stack([np.cos(angles), np.sin(angles)], 1)
        e = float(rng.uniform(*cfg.restitution))
        scene = Scene(positions, velocities, masses, radii, restitution=e, box=cfg.box,
                      steps=cfg.steps, dt=cfg.dt, source="sampler:aimed")
        if n < 2 or rollout(scene, cfg.steps).collisions > 0:
            return scene
    raise ValueError(f"sampler: no colliding aimed scene in {AIMED_REDRAWS} draws; widen the speed range")


# Every consumer of scenes draws from its own stream, ``sample_scenes(cfg, n, [seed, STREAMS[name]])``,
# so that no probe or suite ever scores a model on the scenes of its own training split (and the
# same seed still gives the same scenes everywhere). The suites of pignn.benches.evaluate use 7 as well,
# except those that name a ``stream`` of their own (conf/scene_suites/design.yaml: the rough suites).
STREAMS = {"train": 0, "val": 1, "test": 2, "evaluate": 7, "stability": 11, "refit": 13, "refit_check": 14}


def sample_scenes(cfg: SamplerConfig, count: int, seed: int, start: int = 0) -> list[Scene]:
    """Scenes ``start .. start+count-1`` of the stream for ``seed`` (independent of ``start``)."""
    children = np.random.SeedSequence(seed).spawn(start + count)[start:]
    return [sample_scene(cfg, np.random.default_rng(child)) for child in children]


def _place(n, radii, box, spread, rng) -> np.ndarray:
    if box is None:
        half = spread * np.sqrt(n)
        lo, hi = np.full(2, -half), np.full(2, half)
    else:
        lo, hi = np.array(box[:2]), np.array(box[2:])
    pos = np.zeros((n, 2))
    for i in range(n):
        for _ in range(MAX_PLACEMENT_TRIES):
            p = rng.uniform(lo + radii[i] + PLACEMENT_GAP, hi - radii[i] - PLACEMENT_GAP)
            if i == 0 or np.all(np.linalg.norm(pos[:i] - p, axis=1) > radii[:i] + radii[i] + PLACEMENT_GAP):
                pos[i] = p
                break
        else:
            raise ValueError(f"sampler: cannot place {n} disks without overlap; widen the box or spread")
    return pos


def _aim(pos, speeds, aim, rng) -> np.ndarray:
    """Point most bodies at another body (with jitter), so that most scenes collide."""
    n = len(pos)
    angles = rng.uniform(0, 2 * np.pi, size=n)
    if n > 1:
        aimed = rng.uniform(size=n) < aim
        for i in np.flatnonzero(aimed):
            j = rng.choice([k for k in range(n) if k != i])
            d = pos[j] - pos[i]
            angles[i] = np.arctan2(d[1], d[0]) + rng.normal(0.0, 0.15)
    return speeds[:, None] * np.stack([np.cos(angles), np.sin(angles)], axis=1)

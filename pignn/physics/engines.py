"""One entry point for every ground-truth engine: ``simulate(scene, steps, engine)``."""
from __future__ import annotations

from typing import Sequence

from .scene import Scene, Trajectory

ENGINES = ("exact", "solver", "pymunk", "pymunk_naive")


def simulate(scene: Scene | Sequence[Scene], steps: int | None = None, engine: str = "exact",
             **options) -> Trajectory | list[Trajectory]:
    """Roll a scene (or a list of scenes) out for ``steps`` frames of ``scene.dt``.

    engine: ``exact`` (event-driven, the truth), ``solver`` (the batched torch frame solver: exact to
    round-off, all scenes in one batch), ``pymunk`` (corrected settings),
    ``pymunk_naive`` (what a newcomer writes). ``options`` go to the engine
    (e.g. ``substeps=`` for pymunk). Returns a :class:`Trajectory` per scene.
    """
    if engine not in ENGINES:
        raise ValueError(f"engine must be one of {', '.join(ENGINES)}, got {engine!r}")
    if isinstance(scene, Scene):
        return simulate([scene], steps, engine, **options)[0]
    scenes = list(scene)
    if steps is not None and (isinstance(steps, bool) or not isinstance(steps, int) or steps <= 0):
        raise ValueError(f"steps must be a positive integer, got {steps!r}")
    if engine == "solver":
        if options:
            raise ValueError(f"engine 'solver' takes no options, got {', '.join(sorted(options))}")
        from .solver_engine import rollout as batched

        return batched(scenes, [s.steps if steps is None else steps for s in scenes])
    if engine == "exact":
        from .exact import rollout as run
    else:
        from .pymunk_engine import rollout as run
        options.setdefault("preset", "naive" if engine == "pymunk_naive" else "corrected")
    return [run(s, s.steps if steps is None else steps, **options) for s in scenes]


def engine_runner(spec: dict):
    """``rollout(scene, steps)`` for a config spec such as ``{"engine": "pymunk", "preset":
    "naive", "substeps": 10, ...}`` (extra keys override PymunkSettings fields) or ``{"engine": "exact"}``."""
    if spec["engine"] == "exact":
        from .exact import rollout

        return lambda scene, steps: rollout(scene, steps)
    if spec["engine"] == "solver":
        from .solver_engine import rollout as batched

        return lambda scene, steps: batched([scene], [steps])[0]
    from .pymunk_engine import rollout, settings_for

    options = {k: v for k, v in spec.items() if k not in ("engine", "preset", "substeps")}
    settings = settings_for(spec.get("preset", "corrected"), spec.get("substeps"), **options)
    return lambda scene, steps: rollout(scene, steps, preset=settings)

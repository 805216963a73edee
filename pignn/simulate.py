"""usage: python -m pignn.simulate scene=S.json|S.jsonl engine=exact|solver|pymunk|pymunk_naive out=T.json|T.jsonl
                               [steps=N] [substeps=K]

Roll scenes out with a ground-truth engine and write their trajectories (DESIGN §7).

  scene=     a scene file (.json), or one scene a line (.jsonl)
  engine=    exact (event-driven, the truth), solver (the batched torch frame solver, exact to
             round-off; every scene in one batch), pymunk (corrected settings), pymunk_naive
  out=       the trajectory file: {"dt", "positions" [T+1][N][2], "velocities" [T+1][N][2]},
             frame 0 being the input; a .jsonl scene file gives a .jsonl of trajectories in
             the same order (a .json out only when it holds one scene)
  steps=     frames to roll out (default: each scene's "steps", else 50)
  substeps=  pymunk steps per frame (pymunk engines only; default 100, as the datasets use:
             fewer is faster and less accurate, 10 gives accuracy 0.946 against 0.9925)

Every scene is checked before anything runs: bad input exits with status 2 and
one line naming the file, the body and the field, and writes no output file.
Arguments follow Hydra's override grammar (conf/cli/simulate.yaml): quote a value with spaces
or commas, 'out="my runs/t.json"'. No run folder or log file is written.
"""
from __future__ import annotations

import sys
import time
from pathlib import Path

from pignn.cli import values
from pignn.cli.callable_module import make_callable
from pignn.cli.hydra_app import command, show_progress
from pignn.physics.engines import ENGINES, simulate
from pignn.physics.scene import Scene, Trajectory, read_scenes, write_trajectories

SUFFIXES = (".json", ".jsonl")


@command("pignn.simulate", "simulate", usage=__doc__)
def main(args: dict) -> None:
    scenes, out = _checked_inputs(args)
    options = {"substeps": args["substeps"]} if args["substeps"] is not None else {}
    start = time.perf_counter()
    trajectories = _rollout(scenes, args["engine"], args["steps"], options)
    write_trajectories(out, trajectories)
    seconds = time.perf_counter() - start
    frames = sum(len(t.positions) for t in trajectories)
    print(f"pignn.simulate: {len(scenes)} scene{'s' * (len(scenes) != 1)}, {frames} frames, "
          f"engine={args['engine']}, {seconds:.2f} s -> {out}")


def _checked_inputs(args: dict) -> tuple[list[Scene], Path]:
    """Everything that can be refused, refused before any engine runs or any file is written."""
    src, out = values.path("scene", args["scene"], SUFFIXES), values.path("out", args["out"], SUFFIXES)
    engine = values.choice("engine", args["engine"], ENGINES)
    values.positive_int("steps", args["steps"])
    if values.positive_int("substeps", args["substeps"]) is not None and not engine.startswith("pymunk"):
        raise ValueError(f"substeps={args['substeps']}: only the pymunk engines take substeps")
    if out.is_dir():
        raise ValueError(f"out={out}: is a directory")
    if out.exists() and src.exists() and out.resolve() == src.resolve():
        raise ValueError(f"out={out}: is the scene file itself")
    scenes = read_scenes(src)  # validated: a bad scene raises ValueError naming file[:line], body, field
    if out.suffix == ".json" and len(scenes) != 1:
        raise ValueError(f"out={out}: {src} holds {len(scenes)} scenes; name a .jsonl output")
    return scenes, out


def _rollout(scenes: list[Scene], engine: str, steps: int | None, options: dict) -> list[Trajectory]:
    from tqdm import tqdm

    from pignn.physics.exact import EventLimitError

    if engine == "solver":  # one batch: the solver's speed is in running scenes side by side
        try:
            return simulate(scenes, steps, engine, **options)
        except EventLimitError as err:
            raise ValueError(str(err)) from None
    quiet = not show_progress(len(scenes))
    trajectories: list[Trajectory] = []
    for s in tqdm(scenes, unit="scene", file=sys.stderr, disable=quiet):
        try:
            trajectories.append(simulate(s, steps, engine, **options))
        except EventLimitError as err:  # a valid scene the exact engine cannot finish (inelastic collapse)
            raise ValueError(f"{s.source}: {err}") from None
    return trajectories


# ``import pignn.simulate`` rebinds the package attribute ``pignn.simulate`` (the API function of
# DESIGN §7) to this module; calling the module keeps ``pignn.simulate(scene, ...)`` working.
make_callable(__name__, simulate)

if __name__ == "__main__":
    sys.exit(main())

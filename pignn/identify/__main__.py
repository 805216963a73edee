"""usage: python -m pignn.identify observed=O.json|O.jsonl out=F.json|F.jsonl [steps=40] [method=learned|fit]
                               [checkpoint=PATH] [refine=K] [screen=K] [starts=K] [iterations=K]

Infer each observed scene's masses and restitution from noisy positions, then forecast (DESIGN §7).

  observed=    {"radii": [N], "observed": [H+1][N][2]} with optional "dt" (0.1), "box" and "noise";
               a .jsonl file holds one a line, all fitted in one process
  out=         one estimate a line: {"masses" (null where not identified), "restitution" (null when
               nothing collided), "group", "identified", "positions" [steps+1][N][2], "velocities",
               "mass_log_std", "restitution_std"}, frame 0 being the estimated state at frame H
  steps=       frames to forecast past frame H (default 40)
  method=      learned (default): one network pass reads every window (amortised), the exact engine
               forecasts; fit: least squares through the exact engine from its own screened starts
  checkpoint=  method=learned: an identify checkpoint (default: pignn/pretrained/identify.ckpt)
  refine=      method=learned: this many Levenberg–Marquardt iterations from the learned guess (default 0)
  screen=, starts=, iterations=   method=fit: the fit's budget (default: conf/identify.yaml)

Every observation is checked before anything runs: bad input exits with status 2 and one line
naming the file, the line and the field, and writes no output file.
"""
from __future__ import annotations

import sys
import time
from pathlib import Path

from pignn.cli.args import choice, cli_main, parse_kv, positive_int, show_progress

from .api import METHODS, identify
from .estimate import write_estimates
from .observation import read_observations


def non_negative_int(raw: str) -> int:
    """``refine=0`` is allowed (no refinement), so not ``positive_int``."""
    return 0 if raw.strip() == "0" else positive_int(raw)


SPEC = {"observed": Path, "out": Path, "steps": positive_int, "method": choice(*METHODS),
        "checkpoint": Path, "refine": non_negative_int,
        "screen": positive_int, "starts": positive_int, "iterations": positive_int}
REQUIRED = {"observed", "out"}


@cli_main(prog="pignn.identify")
def main(argv: list[str]) -> int:
    args = parse_kv(argv, SPEC, REQUIRED)
    src, out = args["observed"], args["out"]
    for key, path in (("observed", src), ("out", out)):
        if path.suffix not in (".json", ".jsonl"):
            raise ValueError(f"{key}={path}: must end in .json or .jsonl")
    if out.is_dir():
        raise ValueError(f"out={out}: is a directory")
    if out.exists() and src.exists() and out.resolve() == src.resolve():
        raise ValueError(f"out={out}: is the observed file itself")
    observations = read_observations(src)  # validated: a bad line raises ValueError naming file:line
    import torch

    torch.set_num_threads(1)  # tensors of a few hundred entries: more threads only add contention
    if out.suffix == ".json" and len(observations) != 1:
        raise ValueError(f"out={out}: {src} holds {len(observations)} observations; name a .jsonl output")
    # keys not given keep the API's defaults
    options = {k: args[k] for k in ("steps", "method", "checkpoint", "refine", "screen", "starts", "iterations")
               if k in args}
    start = time.perf_counter()
    progress = show_progress(len(observations))
    estimates = identify(observations, progress=progress, **options)
    write_estimates(out, estimates)
    seconds = time.perf_counter() - start
    print(f"pignn.identify: {len(estimates)} scene{'s' * (len(estimates) != 1)}, "
          f"{seconds:.2f} s ({seconds / len(estimates):.3f} s per scene) -> {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

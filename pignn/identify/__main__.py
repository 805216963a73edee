"""usage: python -m pignn.identify observed=O.json|O.jsonl out=F.json|F.jsonl [steps=40] [method=learned|fit]
                               [checkpoint=PATH] [refine=K] [rotations=K] [screen=K] [starts=K] [iterations=K]

Infer each observed scene's masses and restitution from noisy positions, then forecast (DESIGN §7).

  observed=    {"radii": [N], "observed": [H+1][N][2]} with optional "dt" (0.1), "box" and "noise";
               a .jsonl file holds one a line, all fitted in one process
  out=         one estimate a line: {"masses" (null where not identified), "restitution" (null when
               nothing collided), "group", "identified", "positions" [steps+1][N][2], "velocities",
               "mass_log_std", "restitution_std"}, frame 0 being the estimated state at frame H
  steps=       frames to forecast past frame H (default 40)
  method=      learned (default): the network's passes read every window (amortised), the exact engine
               forecasts; fit: least squares through the exact engine from its own screened starts
  checkpoint=  method=learned: an identify checkpoint (default: pignn/pretrained/identify.ckpt)
  refine=      method=learned: this many Levenberg–Marquardt iterations from the learned guess (default 0)
  rotations=   method=learned: each pass averaged over the window turned by 2πk/K (default: conf/identify.yaml, 8)
  screen=, starts=, iterations=   method=fit: the fit's budget (default: conf/identify.yaml)

Every observation is checked before anything runs: bad input exits with status 2 and one line
naming the file, the line and the field, and writes no output file. Arguments follow Hydra's override
grammar (conf/cli/identify.yaml); no run folder or log file is written.
"""
from __future__ import annotations

import sys
import time

from pignn.cli import values
from pignn.cli.hydra_app import command, show_progress

from .api import METHODS, identify
from .estimate import write_estimates
from .observation import read_observations

SUFFIXES = (".json", ".jsonl")
COUNTS = ("steps", "screen", "starts", "iterations")


@command("pignn.identify", "identify", usage=__doc__)
def main(args: dict) -> None:
    src, out = values.path("observed", args["observed"], SUFFIXES), values.path("out", args["out"], SUFFIXES)
    options = {"method": values.choice("method", args["method"], METHODS),
               "checkpoint": values.path("checkpoint", args["checkpoint"]),
               "refine": values.non_negative_int("refine", args["refine"]),
               "rotations": values.positive_int("rotations", args["rotations"]),
               **{k: values.positive_int(k, args[k]) for k in COUNTS}}
    if out.is_dir():
        raise ValueError(f"out={out}: is a directory")
    if out.exists() and src.exists() and out.resolve() == src.resolve():
        raise ValueError(f"out={out}: is the observed file itself")
    observations = read_observations(src)  # validated: a bad line raises ValueError naming file:line
    import torch

    torch.set_num_threads(1)  # tensors of a few hundred entries: more threads only add contention
    if out.suffix == ".json" and len(observations) != 1:
        raise ValueError(f"out={out}: {src} holds {len(observations)} observations; name a .jsonl output")
    start = time.perf_counter()
    progress = show_progress(len(observations))
    # keys not given keep the API's defaults
    estimates = identify(observations, progress=progress, **{k: v for k, v in options.items() if v is not None})
    write_estimates(out, estimates)
    seconds = time.perf_counter() - start
    print(f"pignn.identify: {len(estimates)} scene{'s' * (len(estimates) != 1)}, "
          f"{seconds:.2f} s ({seconds / len(estimates):.3f} s per scene) -> {out}")


if __name__ == "__main__":
    sys.exit(main())

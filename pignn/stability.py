"""usage: python -m pignn.stability [checkpoint=PATH] [frames=N] [scenes=N] [bodies=N] [seed=N]
                                [correction=false] [device=cpu|cuda|cuda:N]

How long a learned rollout stays physical: elastic 5-body scenes in a 10 m box, rolled out far
past the training horizon, each scored by the first frame at which its kinetic energy drifts
more than 1 % (``pignn.benches.stability``). Prints one summary line.

  checkpoint=  a .ckpt from a training run (default: the checkpoint shipped with pignn)
  frames=      frames per rollout (default 2000, 40x the training horizon)
  scenes=      scenes rolled out, one batch (default 32)
  bodies=      disks per scene (default 5)
  seed=        the scene draw (default 0)
  correction=    false: the prior alone, without the learned correction (needs model.prior=true);
               true: with it; default: as the checkpoint says
  device=      where the model runs (default cpu)

Bad input exits with status 2 and one line, without a traceback.
"""
from __future__ import annotations

import sys
from pathlib import Path

from pignn.cli.args import boolean, cli_main, device, parse_kv, positive_int

SPEC = {"checkpoint": Path, "frames": positive_int, "scenes": positive_int, "bodies": positive_int,
        "seed": int, "correction": boolean, "device": device}


@cli_main(prog="pignn.stability")
def main(argv: list[str]) -> int:
    from pignn.benches.stability import stable_frames
    from pignn.model.checkpoint import load_model

    args = parse_kv(argv, SPEC)
    model = load_model(args.get("checkpoint"), device=args.get("device", "cpu"), correction=args.get("correction"))
    out = stable_frames(model, args.get("frames", 2000), args.get("scenes", 32), args.get("bodies", 5),
                        args.get("seed", 0))
    print(f"pignn.stability: {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

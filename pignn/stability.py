"""usage: python -m pignn.stability [checkpoint=PATH] [frames=N] [scenes=N] [bodies=N] [seed=N]
                                [restitution=E] [layout=box|aimed] [correction=false] [device=cpu|cuda|cuda:N]

How long a learned rollout stays physical: elastic 5-body scenes in a 10 m box, rolled out far
past the training horizon, each scored by the first frame at which its energy (translational, plus
rotational where the model turns disks, smooth ones included) drifts more than 1 %, and whether that drift was a gain or a
loss (``pignn.benches.stability``). Prints one summary line: the frames before a drift (min, median),
the scenes that never drifted, drifted up and drifted down, the largest gain and loss over the
whole rollout in %, the diverged rollouts and the seconds.

  checkpoint=  a .ckpt from a training run (default: the checkpoint shipped with pignn)
  frames=      frames per rollout (default 2000, 40x the training horizon)
  scenes=      scenes rolled out, one batch (default 32)
  bodies=      disks per scene (default 5)
  seed=        the scene draw (default 0)
  restitution= every scene's e (default 1: elastic, where any drift is the model's)
  layout=      box (default: 5 disks in a 10 m box) or aimed (free space, aimed to collide)
  correction=  false: the prior alone, without the learned correction (needs model.prior=true);
               true: with it; default: as the checkpoint says
  device=      where the model runs (default cpu)

Bad input exits with status 2 and one line, without a traceback. Arguments follow Hydra's override
grammar (conf/cli/stability.yaml, which holds the defaults); no run folder or log file is written.
"""
from __future__ import annotations

import sys

from pignn.cli import values
from pignn.cli.hydra_app import command


@command("pignn.stability", "stability", usage=__doc__)
def main(args: dict) -> None:
    from pignn.benches.stability import LAYOUTS, stable_frames, summary_line
    from pignn.model.checkpoint import load_model

    counts = {k: values.positive_int(k, args[k]) for k in ("frames", "scenes", "bodies")}
    seed = values.integer("seed", args["seed"])
    model = load_model(values.path("checkpoint", args["checkpoint"]), device=values.device("device", args["device"]),
                       correction=values.boolean("correction", args["correction"]))
    e = values.fraction("restitution", args["restitution"])
    layout = values.choice("layout", args["layout"], LAYOUTS)
    out = stable_frames(model, counts["frames"], counts["scenes"], counts["bodies"], seed, e, layout)
    print(f"pignn.stability: {summary_line(out)}")


if __name__ == "__main__":
    sys.exit(main())

"""usage: python -m pignn.predict scene=S.json|S.jsonl out=T.json|T.jsonl [checkpoint=PATH]
                              [steps=N] [gif=A.gif] [device=cpu|cuda|cuda:N]

Roll scenes out with the learned simulator (DESIGN §7) and write their trajectories.

  scene=       a scene file (.json), or one scene a line (.jsonl): all are rolled out in one
               batched pass, however many there are
  out=         the trajectory file (.json for one scene, .jsonl in the scenes' order);
               a rough scene's also holds "angular_velocities" and "angles" per frame;
               a scene the model stopped trusting carries "diverged": true
  checkpoint=  a .ckpt from a training run (default: the checkpoint shipped with pignn)
  steps=       frames to roll out (default: each scene's "steps", else 50)
  gif=         also draw the first scene's rollout as an animated GIF (a rough scene's disks
               carry a radius line at their angle, so their spin shows)
  device=      where the model runs (default cpu; cuda for a GPU: thousands of scenes a batch)

Every input is checked before the model runs: bad input exits with status 2 and one
line naming the file, the body and the field, and writes no output file.
Arguments follow Hydra's override grammar (conf/cli/predict.yaml); no run folder or log file is written.
"""
from __future__ import annotations

import sys
import time
import warnings

from pignn.cli import values
from pignn.cli.hydra_app import command
from pignn.physics.scene import read_scenes, write_trajectories

SUFFIXES = (".json", ".jsonl")


@command("pignn.predict", "predict", usage=__doc__)
def main(args: dict) -> None:
    src, out = values.path("scene", args["scene"], SUFFIXES), values.path("out", args["out"], SUFFIXES)
    gif = values.path("gif", args["gif"], (".gif",))
    checkpoint = values.path("checkpoint", args["checkpoint"])
    steps, device = values.positive_int("steps", args["steps"]), values.device("device", args["device"])
    if out.is_dir():
        raise ValueError(f"out={out}: is a directory")
    scenes = read_scenes(src)
    if out.suffix == ".json" and len(scenes) != 1:
        raise ValueError(f"out={out}: {src} holds {len(scenes)} scenes; name a .jsonl output")
    from pignn.model.checkpoint import load_model

    model = load_model(checkpoint, device=device)
    start = time.perf_counter()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        trajectories = model.rollout(scenes, steps)
    seconds = time.perf_counter() - start
    if gif is not None:  # the prediction alone: drawn as both layers of the truth-vs-prediction GIF
        from pignn.metrics.figures import rollout_gif

        rollout_gif(scenes[0], trajectories[0], trajectories[0], gif)
    write_trajectories(out, trajectories)
    diverged = [s.source for s, t in zip(scenes, trajectories) if t.diverged]
    for source in diverged:
        print(f"pignn.predict: warning: {source}: the rollout diverged; frames after that are held",
              file=sys.stderr)
    if caught and not diverged:
        print(f"pignn.predict: warning: {caught[0].message}", file=sys.stderr)
    frames = sum(len(t.positions) for t in trajectories)
    print(f"pignn.predict: {len(scenes)} scene{'s' * (len(scenes) != 1)}, {frames} frames, "
          f"{seconds:.2f} s ({1e3 * seconds / max(frames, 1):.3f} ms per scene-frame) -> {out}")


if __name__ == "__main__":
    sys.exit(main())

"""usage: python -m pignn.export checkpoint=A.ckpt|[A.ckpt,B.ckpt,...] out=C.ckpt [correction=true|false]

Write an inference checkpoint: the config and simulator weights of a training checkpoint, with the
optimiser, the schedule and the callbacks' state left out (what load_model and evaluate read).

  checkpoint=  one checkpoint, or a list of checkpoints of one architecture: their weights are
               averaged uniformly (a weight average of fine-tunes of one start; the README's paper
               model is one), and the config is the first one's. Checkpoints whose model or graph
               config, weight names or shapes differ are refused.
  out=         the file to write (.ckpt), written atomically; it may not be one of the inputs
  correction=  hybrid checkpoints: whether the exported model runs its learned correction by default
               (null: as trained)

The same as pignn.model.checkpoint.export_checkpoint(checkpoint, out, correction) in Python.
Bad input exits with status 2 and one line, and writes nothing. No run folder or log file is written.
"""
from __future__ import annotations

import sys
from pathlib import Path

from pignn.cli import values
from pignn.cli.hydra_app import command

SUFFIXES = (".ckpt",)


@command("pignn.export", "export", usage=__doc__)
def main(args: dict) -> None:
    from pignn.model.checkpoint import export_checkpoint

    sources, out, correction = _checked_inputs(args)
    written = export_checkpoint(sources if len(sources) > 1 else sources[0], out, correction=correction)
    what = f"the average of {len(sources)} checkpoints" if len(sources) > 1 else str(sources[0])
    print(f"pignn.export: {what} -> {written}")


def _checked_inputs(args: dict) -> tuple[list[Path], Path, bool | None]:
    """Everything that can be refused, refused before a checkpoint is read."""
    given = args["checkpoint"]
    names = given if isinstance(given, list) else [given]
    if not names:
        raise ValueError("checkpoint=[]: name at least one checkpoint")
    sources = [values.path("checkpoint", name) for name in names]
    out = values.path("out", args["out"], SUFFIXES)
    if out.is_dir():
        raise ValueError(f"out={out}: is a directory")
    if any(src.exists() and out.exists() and src.resolve() == out.resolve() for src in sources):
        raise ValueError(f"out={out}: is one of the checkpoints read")
    return sources, out, values.boolean("correction", args["correction"])


if __name__ == "__main__":
    sys.exit(main())

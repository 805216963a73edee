"""usage: python -m pignn.refit checkpoint=A.ckpt out=B.ckpt [rounds=3] [scenes=3600] [scenes_from=suites|training|both]
                            [suites=[...]] [frames=N] [steps=6000] [lr=1e-4] [batch=2048] [seed=0] [noise=SIGMA] [threads=N]

Refit a learned response on the contacts the model itself meets (``pignn.training.refit``): each round draws
scenes (of the DESIGN §6 suites, from streams no suite scores from, or of the checkpoint's training
distribution), rolls the model out, labels every contact it answered with
the exact engine's answer to that contact, and fits the response head alone to it. Only the head changes; the
graph network and the bounds that keep energy from rising stay as they are. Prints one line a round with the
held-out contact error before and after, and writes an inference checkpoint (as ``pignn.export`` does).

  checkpoint=  a checkpoint of a bounded learned response (model.kinematics=events, model.response=bounded)
  out=         the checkpoint to write (.ckpt), atomically; never the one read
  rounds=      record-and-fit rounds (default 3), each recording from the model the last one left
  scenes=      scenes rolled out a round (default 3600; half as many more, held out, score it)
  scenes_from= suites (default): an equal share from each of suites=; training: the checkpoint's own data
               distribution (its data.mixture); both: half of each
  suites=      names in conf/scene_suites/design.yaml (default: the rough suites, smooth aimed, 20-disk
               pile-ups, the elastic and the crowded box)
  frames=      frames each fitted scene is rolled out (default: its own, 50)
  steps=       Adam steps a round (default 6000), the learning rate cosine from lr= to 0
  lr=          the first step's learning rate (default 1e-4)
  batch=       contacts a step (default 2048)
  seed=        the scene draws and the minibatches (default 0)
  noise=       σ of the training noise at the bounds (default: the checkpoint's loss.response_noise)
  threads=     torch CPU threads (default: torch's)

Bad input exits with status 2 and one line, and writes nothing. No run folder or log file is written.
"""
from __future__ import annotations

import sys

from pignn.cli import values
from pignn.cli.hydra_app import command

SUFFIXES = (".ckpt",)
SOURCES = ("suites", "training", "both")


@command("pignn.refit", "refit", usage=__doc__)
def main(args: dict) -> None:
    import torch

    from pignn.model.checkpoint import load_model, write_checkpoint
    from pignn.training.refit import refit_response, response_of, round_line

    src = values.path("checkpoint", args["checkpoint"], SUFFIXES)
    out = values.path("out", args["out"], SUFFIXES)
    if out.is_dir():
        raise ValueError(f"out={out}: is a directory")
    if src.exists() and out.exists() and src.resolve() == out.resolve():
        raise ValueError(f"out={out}: is the checkpoint read")
    counts = {k: values.positive_int(k, args[k]) for k in ("rounds", "scenes", "steps", "batch", "frames")}
    lr = values.positive_number("lr", args["lr"])
    seed = values.integer("seed", args["seed"])
    threads = values.positive_int("threads", args["threads"])
    noise = args["noise"]
    if noise is not None and (isinstance(noise, bool) or not isinstance(noise, (int, float)) or not 0 <= noise < 1):
        raise ValueError(f"noise={noise}: expected a number in [0, 1)")
    if threads:
        torch.set_num_threads(threads)
    source = values.choice("scenes_from", args["scenes_from"], SOURCES)
    suites = _suites(args["suites"]) if source != "training" else None
    model = load_model(src)
    response_of(model)  # refused before any rollout if it has no bounded response
    cfg = dict(model.config)  # the run config, as read (and upgraded) with the weights
    if noise is None:
        noise = float((cfg.get("loss") or {}).get("response_noise") or 0.0)
    draw = _draws(source, cfg, suites, seed)
    refit_response(model, draw, counts["rounds"], counts["scenes"], counts["steps"], lr, counts["batch"], seed,
                   float(noise), progress=sys.stderr.isatty(),
                   on_round=lambda entry: print(f"pignn.refit: {round_line(entry)}", flush=True), frames=counts["frames"])
    cfg["refit"] = {"checkpoint": str(src), "rounds": counts["rounds"], "scenes": counts["scenes"],
                    "scenes_from": source, "suites": None if suites is None else list(suites),
                    "frames": counts["frames"], "steps": counts["steps"], "lr": lr, "batch": counts["batch"], "seed": seed, "noise": float(noise)}
    written = write_checkpoint(cfg, model.simulator.state_dict(), out)
    print(f"pignn.refit: {src} -> {written}")


def _suites(names) -> dict:
    """The named suites of ``conf/scene_suites/design.yaml``; ValueError naming an unknown one."""
    from omegaconf import OmegaConf

    from pignn.cli.hydra_app import CONF_DIR

    known = OmegaConf.to_container(OmegaConf.load(CONF_DIR / "scene_suites" / "design.yaml"))
    names = [names] if isinstance(names, str) else list(names or [])
    if not names:
        raise ValueError("suites=[]: name at least one suite")
    for name in names:
        if name not in known:
            raise ValueError(f"suites: unknown suite {name!r} (known: {', '.join(known)})")
    return {name: known[name] for name in names}


def _draws(source: str, cfg: dict, suites: dict | None, seed: int):
    """``draw(stream, k, count)`` of ``scenes_from=``: the suites, the training distribution, or half of each."""
    from pignn.training.refit import training_scenes

    if source == "training":
        return training_scenes(cfg, seed)
    if source == "suites":
        return _suite_draws(cfg, suites, seed)
    from_suites, from_training = _suite_draws(cfg, suites, seed), training_scenes(cfg, seed)
    return lambda stream, k, count: from_suites(stream, k, count // 2) + from_training(stream, k, count - count // 2)


def _suite_draws(cfg: dict, suites: dict, seed: int):
    """Draws of the suites' scene distributions, an equal share of ``count`` each, from streams of the refit's own
    (never a suite's: a suite scores from [seed, 7] or [seed, its ``stream``], 21–25)."""
    from pignn.benches.evaluate import suite_scenes
    from pignn.data.sampler import STREAMS

    def draw(stream: str, k: int, count: int) -> list:
        each = -(-count // len(suites))
        return [scene for i, (name, suite) in enumerate(suites.items())
                for scene in suite_scenes(cfg, {**suite, "stream": 10000 * STREAMS[stream] + 100 * k + i}, each, seed,
                                          name)]
    return draw


if __name__ == "__main__":
    sys.exit(main())

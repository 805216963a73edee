"""Speed against error: ``python -m pignn.bench ['checkpoints=[A.ckpt]'] [n_scenes=256] [batch_sizes=[1,64,1024]]``.

Every method on the same seeded scenes — the GNN variants (batches of 1 … 1024), the exact
engine, pymunk naive and corrected at 1, 10 and 100 substeps, constant velocity — with
scene-frames per second, latency per frame and the accuracy each buys; writes bench.md,
bench.json and pareto.png into the run folder (``outputs/bench/speed_<date>``) and prints the table.

``python -m pignn.bench suite=scale``: cost against body count and density for the contact,
radius and full graphs (scale.md, scale.json, scale.png), and the frame solver on one big scene
beside the exact engine and pymunk-100 (solver_scale.*; ``scale.parts=[solver]`` for it alone).
``suite=train``: training windows per second of each processor variant, side by side
(train_bench.md). Logic: ``pignn.benches.bench``,
``pignn.benches.scale_bench``, ``pignn.benches.train_bench``; settings: ``conf/bench.yaml``.
"""
from __future__ import annotations

import hydra
from omegaconf import DictConfig

from .cli.hydra_app import one_line_errors, plain, run_dir

SUITES = ("speed", "scale", "train")


@hydra.main(version_base=None, config_path="conf", config_name="bench")
@one_line_errors("pignn.bench")
def main(cfg: DictConfig) -> None:
    cfg, out = plain(cfg), run_dir()
    if cfg["suite"] not in SUITES:
        raise ValueError(f"suite must be one of {', '.join(SUITES)}, got {cfg['suite']!r}")
    if cfg["suite"] == "train":
        from .benches.train_bench import run_train_bench

        print(run_train_bench(cfg, out)["markdown"])
        return
    if cfg["suite"] == "scale":
        from .benches.scale_bench import run_scale_bench

        result = run_scale_bench(cfg, out)
        print(result["markdown"])
        print(result["verdict"])
        print(f"\nwritten: {', '.join(map(str, result['written']))}")
        return
    from .benches.bench import run_bench

    result = run_bench(cfg, out)
    print(result["markdown_table"])
    print(result["verdict"])
    for note in result["not_measured"]:
        print(f"not measured: {note}")
    print(f"\nwritten: {out / 'bench.md'}, {out / 'bench.json'}, {out / 'pareto.png'}")


if __name__ == "__main__":
    main()

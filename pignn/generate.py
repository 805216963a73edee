"""python -m pignn.generate [data=paper] [data.key=value ...]: build a dataset cache, say what it holds."""
import json
import time

import hydra
from omegaconf import DictConfig

from .cli.hydra_app import one_line_errors, plain


@hydra.main(version_base=None, config_path="conf", config_name="config")
@one_line_errors("pignn.generate")
def main(cfg: DictConfig) -> None:
    from .data.dataset import dataset_dir, dataset_summary, ensure_dataset, verify_dataset
    from .training.config import validate_config

    cfg = plain(cfg)
    validate_config(cfg)
    folder = dataset_dir(cfg["data"])
    cached = folder.exists() and verify_dataset(folder) is None
    t0 = time.perf_counter()
    folder = ensure_dataset(cfg["data"])
    summary = dataset_summary(folder)
    summary["wall_seconds"] = round(time.perf_counter() - t0, 2)
    summary["cached"] = cached
    print(("reused " if cached else "generated ") + json.dumps(summary))


if __name__ == "__main__":
    main()

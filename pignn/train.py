"""python -m pignn.train [+experiment=NAME] [key=value ...]: generate if needed, fit, test, report."""
import hydra
from omegaconf import DictConfig

from .cli.hydra_app import one_line_errors, plain, run_dir


@hydra.main(version_base=None, config_path="conf", config_name="config")
@one_line_errors("pignn.train")
def main(cfg: DictConfig) -> float:
    if cfg.get("task") == "identify":  # +experiment=identify: the learned identifier, not a rollout model
        from .identify.training import train_identify

        metrics = train_identify(plain(cfg), run_dir())
        print(f"identify: val e error {metrics.get('e_error', float('nan')):.4f}, mass within 5 % "
              f"{metrics.get('mass_within_5pct', float('nan')):.3f}; run folder {run_dir()}")
        return metrics.get("loss_total", 0.0)
    from .benches.run_report import training_report
    from .training.run import train

    metrics = train(plain(cfg), run_dir(), report=training_report)
    print(f"test accuracy@0.5r {metrics.get('accuracy', float('nan')):.4f}, "
          f"compliance {metrics.get('compliance', float('nan')):.4f}; run folder {run_dir()}")
    return metrics.get("accuracy", 0.0)  # for sweepers that optimise


if __name__ == "__main__":
    main()

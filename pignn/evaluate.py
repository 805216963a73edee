"""python -m pignn.evaluate checkpoint=PATH | sweep=MULTIRUN_DIR (or [DIR, ...]): metrics, figures, report."""
import hydra
from omegaconf import DictConfig

from .cli.hydra_app import one_line_errors, plain, run_dir


@hydra.main(version_base=None, config_path="conf", config_name="evaluate")
@one_line_errors("pignn.evaluate")
def main(cfg: DictConfig) -> None:
    from .benches.evaluate import collect_sweep, evaluate_checkpoint

    cfg = plain(cfg)
    if cfg["sweep"]:
        suites = cfg.get("suites") or {}
        unknown = [n for n in cfg["sweep_suites"] or [] if n not in suites]
        if unknown:
            raise ValueError(f"sweep_suites: '{unknown[0]}' is not a suite (known: {', '.join(suites)})")
        rows = collect_sweep(cfg["sweep"], run_dir(), {n: suites[n] or {} for n in cfg["sweep_suites"] or []},
                             int(cfg["sweep_n_scenes"]), int(cfg["seed"]))
        print(f"pignn.evaluate: {len(rows)} variants -> {run_dir() / 'sweep.md'}")
        return
    correction = None if cfg["correction"] is None else bool(cfg["correction"])
    metrics = evaluate_checkpoint(cfg["checkpoint"], run_dir(), cfg.get("suites") or {}, int(cfg["n_scenes"]),
                                  int(cfg["seed"]), bool(cfg["test_split"]), correction,
                                  bool(cfg["baselines"]), int(cfg["baseline_scenes"]),
                                  tuple(cfg["baseline_substeps"]), cfg.get("test_data") or {},
                                  bool(cfg["horizon"]), observed=observed_options(cfg),
                                  sensitivity=tuple(cfg["sensitivity"] or ()))
    scores = [f"{name} {metrics[f'{name}/accuracy']:.4f}" for name in (cfg.get("suites") or {})]
    if "accuracy" in metrics:
        scores.insert(0, f"test split {metrics['accuracy']:.4f}")
    print(f"pignn.evaluate: accuracy {', '.join(scores)}; report {run_dir() / 'report.md'}")


def observed_options(cfg: dict) -> dict | None:
    """The observed suite's rows and size when ``observed=true``, else None (the default run skips it)."""
    if not isinstance(cfg["observed"], bool):
        raise ValueError(f"observed must be true or false, got {cfg['observed']!r}")
    if not cfg["observed"]:
        return None
    from .identify.evaluate import METHODS

    unknown = [m for m in cfg["observed_methods"] or [] if m not in METHODS]
    if unknown or not cfg["observed_methods"]:
        raise ValueError(f"observed_methods: {unknown[0] if unknown else '[]'!r} is not a method "
                         f"(methods: {', '.join(METHODS)})")
    return {"methods": tuple(cfg["observed_methods"]), "scenes": cfg["observed_scenes"]}


if __name__ == "__main__":
    main()

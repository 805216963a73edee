"""Simulator audit: ``python -m pignn.audit [n_scenes=20] [steps=50] [n_bodies=[5,10]]``.

Naive pymunk vs corrected pymunk (1, 10, 100 substeps) vs the exact engine on the
same seeded scenes; writes audit.md, audit.json and audit.png into the run folder
(``outputs/audit/<date>``) and prints the table. The logic lives in ``pignn.benches.audit``.
"""
from __future__ import annotations

import hydra
from omegaconf import DictConfig

from .cli.hydra_app import one_line_errors, plain, run_dir


@hydra.main(version_base=None, config_path="conf", config_name="audit")
@one_line_errors("pignn.audit")
def main(cfg: DictConfig) -> None:
    from .benches.audit import run_audit

    out = run_dir()
    result = run_audit(plain(cfg), out)
    print(result["markdown_table"])
    print(f"\nwritten: {out / 'audit.md'}, {out / 'audit.json'}, {out / 'audit.png'}")


if __name__ == "__main__":
    main()

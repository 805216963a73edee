"""Multirun sweeps through Hydra launchers (DESIGN §9): submitit's local executor, the joblib
launcher (conf/hydra/launcher/parallel.yaml), and the Slurm example config rendered to sbatch.

Sweep folders are named ``${hydra.job.num}`` here: the default subdir is the override string,
and TINY's overrides (with data.root, a path) make it long and nested.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from datetime import datetime
from pathlib import Path

import pytest
import yaml

from tests.conftest import CONF, REPO, TINY

SUBDIR = "hydra.sweep.subdir=${hydra.job.num}"
# Test accuracy@0.5r of each tiny job (2–5 bodies, one epoch of the learned model), measured 0.864 for
# seed 0; constant velocity scores 0.586 on the same test scenes. A job that trained a broken model fails.
TINY_ACCURACY_FLOOR = 0.8


def sweep(args, timeout=300):
    env = dict(os.environ, OMP_NUM_THREADS="1", PYTHONHASHSEED="0")
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "pignn.train", "-m", *args], cwd=REPO, env=env,
                          capture_output=True, text=True, timeout=timeout)
    return proc, time.perf_counter() - t0


def jobs(folder: Path) -> list[Path]:
    return sorted(p for p in folder.iterdir() if p.is_dir() and p.name.isdigit())


def check_two_jobs(folder: Path) -> list[dict]:
    found = jobs(folder)
    assert [p.name for p in found] == ["0", "1"]
    configs = []
    for job in found:
        metrics = json.loads((job / "metrics.json").read_text())
        assert metrics["accuracy"] >= TINY_ACCURACY_FLOOR, (job.name, metrics["accuracy"])
        configs.append(yaml.safe_load((job / ".hydra" / "config.yaml").read_text()))
    assert [c["seed"] for c in configs] == [0, 1]
    return configs


def log_span(job: Path) -> tuple[datetime, datetime]:
    stamps = [datetime.strptime(line[1:24], "%Y-%m-%d %H:%M:%S,%f")
              for line in (job / "train.log").read_text().splitlines() if line.startswith("[20")]
    return stamps[0], stamps[-1]


def test_submitit_local_two_job_sweep(tmp_path):
    proc, wall = sweep(["hydra/launcher=submitit_local", "seed=0,1", "threads=1", *TINY,
                        f"data.root={tmp_path / 'data'}", f"hydra.sweep.dir={tmp_path / 'sweep'}", SUBDIR])
    assert proc.returncode == 0, proc.stderr[-3000:]
    print(f"wall: submitit_local 2 jobs {wall:.1f} s")
    check_two_jobs(tmp_path / "sweep")
    assert (tmp_path / "sweep" / ".submitit").is_dir()  # the jobs really went through submitit


def test_joblib_two_job_sweep_runs_in_parallel_with_one_thread(tmp_path):
    proc, wall = sweep(["hydra/launcher=parallel", "seed=0,1", "threads=1", *TINY,
                        f"data.root={tmp_path / 'data'}", f"hydra.sweep.dir={tmp_path / 'sweep'}", SUBDIR])
    assert proc.returncode == 0, proc.stderr[-3000:]
    print(f"wall: joblib 2 jobs {wall:.1f} s")
    configs = check_two_jobs(tmp_path / "sweep")
    assert all(c["threads"] == 1 for c in configs)
    (a0, a1), (b0, b1) = (log_span(job) for job in jobs(tmp_path / "sweep"))
    assert a0 < b1 and b0 < a1, "the two joblib jobs did not overlap in time"
    hydra_cfg = yaml.safe_load((tmp_path / "sweep" / "0" / ".hydra" / "hydra.yaml").read_text())["hydra"]
    assert hydra_cfg["launcher"]["n_jobs"] == 2 and hydra_cfg["launcher"]["backend"] == "loky"


def test_slurm_example_renders_an_sbatch_script(tmp_path, monkeypatch):
    """No Slurm here: submitit only needs an ``srun`` on PATH to build the script it would submit."""
    import submitit
    from hydra_plugins.hydra_submitit_launcher.config import BaseQueueConf
    from omegaconf import OmegaConf

    (tmp_path / "bin").mkdir()
    (tmp_path / "bin" / "srun").write_text("#!/bin/sh\nexit 0\n")
    (tmp_path / "bin" / "srun").chmod(0o755)
    monkeypatch.setenv("PATH", f"{tmp_path / 'bin'}{os.pathsep}{os.environ['PATH']}")

    from hydra import compose, initialize_config_dir

    with initialize_config_dir(config_dir=str(CONF), version_base=None):
        cfg = compose("config", overrides=["hydra/launcher=slurm_gpu", "hydra.launcher.partition=a100",
                                           f"hydra.sweep.dir={tmp_path}"], return_hydra_config=True)
    params = OmegaConf.to_container(cfg.hydra.launcher, resolve=False)
    assert params["_target_"].endswith("SlurmLauncher")
    assert params["tasks_per_node"] == params["gpus_per_node"]  # one DDP rank per GPU
    # the same translation as hydra_submitit_launcher.submitit_launcher.BaseSubmititLauncher
    params.pop("_target_")
    params["name"] = "train"
    executor = submitit.AutoExecutor(cluster="slurm", folder=str(tmp_path / "submitit"),
                                     slurm_max_num_timeout=params.pop("max_num_timeout"))
    params.pop("submitit_folder")
    base = set(OmegaConf.structured(BaseQueueConf).keys())
    executor.update_parameters(**{k if k in base else f"slurm_{k}": v for k, v in params.items()})
    text = executor._executor._make_submission_file_text("python -u -m submitit.core._submit x", "uid")
    for line in ("--partition=a100", "--gpus-per-node=4", "--ntasks-per-node=4", "--nodes=1", "--time=720",
                 "--mem=64GB", "--cpus-per-task=8"):
        assert f"#SBATCH {line}" in text, (line, text)


@pytest.mark.parametrize("launcher, target", [
    ("joblib", "JoblibLauncher"), ("parallel", "JoblibLauncher"), ("submitit_local", "LocalLauncher"),
    ("submitit_slurm", "SlurmLauncher"), ("slurm_gpu", "SlurmLauncher")])
def test_every_launcher_composes(launcher, target):
    from hydra import compose, initialize_config_dir

    with initialize_config_dir(config_dir=str(CONF), version_base=None):
        cfg = compose("config", overrides=[f"hydra/launcher={launcher}"], return_hydra_config=True)
    assert cfg.hydra.launcher._target_.endswith(target)

"""Lightning DDP on CPU: 2 gloo processes through the real entry point (DESIGN §9).

The equivalence test is exact by construction, not by luck: every scene has 3 bodies
(so a loss that is a mean over nodes is also a mean over graphs) and one batch holds
the whole training set. One process then takes one full-batch step per epoch; two DDP
ranks each take the same step on half the windows, and DDP averages the two gradients,
which is the full-batch gradient again. Weights, rollouts and metrics may then differ
only by float32 summation order (measured: 2.4e-7 relative), so the tolerance is 1e-4
relative. With the default TINY config (batch 16) DDP is a different optimisation
(2 ranks x 16 = batch 32, half the steps), and its metrics legitimately differ.
"""
from __future__ import annotations

import json
import math
import os
import re
import subprocess
import sys
import time


from tests.conftest import REPO, TINY

# one full-batch step per epoch; 3 epochs so that training (and best-checkpoint choice) matters
EQUIVALENT = TINY + ["data.n_bodies=[3]", "data.batch_size=1024", "trainer.max_epochs=3", "threads=1"]
DDP = ["++trainer.strategy=ddp", "trainer.devices=2", "trainer.accelerator=cpu"]
NOT_METRICS = {"fit_seconds", "data_seconds", "train_windows_per_s"}


def train(args, timeout=240):
    env = dict(os.environ, OMP_NUM_THREADS="1", PYTHONHASHSEED="0")
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "pignn.train", *args], cwd=REPO, env=env,
                          capture_output=True, text=True, timeout=timeout)
    return proc, time.perf_counter() - t0


def test_ddp_two_gloo_processes_match_one_process(tmp_path):
    data = f"data.root={tmp_path / 'data'}"
    one, t_one = train(EQUIVALENT + [data, f"hydra.run.dir={tmp_path / 'one'}"])
    assert one.returncode == 0, one.stderr[-3000:]
    ddp, t_ddp = train(EQUIVALENT + DDP + [data, f"hydra.run.dir={tmp_path / 'ddp'}"])
    assert ddp.returncode == 0, ddp.stderr[-3000:]
    print(f"wall: 1 process {t_one:.1f} s, DDP 2 gloo processes {t_ddp:.1f} s")

    run = tmp_path / "ddp"
    log0, log1 = (run / "train.log").read_text(), (run / "train_ddp_process_1.log").read_text()
    assert "training windows" in log1, "rank 1 never ran"  # Lightning re-ran pignn.train for rank 1
    assert "test metrics" in log0 and "test metrics" not in log1, "only rank 0 may write metrics/report"
    assert (run / "report.md").is_file()
    windows = int(re.search(r"train: \d+ scenes, (\d+) training windows", log0).group(1))
    assert windows % 2 == 0, f"{windows} training windows: DistributedSampler would pad; change data.n_train"

    a = json.loads((tmp_path / "one" / "metrics.json").read_text())
    b = json.loads((run / "metrics.json").read_text())
    assert set(a) == set(b)
    assert b["epochs"] == a["epochs"] == 3
    assert b["n_scenes"] == a["n_scenes"] == 8  # each rank rolls out every test scene, counted once
    for key in sorted(set(a) - NOT_METRICS):
        if a[key] is None:
            assert b[key] is None, key
        else:
            assert math.isclose(a[key], b[key], rel_tol=1e-4, abs_tol=1e-9), (key, a[key], b[key])


def test_multirun_with_in_process_ddp_is_refused(tmp_path):
    """DESIGN §10: each rank would re-launch the sweep; refused with one line, exit status 2."""
    proc, _ = train(["-m", "seed=0,1"] + TINY + DDP + [f"data.root={tmp_path / 'data'}",
                                  f"hydra.sweep.dir={tmp_path / 'sweep'}", "hydra.sweep.subdir=${hydra.job.num}"])
    assert proc.returncode == 2, proc.stderr[-2000:]
    assert "multirun" in proc.stderr and "tasks_per_node" in proc.stderr
    assert not list((tmp_path / "sweep").rglob("train_ddp_process_1.log"))


def test_spawn_strategies_are_refused(tmp_path):
    proc, _ = train(TINY + ["++trainer.strategy=ddp_spawn", "trainer.devices=2", f"data.root={tmp_path / 'data'}",
                            f"hydra.run.dir={tmp_path / 'run'}"], timeout=60)
    assert proc.returncode == 2
    assert "use trainer.strategy=ddp" in proc.stderr

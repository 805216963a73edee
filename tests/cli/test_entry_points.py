"""Every entry point shows bad input as one line on stderr with exit status 2, never a traceback."""
from __future__ import annotations

import os
import subprocess
import sys

from tests.conftest import REPO


def _run(*args, timeout=120):
    env = dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    env.pop("PIGNN_TRACEBACK", None)
    return subprocess.run([sys.executable, "-m", *args], cwd=REPO, env=env, capture_output=True, text=True,
                          timeout=timeout)


def _one_line_error(proc, prog, needle):
    assert proc.returncode == 2, proc.stderr[-2000:]
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"{prog}: error: ") and needle in lines[0], proc.stderr
    assert "Traceback" not in proc.stderr


def test_audit_bad_option_is_one_line(tmp_path):
    proc = _run("pignn.audit", "n_scenes=0", "progress=false", f"hydra.run.dir={tmp_path / 'run'}")
    _one_line_error(proc, "pignn.audit", "n_scenes")


def test_stability_bad_key_is_one_line():
    _one_line_error(_run("pignn.stability", "frames=abc"), "pignn.stability", "frames=abc")
    _one_line_error(_run("pignn.stability", "bodies=0"), "pignn.stability", "bodies=0")
    _one_line_error(_run("pignn.stability", "colour=red"), "pignn.stability", "unknown key 'colour'")  # Hydra's


def test_stability_runs():
    proc = _run("pignn.stability", "frames=5", "scenes=2", "bodies=3")
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert proc.stdout.startswith("pignn.stability: ") and "'never_drifted'" in proc.stdout


def test_eval_is_gone():
    """The rooms are metrics/, reports/ and benches/: no alias keeps the old pignn.eval path alive."""
    proc = _run("pignn.eval.stability", "frames=5")
    assert proc.returncode != 0 and "No module named 'pignn.eval'" in proc.stderr

"""The simulator audit: files, one row per condition x engine, and corrected pymunk beating naive."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

REPO = Path(__file__).resolve().parents[2]
POS_TOL_100 = 2e-3  # m; corrected pymunk at 100 substeps against the exact engine (as test_pymunk_engine)
CONSERVED_TOL = 1e-12  # relative; the exact engine's energy (e = 1) and momentum (free space)
MU_TOL = 1e-9  # effective μ of a sliding hit (measured to round-off: 0.4 and 0.16 at μ = 0.4)


def _tiny_config() -> dict:
    cfg = yaml.safe_load((REPO / "conf" / "audit.yaml").read_text())
    cfg.pop("hydra")
    cfg.update(n_scenes=2, n_bodies=[5], steps=10, progress=False)
    cfg["bugs"]["trials"] = 8
    return cfg


def test_audit_writes_tables_and_corrected_beats_naive(tmp_path):
    from pignn.benches.audit import run_audit

    cfg = _tiny_config()
    result = run_audit(cfg, tmp_path)
    for name in ("audit.md", "audit.json", "audit.png"):
        assert (tmp_path / name).stat().st_size > 0
    md = (tmp_path / "audit.md").read_text()
    data = json.loads((tmp_path / "audit.json").read_text())
    pairs = {(r["condition"], r["engine"]) for r in data["rows"]}
    assert pairs == {(c, e) for c in cfg["conditions"] for e in cfg["engines"]}
    for cond in cfg["conditions"]:
        for engine in cfg["engines"]:
            assert f"| {cond} | 5 | {engine} |" in md
    rows = {(r["condition"], r["engine"]): r for r in result["rows"]}
    for cond, spec in cfg["conditions"].items():
        err = {e: rows[cond, e]["position_error"]["10"] for e in cfg["engines"]}
        # a second engine agrees with the reference, and closer with each 10x of substeps (measured
        # at frame 10: corrected-100 2e-4 to 6e-4 m, naive 0.01 to 0.05 m)
        assert err["corrected-100"] < POS_TOL_100
        assert err["corrected-1"] > err["corrected-10"] > err["corrected-100"]
        assert err["corrected-100"] < err["naive"]
        # the reference itself answers to the conservation laws (measured ~1e-16)
        if spec["restitution"] == 1.0:
            assert rows[cond, "exact"]["energy_drift"] < CONSERVED_TOL
        if not spec["box"]:
            assert rows[cond, "exact"]["momentum_drift"] < CONSERVED_TOL
    assert rows["free-elastic", "corrected-100"]["energy_drift"] < 1e-9
    assert rows["box-elastic", "corrected-1"]["momentum_drift"] is None  # walls take momentum
    bugs = {b["bug"]: b for b in data["bugs"]}
    assert bugs["elasticities multiply (pair)"]["naive"] == pytest.approx(0.25, abs=0.02)
    assert bugs["elasticities multiply (pair)"]["corrected"] == pytest.approx(0.5, abs=0.02)
    friction = bugs["frictions multiply"]
    assert friction["physical"] == 0.4 and friction["reverted_setting"] == "friction_rule=raw"
    assert friction["corrected"] == pytest.approx(0.4, abs=MU_TOL)
    assert friction["naive"] == pytest.approx(0.16, abs=MU_TOL) == friction["reverted"]
    assert "| frictions multiply |" in md and "frictions multiply: 0.16 → 0.4 (0.4)" in md
    assert "What each fix buys" in md and "bug → measured effect" in md


@pytest.mark.parametrize("mu", [0.1, 0.4, 0.9])
def test_frictions_multiply_sqrt_gives_mu_and_raw_gives_mu_squared(mu):
    from pignn.benches.audit import effective_friction
    from pignn.physics.pymunk_engine import PRESETS, settings_for

    assert effective_friction(PRESETS["corrected"], mu) == pytest.approx(mu, abs=MU_TOL)  # sqrt(μ) per shape
    assert effective_friction(settings_for("corrected", friction_rule="raw"), mu) == pytest.approx(mu**2, abs=MU_TOL)
    assert effective_friction(PRESETS["naive"], mu) == pytest.approx(mu**2, abs=MU_TOL)  # μ per shape


def test_audit_cli(tmp_path):
    env = dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    out = tmp_path / "run"
    proc = subprocess.run([sys.executable, "-m", "pignn.audit", "n_scenes=2", "n_bodies=[5]", "steps=10", "bugs.trials=4",
                           "progress=false", f"hydra.run.dir={out}"],
                          cwd=REPO, env=env, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "| free-elastic | 5 | naive |" in proc.stdout
    for name in ("audit.md", "audit.json", "audit.png"):
        assert (out / name).exists()

"""evaluate on the rough suites (friction and spin, DESIGN §6): the real suite list, shrunk to seconds."""
import json

import pytest

from pignn.benches.evaluate import evaluate_checkpoint
from pignn.model.checkpoint import SHIPPED

ROUGH = ("rough_aimed", "rough_pileup_8", "rough_pileup_10")
SMOOTH = ("pileup_8", "pileup_10")
# corrected pymunk at 100 substeps against the exact engine with friction: ~1e-3 rad/s apart (DESIGN §1),
# far inside the 0.1 m/s rim-speed tolerance on these short rollouts
PYMUNK_SPIN_FLOOR = 0.95


def design_suites(names, **shrink) -> dict:
    """The named suites as conf/evaluate.yaml composes them (its default suite list), each shrunk."""
    from hydra import compose, initialize_config_dir
    from omegaconf import OmegaConf

    from tests.conftest import CONF

    with initialize_config_dir(config_dir=str(CONF), version_base=None):
        suites = OmegaConf.to_container(compose("evaluate"), resolve=True)["suites"]
    assert set(ROUGH) | {"rough_pileup_20", "rough_box"} <= set(suites)  # scored by a plain pignn.evaluate
    return {n: {**suites[n], **shrink} for n in names}


@pytest.mark.skipif(not SHIPPED.is_file(), reason="no shipped checkpoint")
def test_evaluate_scores_the_rough_suites_with_spin_accuracy_and_pools_the_pile_ups(tmp_path):
    suites = design_suites(ROUGH + SMOOTH, steps=8, baseline_scenes=1)
    metrics = evaluate_checkpoint(None, tmp_path, suites, n_scenes=2, seed=0, test_split=False,
                                  baseline_substeps=(100,))
    saved = json.loads((tmp_path / "metrics.json").read_text())
    for name in ROUGH:
        assert 0.0 <= saved[f"{name}/spin_accuracy"] <= 1.0 and saved[f"{name}/n_rough"] == 2
        assert saved[f"{name}/pymunk100_spin_accuracy"] >= PYMUNK_SPIN_FLOOR  # pymunk with friction (√μ per shape)
        assert saved[f"{name}/chaos_floor_spin_accuracy"] == 1.0  # 1e-6 m off changes no spin in 8 frames
        assert 0.0 <= saved[f"{name}/baseline_model_spin_accuracy"] <= 1.0
    for name in SMOOTH:  # a smooth suite's numbers are as they were: no spin
        assert f"{name}/accuracy" in saved and not any(k.startswith(f"{name}/") and "spin" in k for k in saved)
    # each family pooled on its own: every body-frame once, so the pooled share lies between the parts
    assert metrics["rough_pileup_pooled/n_scenes"] == 4 and metrics["pileup_pooled/n_scenes"] == 4
    parts = [metrics[f"rough_pileup_{n}/spin_accuracy"] for n in (8, 10)]
    assert min(parts) <= metrics["rough_pileup_pooled/spin_accuracy"] <= max(parts)
    assert "pileup_pooled/spin_accuracy" not in metrics
    report = (tmp_path / "report.md").read_text()
    rough_part = report.split("\n## Rough suites (", 1)[1].split("\n## ", 1)[0]
    assert "spin_accuracy" in rough_part and "pymunk100_spin_accuracy" in rough_part
    assert all(f"| {n} |" in rough_part for n in ROUGH + ("rough_pileup_pooled",))
    assert not any(f"| {n} |" in rough_part for n in SMOOTH)
    assert "](figures/rough_suites.png)" in report and (tmp_path / "figures" / "rough_suites.png").stat().st_size > 0
    assert "](figures/rough_pileup_10.gif)" in report and "](figures/pileup_10.gif)" in report

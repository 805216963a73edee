"""The no-prior experiments of issue 11 run end to end on a tiny config (fit, test, metrics.json)."""
import pytest

from pignn.training.run import train
from tests.conftest import TINY, compose


@pytest.mark.parametrize("name", ["paper_model", "ablation_nodedecoder", "ablation_noprior"])
def test_no_prior_experiment_fast_dev_run(name, tmp_path):
    cfg = compose(TINY + [f"+experiment={name}", f"data.root={tmp_path / 'data'}", "+trainer.fast_dev_run=true",
                          "trainer.max_epochs=1"])
    assert cfg["model"]["prior"] is False
    metrics = train(cfg, tmp_path / "run")
    assert 0.0 <= metrics["accuracy"] <= 1.0
    assert (tmp_path / "run" / "metrics.json").is_file()


@pytest.mark.parametrize("arm", ["base", "no_attention", "no_physics_loss", "graph_full", "graph_radius",
                                 "decoder_equivariant", "decoder_node"])
def test_every_ablation_arm_trains_on_the_learned_recipe(arm, tmp_path):
    """conf/ablation/ on top of +experiment=learned (polar impulse, velocity_l1): fit, test, metrics."""
    cfg = compose(TINY + ["+experiment=learned", f"+ablation={arm}", f"data.root={tmp_path / 'data'}",
                          "+trainer.fast_dev_run=true", "trainer.max_epochs=1"])
    metrics = train(cfg, tmp_path / "run")
    assert 0.0 <= metrics["accuracy"] <= 1.0 and metrics["momentum_error"] >= 0

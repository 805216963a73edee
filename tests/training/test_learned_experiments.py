"""The design card's ablations and the other model experiments run end to end on a tiny config
(fit, test, metrics.json), each on the learned model it ablates."""
import pytest

from pignn.training.run import train
from tests.conftest import TINY, compose

ARMS = ["ablation_noattn", "ablation_nophys", "ablation_fullgraph", "ablation_nodedecoder", "ablation_frame",
        "paper_model", "ablation_nofriction", "ablation_gat", "rough"]


@pytest.mark.parametrize("name", ARMS)
def test_every_model_experiment_trains_and_tests(name, tmp_path):
    cfg = compose(TINY + [f"+experiment={name}", f"data.root={tmp_path / 'data'}", "+trainer.fast_dev_run=true",
                          "trainer.max_epochs=1"])
    assert cfg["model"]["prior"] is False  # every arm ablates the learned model, none runs eq. 4
    metrics = train(cfg, tmp_path / "run")
    assert 0.0 <= metrics["accuracy"] <= 1.0 and metrics["momentum_error"] >= 0
    assert (tmp_path / "run" / "metrics.json").is_file()

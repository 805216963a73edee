"""``python -m pignn.export``: an inference checkpoint, or the weight average of several, and bad input as one line."""
from __future__ import annotations

import torch

from tests.cli.test_entry_points import _one_line_error, _run
from tests.conftest import REPO

PAPER = REPO / "pignn" / "pretrained" / "paper.ckpt"
LEARNED = REPO / "pignn" / "pretrained" / "pignn.ckpt"


def _weights(path):
    return torch.load(path, map_location="cpu", weights_only=True)["state_dict"]


def _shifted_copy(src, dst, shift):
    ckpt = torch.load(src, map_location="cpu", weights_only=True)
    ckpt["state_dict"] = {k: v + shift if v.is_floating_point() else v for k, v in ckpt["state_dict"].items()}
    torch.save(ckpt, dst)


def test_export_averages_checkpoints(tmp_path):
    """The mean of paper.ckpt shifted by +0.25 and by -0.25 is paper.ckpt, written by the command line."""
    up, down, out = tmp_path / "up.ckpt", tmp_path / "down.ckpt", tmp_path / "mean.ckpt"
    _shifted_copy(PAPER, up, 0.25)
    _shifted_copy(PAPER, down, -0.25)
    proc = _run("pignn.export", f"checkpoint=[{up},{down}]", f"out={out}")
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert proc.stdout.startswith("pignn.export: the average of 2 checkpoints -> ")
    mean, shipped = _weights(out), _weights(PAPER)
    assert mean.keys() == shipped.keys()
    for key, value in shipped.items():
        assert value.dtype == mean[key].dtype
        assert torch.allclose(mean[key].double(), value.double(), atol=1e-6), key


def test_export_bad_input_is_one_line_and_writes_nothing(tmp_path):
    out = tmp_path / "out.ckpt"
    _one_line_error(_run("pignn.export", f"checkpoint={tmp_path / 'none.ckpt'}", f"out={out}"),
                    "pignn.export", "no such checkpoint")
    _one_line_error(_run("pignn.export", f"checkpoint=[{PAPER},{LEARNED}]", f"out={out}"),
                    "pignn.export", "another architecture than")
    _one_line_error(_run("pignn.export", f"checkpoint={PAPER}", f"out={tmp_path / 'out.pt'}"),
                    "pignn.export", "must end in .ckpt")
    _one_line_error(_run("pignn.export", f"checkpoint={PAPER}", f"out={PAPER}"),
                    "pignn.export", "is one of the checkpoints read")
    _one_line_error(_run("pignn.export", f"out={out}"), "pignn.export", "checkpoint")
    assert list(tmp_path.iterdir()) == []

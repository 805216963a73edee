"""data.quiet_share: how many contact-free windows the training split keeps (issue 11: the full-graph
node decoder must see frames where Δv = 0)."""
from pignn.data.datamodule import RolloutDataModule


def test_quiet_share_sets_how_many_contact_free_windows_are_kept(tiny_cfg):
    counts = {}
    for share in (0.0, 0.5, 1.0):
        dm = RolloutDataModule({**tiny_cfg["data"], "quiet_share": share})
        counts[share] = len(dm.windows("train"))
    steps, unroll = tiny_cfg["data"]["steps"], tiny_cfg["data"]["unroll"]
    assert 0 < counts[0.0] < counts[0.5] < counts[1.0]
    assert counts[1.0] == tiny_cfg["data"]["n_train"] * (steps - unroll + 1)  # every window

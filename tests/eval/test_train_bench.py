"""suite=train measures every processor variant on the same batches."""
from pignn.eval.train_bench import VARIANTS, run_train_bench


def test_train_bench_rows_for_every_variant(tiny_cfg, tmp_path):
    out = run_train_bench(tiny_cfg, tmp_path, rounds=1, batches=2)
    assert [r["variant"] for r in out["rows"]] == list(VARIANTS)
    assert out["rows"][0]["vs_default"] == 1.0
    assert all(r["windows_per_s"] > 0 for r in out["rows"])
    assert (tmp_path / "train_bench.md").is_file()

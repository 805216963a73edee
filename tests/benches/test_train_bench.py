"""suite=train measures every processor variant on the same batches."""
import itertools
import types

import pytest

from pignn.benches import train_bench
from pignn.benches.train_bench import VARIANTS, run_train_bench

ROUNDS, BATCHES = 2, 2


def test_train_bench_rows_for_every_variant(tiny_cfg, tmp_path, monkeypatch):
    """A fake clock gives variant k (k = 0, 1, …) exactly k + 1 s per round, so windows/s and the ratio
    to the default are known numbers: ROUNDS·BATCHES·batch_size / (ROUNDS·(k + 1)) and 1 / (k + 1)."""
    elapsed = itertools.cycle(range(1, len(VARIANTS) + 1))  # the timed loop calls the clock twice per variant
    now = iter(t for dt in elapsed for t in (0.0, float(dt)))
    monkeypatch.setattr(train_bench, "time", types.SimpleNamespace(perf_counter=lambda: next(now)))
    out = run_train_bench(tiny_cfg, tmp_path, rounds=ROUNDS, batches=BATCHES)
    assert [r["variant"] for r in out["rows"]] == list(VARIANTS)
    windows = ROUNDS * BATCHES * tiny_cfg["data"]["batch_size"]  # the tiny training split fills both batches
    for k, row in enumerate(out["rows"]):
        assert row["windows_per_s"] == pytest.approx(windows / (ROUNDS * (k + 1)), rel=1e-12)
        assert row["vs_default"] == pytest.approx(1 / (k + 1), rel=1e-12)
    assert (tmp_path / "train_bench.md").is_file()

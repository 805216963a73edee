"""The speed and scale benches end to end on a tiny configuration, with a tiny untrained simulator
that starts as the eq. 4 prior (model.prior=true: the learned correction starts at zero)."""
from __future__ import annotations

import json

import pytest
import torch

# Accuracy@0.5r on the 4 bench scenes of 20 frames (measured): the untrained prior model 1.0,
# constant velocity 0.885, the same tiny model without the prior (random weights) 0.87.
PRIOR_ACCURACY_FLOOR = 0.99
CV_ACCURACY_CEILING = 0.95  # these scenes have contacts: a method that ignores them must lose accuracy


def _bench_cfg(scene_set: str | None = None, **changes) -> dict:
    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir
    from omegaconf import OmegaConf

    from tests.conftest import CONF

    overrides = ["model.hidden=16", "model.heads=2", "model.layers=1", "checkpoints=[]", "shipped=false"]
    overrides += [f"bench_scenes={scene_set}"] if scene_set else []
    with initialize_config_dir(config_dir=str(CONF), version_base=None):
        cfg = OmegaConf.to_container(hydra_compose("bench", overrides=overrides), resolve=True)
    cfg.pop("hydra", None)
    cfg.update(changes)
    return cfg


@pytest.fixture
def tiny_variant():
    from pignn.benches.bench import Variant
    from pignn.model.simulator import LearnedSimulator

    torch.manual_seed(0)
    return Variant("gnn tiny", LearnedSimulator(hidden=16, heads=2, layers=1, prior=True).eval(), trained=False)


def test_speed_bench_rows_files_and_physics(tmp_path, tiny_variant):
    from pignn.benches.bench import run_bench

    # 20 frames: enough for contacts, so that ignoring them costs accuracy (at 5 frames every method scores 1)
    cfg = _bench_cfg(n_scenes=4, steps=20, batch_sizes=[1, 4], latency_scenes=2, timing_scenes=4, repeats=1)
    result = run_bench(cfg, tmp_path, variants=[tiny_variant])
    for name in ("bench.md", "bench.json", "pareto.png"):
        assert (tmp_path / name).stat().st_size > 0
    rows = json.loads((tmp_path / "bench.json").read_text())["rows"]
    methods = {r["method"] for r in rows}
    assert methods == set(cfg["engines"]) | {"constant velocity", "gnn tiny"}
    assert {r["batch"] for r in rows if r["method"] == "gnn tiny"} == {1, 4}
    by = {(r["method"], r["batch"]): r for r in rows}
    # scored against the exact engine: a second engine agrees on every body-frame, ignoring contacts does not
    assert by["pymunk-corrected-100", 1]["accuracy"] == 1.0
    assert by["constant velocity", 1]["accuracy"] < CV_ACCURACY_CEILING
    gnn = by["gnn tiny", 1]["accuracy"]
    assert gnn >= PRIOR_ACCURACY_FLOOR and gnn > by["constant velocity", 1]["accuracy"]
    assert by["constant velocity", 1]["scene_frames_per_s"] > by["pymunk-corrected-100", 1]["scene_frames_per_s"]
    assert all(r["scene_frames_per_s"] > 0 and 0 <= r["accuracy"] <= 1 for r in rows)
    assert all((r["latency_ms"] is not None) == (r["batch"] == 1) for r in rows)
    assert by["exact", 1]["ratio_vs"] is not None  # corrected pymunk at 100 substeps matches the truth here
    assert by["solver", 1]["accuracy"] == by["solver", 4]["accuracy"] == 1.0  # the solver is exact to round-off
    assert not any("spin_accuracy" in r for r in rows)  # smooth scenes: no spin column
    md = (tmp_path / "bench.md").read_text()
    assert "| exact | cpu | 1 |" in md and "## Verdict" in md
    if not torch.cuda.is_available():
        assert any("GPU" in note and "not measured" in note for note in result["not_measured"])
    assert any("one scene, 50 frames" in k for k in result["targets"])
    # where the batched GNN's time goes: shares of one hooked run, each in [0, 1], together at most all of it
    split = by["gnn tiny", 4]
    assert 0 < split["network_share"] < 1 and 0 < split["decoder_share"] < 1
    assert split["network_share"] + split["decoder_share"] <= 1
    assert split["network_floor_ratio"] >= 1 and "network_share" not in by["gnn tiny", 1]
    assert "Where the learned model's time goes" in md and "gnn tiny, batch 4: message passing" in md


def test_speed_bench_without_checkpoint_uses_untrained_model(tmp_path):
    from pignn.benches.bench import load_variants

    cfg = _bench_cfg(checkpoints=[str(tmp_path / "missing.ckpt")])
    variants, notes = load_variants(cfg)
    assert len(variants) == 1 and not variants[0].trained
    assert any("missing.ckpt" in n for n in notes) and any("untrained" in n for n in notes)


def test_speed_bench_loads_a_checkpoint(tmp_path):
    from pignn.benches.bench import load_variants
    from pignn.model.checkpoint import simulator_from_config

    cfg = _bench_cfg()
    cfg["model"].update(prior=True, kinematics="frame")  # a hybrid: the bench adds its prior alone
    sim = simulator_from_config(cfg)
    path = tmp_path / "run" / "checkpoints" / "best.ckpt"
    path.parent.mkdir(parents=True)
    torch.save({"hyper_parameters": {"cfg": cfg}, "state_dict": {f"sim.{k}": v for k, v in sim.state_dict().items()}},
               path)
    variants, notes = load_variants({**cfg, "checkpoints": [str(path)]})
    assert [(v.name, v.trained) for v in variants] == [("gnn run/best", True), ("gnn run/best prior alone", True)]
    assert not notes
    assert variants[0].info["checkpoint"] == str(path) and variants[0].info["hidden"] == 16
    assert variants[0].sim.correction and not variants[1].sim.correction  # the second runs no network
    only, _ = load_variants({**cfg, "checkpoints": [str(path)], "prior_alone": False})
    assert [v.name for v in only] == ["gnn run/best"]


def test_scale_bench_edges_bounded_for_contact_and_growing_for_full(tmp_path):
    from pignn.benches.scale_bench import run_scale_bench

    cfg = _bench_cfg()
    cfg["scale"].update(n_bodies=[10, 50], density_n=50, packings=[0.05, 0.3], small_scenes=4, small_n=10,
                        target_n=50, repeats=1, exact_steps=2, parts=["graphs"])
    result = run_scale_bench(cfg, tmp_path)
    for name in ("scale.md", "scale.json", "scale.png"):
        assert (tmp_path / name).stat().st_size > 0
    n_rows = {(r["kind"], r["n"]): r for r in result["rows"] if r["sweep"] == "n"}
    assert set(n_rows) == {(k, n) for k in ("contact", "radius", "full", "exact") for n in (10, 50)}
    assert n_rows["full", 10]["edges_per_body"] == 9 and n_rows["full", 50]["edges_per_body"] == 49
    assert n_rows["contact", 50]["edges_per_body"] <= 6  # bounded by the neighbours a disk can reach in dt
    dense = {r["packing"]: r for r in result["rows"] if r["sweep"] == "density" and r["kind"] == "radius"}
    assert dense[0.3]["edges_per_body"] > dense[0.05]["edges_per_body"]
    assert all(r["ms_per_frame"] > 0 and r["peak_mb"] >= 0 for r in result["rows"])
    assert set(result["targets"]) == {"contact", "radius", "full"}


def test_solver_scale_rows_fits_targets_and_files(tmp_path):
    """The issue-19 part on tiny scenes: every engine row, agreement with exact, the fits and targets."""
    from pignn.benches.scale_bench import run_scale_bench

    cfg = _bench_cfg()
    cfg["scale"]["parts"] = ["solver"]
    cfg["scale"]["solver"].update(frames=2, scenes=[[100, "crowded"], [200, "sparse"]], sweep_n=[100, 200],
                                  peak_n=300, small_scenes=3, repeats=1)
    result = run_scale_bench(cfg, tmp_path)
    assert [p.name for p in result["written"]] == ["solver_scale.md", "solver_scale.json", "solver_scale.png"]
    assert all(p.stat().st_size > 0 for p in result["written"])
    rows = result["solver"]["rows"]
    assert {(r["engine"], r["n"], r["kind"]) for r in rows if r["sweep"].startswith("scenes")} == {
        (e, n, k) for e in ("solver", "exact", "pymunk-100", "hybrid") for n, k in ((100, "crowded"), (200, "sparse"))}
    solver = [r for r in rows if r["engine"] == "solver"]
    assert all(r["accuracy"] == 1.0 and r["max_err"] < 1e-9 and r["penetration"] < 1e-9 for r in solver)
    assert set(result["solver"]["fits"]) >= {"solver crowded", "solver sparse", "exact crowded"}
    assert all(t["target"] and isinstance(t["met"], bool) for t in result["solver"]["targets"])
    with pytest.raises(ValueError, match="scale.parts: unknown part 'gpu'; choose from graphs, solver"):
        run_scale_bench({**cfg, "scale": {**cfg["scale"], "parts": ["gpu"]}}, tmp_path)


def test_bench_config_composes():
    cfg = _bench_cfg()
    assert cfg["suite"] == "speed" and cfg["threads"] == 1 and cfg["batch_sizes"] == [1, 64, 1024]
    assert {"model", "graph", "data"} <= set(cfg) and "exact" in cfg["engines"]


@pytest.mark.parametrize("scene_set, suite", [("aimed", "aimed"), ("free", "free"), ("pileup", "pileup_20"),
                                              ("box", "box_elastic"), ("crowded_box", "crowded_box"),
                                              ("inelastic", "inelastic"), ("rough_aimed", "rough_aimed"),
                                              ("rough_pileup", "rough_pileup_20"), ("rough_box", "rough_box")])
def test_each_bench_scene_set_is_a_design_suite(scene_set, suite):
    """The scene sets are written once (conf/scene_suites/design.yaml): a bench scene set is an
    evaluate suite, drawn at the bench's body count."""
    from hydra import compose, initialize_config_dir
    from omegaconf import OmegaConf

    from tests.conftest import CONF

    with initialize_config_dir(config_dir=str(CONF), version_base=None):
        bench = OmegaConf.to_container(compose("bench", overrides=[f"bench_scenes={scene_set}"]), resolve=True)
        evaluate = OmegaConf.to_container(compose("evaluate"), resolve=True)
    assert bench["sampler"] == evaluate["suites"][suite]
    assert bench["n_bodies"][0] in evaluate["suites"][suite]["n_bodies"]


def test_test_data_default_is_the_default_dataset():
    from hydra import compose, initialize_config_dir
    from omegaconf import OmegaConf

    from tests.conftest import CONF, compose as compose_run

    with initialize_config_dir(config_dir=str(CONF), version_base=None):
        evaluate = OmegaConf.to_container(compose("evaluate", overrides=["test_data=default"]), resolve=True)
    assert evaluate["test_data"] == compose_run()["data"]


ROUGH_ENGINES = ("exact", "solver", "pymunk-naive-1", "pymunk-corrected-100")


def test_rough_bench_scene_set_reports_spin_accuracy(tmp_path, tiny_variant):
    """bench_scenes=rough_aimed: the suite's rough scenes from its own seed stream (``stream`` goes to the
    seed, not to SamplerConfig), and every row's spin accuracy beside its accuracy."""
    from pignn.benches.bench import bench_scenes, run_bench
    from pignn.data.sampler import SamplerConfig, sample_scenes

    cfg = _bench_cfg("rough_aimed", n_scenes=3, steps=10, batch_sizes=[1, 3], latency_scenes=1, timing_scenes=2,
                     repeats=1)
    cfg["engines"] = {k: cfg["engines"][k] for k in ROUGH_ENGINES}
    scenes = bench_scenes(cfg)
    assert all(s.is_rough and s.n == 5 for s in scenes)
    spec = {k: tuple(v) if isinstance(v, list) else v for k, v in cfg["sampler"].items() if k != "stream"}
    same = sample_scenes(SamplerConfig(**{**spec, "n_bodies": (5,), "steps": 10}), 3, [0, cfg["sampler"]["stream"]])
    assert [s.friction for s in scenes] == [s.friction for s in same]
    result = run_bench(cfg, tmp_path, variants=[tiny_variant])
    by = {(r["method"], r["batch"]): r for r in result["rows"]}
    assert set(by) >= {(m, 1) for m in ROUGH_ENGINES} | {("solver", 3), ("gnn tiny", 1), ("gnn tiny", 3)}
    assert all(0.0 <= r["spin_accuracy"] <= 1.0 for r in result["rows"])
    # the truth, the solver (exact to round-off) and corrected pymunk with friction agree on the spin
    for method in ("exact", "solver", "pymunk-corrected-100"):
        assert by[method, 1]["spin_accuracy"] >= 0.95, method
    md = (tmp_path / "bench.md").read_text()
    assert "| accuracy | spin accuracy |" in md and "rough aimed scenes of 5 bodies" in md
    assert "Spin accuracy (rim-speed error ≤ 0.1 m/s)" in result["verdict"]
    assert json.loads((tmp_path / "bench.json").read_text())["rows"][0]["spin_accuracy"] == 1.0

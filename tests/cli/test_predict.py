"""predict and load_model: the shipped checkpoint, batched .jsonl scoring, bad input."""
import json
import os
import subprocess
import sys

import numpy as np
import pytest

import pignn
from pignn.data.sampler import SamplerConfig, sample_scenes
from pignn.model.checkpoint import SHIPPED, load_model
from pignn.physics.scene import Scene
from tests.conftest import REPO, SHARED

HEAD_ON = Scene([[-2.0, 0.0], [2.0, 0.0]], [[1.5, 0.0], [-1.5, 0.0]], [1.0, 1.0], [0.5, 0.5])
ROUGH_OBLIQUE = SHARED / "scenes" / "rough_oblique.json"
pytestmark = pytest.mark.skipif(not SHIPPED.is_file(), reason="no shipped checkpoint")


def run(*args, cwd=None, umask=None):
    return subprocess.run([sys.executable, "-m", "pignn.predict", *map(str, args)], cwd=cwd,
                          preexec_fn=None if umask is None else (lambda: os.umask(umask)),
                          env={**os.environ, "PYTHONPATH": str(REPO)}, capture_output=True, text=True, timeout=120)


def test_shipped_model_swaps_velocities_in_a_head_on_hit():
    pred = pignn.load_model().rollout(HEAD_ON, steps=30)
    v = pred.velocities[-1]
    assert np.allclose(v, [[-1.5, 0.0], [1.5, 0.0]], atol=0.05 * 1.5)  # within 5 %
    assert not pred.diverged


def test_shipped_model_conserves_momentum_and_is_deterministic():
    scenes = sample_scenes(SamplerConfig(n_bodies=(5,)), 4, seed=3)
    model = load_model()
    a, b = model.rollout(scenes), model.rollout(scenes)
    for s, t, u in zip(scenes, a, b):
        p = np.einsum("n,tnk->tk", s.masses, t.velocities)
        assert np.abs(p - p[0]).max() <= 1e-9 * np.sum(s.masses * np.linalg.norm(s.velocities, axis=1))
        assert np.array_equal(t.positions, u.positions)


def test_batched_rollout_equals_one_at_a_time():
    scenes = sample_scenes(SamplerConfig(n_bodies=(2, 5)), 3, seed=4)
    model = load_model()
    batched = model.rollout(scenes)
    for s, t in zip(scenes, batched):
        assert np.allclose(model.rollout(s).positions, t.positions, atol=1e-9)


def test_predict_jsonl_of_mixed_counts_keeps_the_order(tmp_path):
    scenes = sample_scenes(SamplerConfig(n_bodies=(2, 3, 4, 5)), 6, seed=5)
    src = tmp_path / "s.jsonl"
    src.write_text("".join(s.to_json() + "\n" for s in scenes))
    out = tmp_path / "t.jsonl"
    r = run(f"scene={src}", f"out={out}", "steps=10")
    assert r.returncode == 0, r.stderr
    trajs = [json.loads(line) for line in out.read_text().splitlines()]
    assert len(trajs) == len(scenes)
    for s, t in zip(scenes, trajs):
        pos = np.array(t["positions"])
        assert pos.shape == (11, s.n, 2)
        assert np.allclose(pos[0], s.positions)


def test_predict_writes_a_gif(tmp_path):
    src = tmp_path / "s.json"
    HEAD_ON.to_json(src)
    r = run(f"scene={src}", f"out={tmp_path / 't.json'}", f"gif={tmp_path / 'a.gif'}", "steps=10")
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "a.gif").read_bytes()[:3] == b"GIF"


@pytest.mark.parametrize("content, needle", [
    ('{"positions": [[0, 0], [0.5, 0]], "velocities": [[0, 0], [0, 0]], "masses": [1, 1], "radii": [0.5, 0.5]}',
     "bodies 0 and 1 overlap"),
    ('{"positions": [[0, 0]], "velocities": [[0, 0]], "masses": [-1], "radii": [0.5]}', "body 0: field 'masses'"),
    ('{"positions": [[0, 0]], "velocities"', "unreadable JSON"),
])
def test_predict_bad_input_exits_2_with_one_line_and_no_output(tmp_path, content, needle):
    src, out = tmp_path / "s.json", tmp_path / "t.json"
    src.write_text(content)
    r = run(f"scene={src}", f"out={out}")
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0] and str(src) in lines[0]
    assert "Traceback" not in r.stderr and not out.exists()


def test_predict_bad_checkpoint_exits_2(tmp_path):
    src = tmp_path / "s.json"
    HEAD_ON.to_json(src)
    bad = tmp_path / "x.ckpt"
    bad.write_bytes(b"not a checkpoint")
    r = run(f"scene={src}", f"out={tmp_path / 't.json'}", f"checkpoint={bad}")
    assert r.returncode == 2 and "not a readable checkpoint" in r.stderr
    assert not (tmp_path / "t.json").exists()


def test_load_model_refuses_a_missing_file(tmp_path):
    with pytest.raises(ValueError, match="no such checkpoint"):
        load_model(tmp_path / "missing.ckpt")


def test_predict_runs_on_the_named_device(tmp_path):
    src, out = tmp_path / "s.json", tmp_path / "t.json"
    HEAD_ON.to_json(src)
    r = run(f"scene={src}", f"out={out}", "device=cpu", "steps=5")
    assert r.returncode == 0, r.stderr
    traj = json.loads(out.read_text())
    assert len(traj["positions"]) == 6 and "angular_velocities" not in traj and "angles" not in traj  # smooth


@pytest.mark.parametrize("value, needle", [("cuda:99", "device=cuda:99: "), ("banana", "expected a torch device")])
def test_predict_refuses_a_device_it_does_not_have(tmp_path, value, needle):
    src, out = tmp_path / "s.json", tmp_path / "t.json"
    HEAD_ON.to_json(src)
    r = run(f"scene={src}", f"out={out}", f"device={value}")
    assert r.returncode == 2 and needle in r.stderr and "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and not out.exists()


def test_predict_writes_only_its_files_with_the_users_umask(tmp_path):
    HEAD_ON.to_json(tmp_path / "s.json")
    r = run("scene=s.json", "out=t.json", "gif=a.gif", "steps=5", cwd=tmp_path, umask=0o027)
    assert r.returncode == 0, r.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.gif", "s.json", "t.json"]  # no outputs/, .hydra/, log
    assert (tmp_path / "t.json").stat().st_mode & 0o777 == 0o640  # not the temporary file's 0600


@pytest.mark.parametrize("arg, needle", [("colour=red", "unknown key 'colour'"), ("steps", "cannot read 'steps'"),
                                         ("frames=3", "unknown key 'frames'")])
def test_predict_hydra_errors_are_one_line(tmp_path, arg, needle):
    HEAD_ON.to_json(tmp_path / "s.json")
    r = run("scene=s.json", "out=t.json", arg, cwd=tmp_path)
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2 and len(lines) == 1 and lines[0].startswith("pignn.predict: error: ") and needle in lines[0]
    assert [p.name for p in tmp_path.iterdir()] == ["s.json"]


@pytest.mark.skipif(not ROUGH_OBLIQUE.is_file(), reason="shared/scenes/ is not beside the repository")
def test_predict_on_a_rough_scene_writes_its_spin_and_draws_it(tmp_path):
    """rough_oblique.json (μ 0.4, ω [3, -1] rad/s): out= holds ω and the angles per frame, and the GIF
    is drawn (each disk's radius line at its angle: tests/metrics/test_figures.py)."""
    out, gif = tmp_path / "t.json", tmp_path / "a.gif"
    r = run(f"scene={ROUGH_OBLIQUE}", f"out={out}", f"gif={gif}", "steps=10")
    assert r.returncode == 0, r.stderr
    traj = json.loads(out.read_text())
    omega, angles = np.array(traj["angular_velocities"]), np.array(traj["angles"])
    assert omega.shape == angles.shape == (11, 2)
    np.testing.assert_array_equal(omega[0], Scene.from_json(ROUGH_OBLIQUE).angular_velocities)
    assert np.array_equal(angles[0], [0.0, 0.0]) and np.all(np.sign(angles[-1]) == [1, -1])  # turned as spun
    assert gif.read_bytes()[:3] == b"GIF"

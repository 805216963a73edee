"""``python -m pignn.simulate``: bad input exits 2 with one stderr line and writes nothing; good input
gives trajectory files of T+1 frames whose frame 0 is the input (DESIGN §7).

Most bad inputs run in-process through ``main(argv)`` (cheap); a representative few run as real
subprocesses, to check the exit status, the single stderr line and the absence of a traceback
as a user sees them.
"""
import importlib
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
SCENES = ROOT.parent / "shared" / "scenes"
cli = importlib.import_module("pignn.simulate")  # not `import pignn.simulate`: that name is also the API function

ENGINES = ["exact", "solver", "pymunk"]


def scene(**changes) -> dict:
    d = {"positions": [[0.0, 0.0], [3.0, 0.0], [0.0, 3.0]],
         "velocities": [[1.0, 0.0], [-1.0, 0.0], [0.0, -1.0]],
         "masses": [1.0, 2.0, 0.5], "radii": [0.5, 0.4, 0.3], "restitution": 0.9, "steps": 6}
    d.update(changes)
    return {k: v for k, v in d.items() if v is not ...}


# (file content, words the one-line message must hold besides the file name)
BAD_FILES = {
    "unreadable": ('{"positions": [[0, 0]', ["unreadable JSON"]),
    "empty": ("", ["unreadable JSON"]),
    "not_object": ("[]", ["JSON object"]),
    "missing_field": (scene(masses=...), ["missing field 'masses'"]),
    "unknown_field": (scene(colour="red"), ["unknown field 'colour'"]),
    "string_number": (scene(masses=[1, "2", 1]), ["body 1", "'masses'"]),
    "positions_3d": (scene(positions=[[0, 0, 0], [3, 0, 0], [0, 3, 0]]), ["body 0", "'positions'"]),
    "lengths": (scene(radii=[0.5, 0.4]), ["body 2", "'radii'"]),
    "nan": (scene(velocities=[[1, 0], [math.nan, 0], [0, 0]]), ["body 1", "'velocities'", "not finite"]),
    "inf": (scene(positions=[[0, 0], [3, 0], [0, math.inf]]), ["body 2", "'positions'", "not finite"]),
    "mass_zero": (scene(masses=[1, 0, 1]), ["body 1", "'masses'"]),
    "radius_negative": (scene(radii=[0.5, 0.4, -0.3]), ["body 2", "'radii'"]),
    "e_negative": (scene(restitution=-0.5), ["'restitution'"]),
    "e_above_one": (scene(restitution=1.5), ["'restitution'"]),
    "overlap": (scene(positions=[[0, 0], [0.6, 0], [0, 3]]), ["bodies 0 and 1", "overlap by 0.3 m"]),
    "outside_box": (scene(box=[-1, -1, 2, 4]), ["body 1", "'positions'", "outside the box"]),
    "steps_zero": (scene(steps=0), ["'steps'"]),
    "dt_negative": (scene(dt=-0.1), ["'dt'"]),
    "dt_zero": (scene(dt=0), ["'dt'"]),
    "friction_negative": (scene(friction=-0.2), ["'friction'", ">= 0"]),
    "spin_nan": (scene(angular_velocities=[0.0, math.nan, 1.0]), ["body 1", "'angular_velocities'", "not finite"]),
    "spin_length": (scene(angular_velocities=[1.0, 2.0]), ["body 2", "'angular_velocities'", "2 entries for 3"]),
    "spin_string": (scene(angular_velocities=[1.0, "2", 0.0]), ["body 1", "'angular_velocities'"]),
}


def write(path: Path, content) -> Path:
    path.write_text(content if isinstance(content, str) else json.dumps(content))
    return path


def run_main(capsys, argv) -> tuple[int, str, str]:
    """``main(argv)`` in-process: (exit status, stdout, stderr)."""
    try:
        code = cli.main([str(a) for a in argv])
    except SystemExit as stop:
        code = stop.code
    out, err = capsys.readouterr()
    return code, out, err


def run_cli(*argv, cwd) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")]))}
    env.pop("PIGNN_TRACEBACK", None)
    return subprocess.run([sys.executable, "-m", "pignn.simulate", *map(str, argv)], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=120)


def assert_refused(code, err, out_path, *words):
    lines = err.splitlines()
    assert code == 2, err
    assert len(lines) == 1, err
    assert lines[0].startswith("pignn.simulate: error: "), err
    assert "Traceback" not in err
    for word in words:
        assert word in lines[0], (word, lines[0])
    assert not out_path.exists()
    assert not list(out_path.parent.glob(f".{out_path.name}.*"))  # no temporary file left either


# --- bad input, in-process ---------------------------------------------------------------------
@pytest.mark.parametrize("case", sorted(BAD_FILES))
def test_bad_scene_file(tmp_path, capsys, case):
    content, words = BAD_FILES[case]
    src = write(tmp_path / "s.json", content)
    out = tmp_path / "t.json"
    code, stdout, err = run_main(capsys, [f"scene={src}", "engine=pymunk", f"out={out}"])
    assert_refused(code, err, out, str(src), *words)
    assert stdout == ""


@pytest.mark.parametrize("args, words", [
    (["engine=pymunk", "out={out}"], ["missing required key 'scene'"]),
    (["scene={src}", "out={out}"], ["missing required key 'engine'"]),
    (["scene={src}", "engine=pymunk"], ["missing required key 'out'"]),
    (["scene={src}", "engine=pymunk", "out={out}", "colour=red"], ["unknown key 'colour'"]),
    (["scene={src}", "engine=box2d", "out={out}"], ["engine=box2d", "exact, solver, pymunk, pymunk_naive"]),
    (["scene={src}", "engine=pymunk", "out={out}", "steps=0"], ["steps=0"]),
    (["scene={src}", "engine=pymunk", "out={out}", "steps=-4"], ["steps=-4"]),
    (["scene={src}", "engine=pymunk", "out={out}", "steps=2.5"], ["steps=2.5"]),
    (["scene={src}", "engine=pymunk", "out={out}", "substeps=0"], ["substeps=0"]),
    (["scene={src}", "engine=exact", "out={out}", "substeps=4"], ["substeps=4", "pymunk"]),
    (["scene={src}", "engine=pymunk", "out={out}", "steps="], ["steps=:", "positive integer"]),
    (["scene={src}", "engine=pymunk", "out={out}", "steps=true"], ["steps=true"]),
    (["scene={src}", "engine=pymunk", "out={out}", "+colour=red"], ["unknown key 'colour'"]),
    (["scene={src}", "engine=pymunk", "out={out}", "hydra.colour=red"], ["unknown key 'hydra.colour'"]),
    (["scene={src}", "engine=pymunk", "out={out}", "~scene"], ["missing required key 'scene'"]),
    (["scene={src}", "engine=pymunk", "out={out}", "steps=[1,"], ["cannot read 'steps=[1,'", "key=value"]),
    (["scene={src}", "engine=pymunk", "out={out}", "--multirun"], ["unknown option '--multirun'"]),
    (["scene={src}", "engine=pymunk", "out=${{nowhere}}"], ["out: ", "'nowhere' not found"]),
    (["scene={src}", "pymunk", "out={out}"], ["key=value", "'pymunk'"]),
    (["scene={src}", "engine=pymunk", "out={tmp}/t.txt"], ["out=", "t.txt", ".json or .jsonl"]),
    (["scene={tmp}/missing.json", "engine=pymunk", "out={out}"], ["missing.json", "no such file"]),
    (["scene={tmp}/missing.jsonl", "engine=pymunk", "out={out}"], ["missing.jsonl", "no such file"]),
    (["scene={tmp}", "engine=pymunk", "out={out}"], ["scene=", ".json or .jsonl"]),
    (["scene={src}", "engine=pymunk", "out={src}"], ["scene file itself"]),
])
def test_bad_arguments(tmp_path, capsys, args, words):
    src = write(tmp_path / "s.json", scene())
    out = tmp_path / "t.json"
    argv = [a.format(src=src, out=out, tmp=tmp_path) for a in args]
    code, _, err = run_main(capsys, argv)
    assert_refused(code, err, out, *words)
    assert json.loads(src.read_text()) == scene()  # the input is never touched


def test_directory_named_like_a_scene(tmp_path, capsys):
    (tmp_path / "d.json").mkdir()
    out = tmp_path / "t.json"
    code, _, err = run_main(capsys, [f"scene={tmp_path / 'd.json'}", "engine=pymunk", f"out={out}"])
    assert_refused(code, err, out, "d.json")


def test_out_is_a_directory(tmp_path, capsys):
    src = write(tmp_path / "s.json", scene())
    out = tmp_path / "t.json"
    out.mkdir()
    code, _, err = run_main(capsys, [f"scene={src}", "engine=pymunk", f"out={out}"])
    assert code == 2 and len(err.splitlines()) == 1 and "is a directory" in err
    assert out.is_dir() and not any(out.iterdir())


def test_jsonl_bad_line_names_line_and_writes_nothing(tmp_path, capsys):
    src = tmp_path / "s.jsonl"
    lines = [scene(), scene(restitution=0.5), scene(masses=[1, 1, -2]), scene()]
    src.write_text("".join(json.dumps(d) + "\n" for d in lines))
    out = tmp_path / "t.jsonl"
    code, _, err = run_main(capsys, [f"scene={src}", "engine=pymunk", f"out={out}"])
    assert_refused(code, err, out, f"{src}:3:", "body 2", "'masses'")


def test_jsonl_of_many_scenes_needs_jsonl_out(tmp_path, capsys):
    src = tmp_path / "s.jsonl"
    src.write_text(json.dumps(scene()) + "\n" + json.dumps(scene()) + "\n")
    out = tmp_path / "t.json"
    code, _, err = run_main(capsys, [f"scene={src}", "engine=pymunk", f"out={out}"])
    assert_refused(code, err, out, "2 scenes", ".jsonl")


@pytest.mark.skipif(not (SCENES / "bad_overlap.json").exists(), reason="shared/scenes/ is not beside the repo")
def test_shared_bad_scenes_refused(tmp_path, capsys):
    for src in sorted(SCENES.glob("bad_*.json")):
        out = tmp_path / "t.json"
        code, _, err = run_main(capsys, [f"scene={src}", "engine=pymunk", f"out={out}"])
        assert_refused(code, err, out, src.name)


# --- bad input, as a user sees it (subprocess) -----------------------------------------------------
@pytest.mark.parametrize("case", ["unreadable", "nan", "overlap", "jsonl_line", "steps_arg", "jsonl_to_json"])
def test_bad_input_subprocess(tmp_path, case):
    out = tmp_path / ("t.jsonl" if case == "jsonl_line" else "t.json")
    extra, words = [], []
    if case in BAD_FILES:
        content, words = BAD_FILES[case]
        src = write(tmp_path / "s.json", content)
    elif case == "steps_arg":
        src, extra, words = write(tmp_path / "s.json", scene()), ["steps=0"], ["steps=0"]
    else:
        src = tmp_path / "s.jsonl"
        bad = scene(positions=[[0, 0], [3, 0], [0, "three"]]) if case == "jsonl_line" else scene()
        src.write_text("".join(json.dumps(d) + "\n" for d in [scene(), scene(), bad]))
        words = [f"{src}:3:", "body 2", "'positions'"] if case == "jsonl_line" else ["3 scenes"]
    proc = run_cli(f"scene={src}", "engine=pymunk", f"out={out}", *extra, cwd=tmp_path)
    assert_refused(proc.returncode, proc.stderr, out, *words)
    assert proc.stdout == ""


@pytest.mark.parametrize("argv, words", [
    (["scene={src}", "engine=exact", "out={out}", "colour=red"],
     ["unknown key 'colour'", "scene, engine, out, steps, substeps"]),
    (["scene={src}", "exact", "out={out}"], ["cannot read 'exact'", "key=value"]),
    (["scene={src}", "engine=exact", "out={out}", "steps=[1,"], ["cannot read 'steps=[1,'"]),
    (["scene={src},{src}", "engine=exact", "out={out}"], ["Ambiguous value", "key=[value1,value2]"]),
    (["-m", "scene={src}", "engine=exact", "out={out}"], ["unknown option '-m'"]),
])
def test_hydra_errors_are_one_line_subprocess(tmp_path, argv, words):
    """Hydra's own errors (it composes the config before pignn runs) come out as ours do: one line, exit 2."""
    src, out = write(tmp_path / "s.json", scene()), tmp_path / "t.json"
    proc = run_cli(*[a.format(src=src, out=out) for a in argv], cwd=tmp_path)
    assert_refused(proc.returncode, proc.stderr, out, *words)
    assert proc.stdout == ""
    assert [p.name for p in tmp_path.iterdir()] == ["s.json"]  # no outputs/, .hydra/ or log file either


def test_writes_no_run_folder_and_stays_in_its_folder(tmp_path):
    src, out = write(tmp_path / "s.json", scene()), tmp_path / "sub" / "t.json"
    proc = run_cli("scene=s.json", "engine=exact", "out=sub/t.json", cwd=tmp_path)  # relative to the caller's folder
    assert proc.returncode == 0, proc.stderr
    assert sorted(p.relative_to(tmp_path).as_posix() for p in tmp_path.rglob("*")) == ["s.json", "sub", "sub/t.json"]
    assert json.loads(out.read_text())["positions"][0] == json.loads(src.read_text())["positions"]


def test_the_trajectory_file_gets_the_users_umask(tmp_path, capsys):
    src, out = write(tmp_path / "s.json", scene()), tmp_path / "t.json"
    old = os.umask(0o027)  # not the 0600 of the temporary file behind the atomic write, nor 0644
    try:
        code, _, err = run_main(capsys, [f"scene={src}", "engine=exact", f"out={out}", "steps=2"])
    finally:
        os.umask(old)
    assert code == 0, err
    assert out.stat().st_mode & 0o777 == 0o640


def test_help_subprocess(tmp_path):
    proc = run_cli("--help", cwd=tmp_path)
    assert proc.returncode == 0 and proc.stderr == ""
    assert "scene=" in proc.stdout and "engine=" in proc.stdout and "out=" in proc.stdout


# --- good input ------------------------------------------------------------------------------------
def check_trajectory(traj: dict, d: dict, steps: int):
    pos, vel = np.asarray(traj["positions"]), np.asarray(traj["velocities"])
    n = len(d["positions"])
    assert pos.shape == vel.shape == (steps + 1, n, 2)
    assert traj["dt"] == d.get("dt", 0.1)
    np.testing.assert_array_equal(pos[0], d["positions"])  # frame 0 is the input state, exactly
    np.testing.assert_array_equal(vel[0], d["velocities"])
    assert np.isfinite(pos).all() and np.isfinite(vel).all()
    assert not np.array_equal(pos[-1], pos[0])  # it moved


@pytest.mark.parametrize("engine", ENGINES)
def test_good_json_subprocess(tmp_path, engine):
    d = scene(dt=0.05)
    src, out = write(tmp_path / "s.json", d), tmp_path / "sub" / "t.json"
    proc = run_cli(f"scene={src}", f"engine={engine}", f"out={out}", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr == ""  # no progress bar for one scene (and stderr is not a tty)
    summary = proc.stdout.strip().splitlines()
    assert len(summary) == 1 and "1 scene" in summary[0] and "7 frames" in summary[0] and engine in summary[0]
    check_trajectory(json.loads(out.read_text()), d, steps=6)


@pytest.mark.parametrize("engine", ENGINES)
def test_good_jsonl_in_order(tmp_path, capsys, engine):
    scenes = [scene(positions=[[0, 0], [3, 0], [0, 3 + k]], restitution=0.1 * k) for k in range(4)]
    src = tmp_path / "s.jsonl"
    src.write_text("".join(json.dumps(d) + "\n" for d in scenes))
    out = tmp_path / "t.jsonl"
    code, stdout, err = run_main(capsys, [f"scene={src}", f"engine={engine}", f"out={out}", "steps=3"])
    assert code == 0, err
    assert "4 scenes" in stdout and "16 frames" in stdout
    lines = out.read_text().splitlines()
    assert len(lines) == 4
    for line, d in zip(lines, scenes):
        check_trajectory(json.loads(line), d, steps=3)


def test_exact_head_on_swaps_velocities(tmp_path, capsys):
    # equal masses, head-on, e = 1: the velocities swap; momentum and energy hold to round-off
    d = {"positions": [[-2.0, 0.0], [2.0, 0.0]], "velocities": [[1.5, 0.0], [-1.5, 0.0]],
         "masses": [1.0, 1.0], "radii": [0.5, 0.5], "restitution": 1.0}
    src, out = write(tmp_path / "s.json", d), tmp_path / "t.json"
    code, _, err = run_main(capsys, [f"scene={src}", "engine=exact", f"out={out}", "steps=20"])
    assert code == 0, err
    traj = json.loads(out.read_text())
    vel = np.asarray(traj["velocities"])
    np.testing.assert_allclose(vel[-1], [[-1.5, 0.0], [1.5, 0.0]], atol=1e-12)
    np.testing.assert_allclose(vel.sum(axis=1), 0.0, atol=1e-12)
    np.testing.assert_allclose(0.5 * (vel ** 2).sum(axis=(1, 2)), 2.25, rtol=1e-12)
    pos = np.asarray(traj["positions"])
    assert (pos[:, 1, 0] - pos[:, 0, 0]).min() >= 1.0 - 1e-9  # they never pass through each other


def test_engine_gives_up_is_one_line(tmp_path, capsys, monkeypatch):
    from pignn.physics.exact import EventLimitError

    def give_up(*args, **kwargs):
        raise EventLimitError("exact solver: more than 5 events before t = 0.1 s")

    monkeypatch.setattr(cli, "simulate", give_up)
    src, out = write(tmp_path / "s.json", scene(restitution=0.0)), tmp_path / "t.json"
    code, _, err = run_main(capsys, [f"scene={src}", "engine=exact", f"out={out}"])
    assert_refused(code, err, out, str(src), "more than 5 events")


def test_pymunk_options(tmp_path, capsys):
    d = scene()
    src = write(tmp_path / "s.json", d)
    for engine, extra in [("pymunk", ["substeps=3"]), ("pymunk_naive", [])]:
        out = tmp_path / f"{engine}.json"
        code, _, err = run_main(capsys, [f"scene={src}", f"engine={engine}", f"out={out}", *extra])
        assert code == 0, err
        check_trajectory(json.loads(out.read_text()), d, steps=6)


def test_single_json_scene_to_jsonl(tmp_path, capsys):
    src, out = write(tmp_path / "s.json", scene()), tmp_path / "t.jsonl"
    code, _, err = run_main(capsys, [f"scene={src}", "engine=pymunk", f"out={out}", "steps=2"])
    assert code == 0, err
    assert len(out.read_text().splitlines()) == 1


def test_api_name_survives_importing_the_cli_module():
    # importing pignn.simulate (the module) rebinds the package attribute pignn.simulate (the function)
    import pignn
    from pignn.physics.scene import Scene

    traj = pignn.simulate(Scene.from_dict(scene()), steps=2, engine="pymunk")
    assert traj.positions.shape == (3, 3, 2)


def test_the_output_file_gets_the_users_umask(tmp_path):
    import os

    from pignn.physics.scene import atomic_write_text

    old = os.umask(0o022)
    try:
        atomic_write_text(tmp_path / "t.json", "{}\n")
    finally:
        os.umask(old)
    assert (tmp_path / "t.json").stat().st_mode & 0o777 == 0o644


@pytest.mark.parametrize("engine", ["exact", "solver", "pymunk"])
def test_a_rough_scene_gives_spins_and_angles_in_every_engine(tmp_path, capsys, engine):
    """rough_oblique.json (μ = 0.4, both disks spinning): every engine writes ω and the angles, and they
    agree with the exact engine (the solver to round-off, pymunk at 100 substeps to its ~1e-2)."""
    src = write(tmp_path / "s.json", scene(positions=[[-1.5, 0.0], [1.5, 0.45], [0.0, 4.0]], friction=0.4,
                                           angular_velocities=[3.0, -1.0, 0.5]))
    out = tmp_path / f"{engine}.json"
    code, _, err = run_main(capsys, [f"scene={src}", f"engine={engine}", f"out={out}"])
    assert code == 0, err
    got = json.loads(out.read_text())
    from pignn import Scene, simulate

    truth = simulate(Scene.from_json(src), engine="exact")
    tol = 2e-2 if engine == "pymunk" else 1e-9
    assert abs(np.array(got["angular_velocities"]) - truth.angular_velocities).max() < tol
    assert abs(np.array(got["angles"]) - truth.angles).max() < tol

"""Bad observations: ``ValueError`` naming file, line, frame or body, and field; the CLI shows it as
one stderr line, exits 2 and writes nothing (DESIGN §7, issue 18 "Bad input")."""
import importlib
import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest

from pignn.identify import Observation, read_observations
from tests.conftest import REPO

cli = importlib.import_module("pignn.identify.__main__")


def observation(**changes) -> dict:
    """Two disks (r 0.5, 0.4) 2 m apart moving in x for frames 0..4 (H = 4)."""
    frames = [[[0.1 * k, 0.0], [2.0 - 0.1 * k, 0.0]] for k in range(5)]
    d = {"radii": [0.5, 0.4], "observed": frames}
    d.update(changes)
    return {k: v for k, v in d.items() if v is not ...}


def frames_with(k, i, xy):
    frames = observation()["observed"]
    frames[k][i] = xy
    return frames


ragged = observation()["observed"]
ragged[3] = ragged[3][:1]
# (content, words the message must hold besides the file name)
BAD = {
    "ragged": (observation(observed=ragged), ["frame 3", "field 'observed'", "1 positions for 2 radii"]),
    "two_frames": (observation(observed=observation()["observed"][:2]),
                   ["field 'observed'", "2 frames (H = 1)", "H = 3..20"]),
    "too_long": (observation(observed=observation()["observed"] * 5), ["25 frames (H = 24)", "H = 3..20"]),
    "nan": (observation(observed=frames_with(2, 1, [math.nan, 0.0])),
            ["frame 2: body 1", "field 'observed'", "not finite"]),
    "not_pair": (observation(observed=frames_with(1, 0, [0.0])), ["frame 1: body 0", "must be [x, y]"]),
    "radius_zero": (observation(radii=[0.5, 0.0]), ["body 1", "field 'radii'", "must be > 0"]),
    "radius_string": (observation(radii=[0.5, "0.4"]), ["body 1", "field 'radii'"]),
    "overlap": (observation(observed=frames_with(4, 1, [1.0, 0.0])),
                ["frame 4", "bodies 0 and 1 overlap by 0.3 m", "75 % of the smaller radius", "at most 10 %"]),
    "dt": (observation(dt=0), ["field 'dt'"]),
    "noise": (observation(noise=-0.01), ["field 'noise'"]),
    "box": (observation(box=[0, 0, -1, 1]), ["field 'box'"]),
    "missing": (observation(radii=...), ["missing field 'radii'"]),
    "unknown": (observation(masses=[1, 2]), ["unknown field 'masses'"]),
}


def test_a_shallow_overlap_is_tracker_noise_and_accepted():
    # 0.03 m deep on a 0.4 m disk: 7.5 % of the smaller radius, under the 10 % limit
    obs = Observation.from_dict(observation(observed=frames_with(4, 1, [0.4 + 0.9 - 0.03, 0.0])))
    assert obs.window == 4 and obs.observed.shape == (5, 2, 2)


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_line_names_file_line_and_field(tmp_path, case):
    content, words = BAD[case]
    good = json.dumps(observation())
    src = tmp_path / "o.jsonl"
    src.write_text(good + "\n\n" + json.dumps(content) + "\n")
    with pytest.raises(ValueError) as err:
        read_observations(src)
    message = str(err.value)
    assert message.startswith(f"{src}:3: "), message  # line 3: the blank line is counted
    for word in words:
        assert word in message, (word, message)


def test_the_json_format_round_trips(tmp_path):
    src = tmp_path / "o.json"
    src.write_text(json.dumps(observation(noise=0.01, box=[-5, -5, 5, 5])))
    (obs,) = read_observations(src)
    assert obs.noise == 0.01 and obs.box == (-5.0, -5.0, 5.0, 5.0) and obs.dt == 0.1
    assert Observation.from_dict(obs.to_dict()).observed.tolist() == obs.observed.tolist()


def run_main(capsys, argv):
    try:
        code = cli.main([str(a) for a in argv])
    except SystemExit as stop:
        code = stop.code
    out, err = capsys.readouterr()
    return code, out, err


@pytest.mark.parametrize("case", ["ragged", "two_frames", "nan", "radius_zero", "overlap"])
def test_cli_refuses_in_one_line_and_writes_nothing(tmp_path, capsys, case):
    content, words = BAD[case]
    src = tmp_path / "o.jsonl"
    src.write_text(json.dumps(observation()) + "\n" + json.dumps(content) + "\n")
    out = tmp_path / "f.jsonl"
    code, stdout, err = run_main(capsys, [f"observed={src}", f"out={out}"])
    lines = err.splitlines()
    assert code == 2 and len(lines) == 1 and stdout == "", err
    assert lines[0].startswith(f"pignn.identify: error: {src}:2: "), lines[0]
    assert all(w in lines[0] for w in words), lines[0]
    assert not out.exists() and not list(tmp_path.glob(".f.jsonl.*"))


@pytest.mark.parametrize("argv, words", [
    (["out={out}"], ["missing required key 'observed'"]),
    (["observed={src}", "out={out}", "method=magic"], ["method=magic", "learned, fit"]),
    (["observed={src}", "out={out}", "steps=0"], ["steps=0"]),
    (["observed={src}", "out={tmp}/f.txt"], ["must end in .json or .jsonl"]),
    (["observed={src}", "out={src}"], ["is the observed file itself"]),
    (["observed={src}", "out={out}", "checkpoint={tmp}/none.ckpt"], ["checkpoint=", "none.ckpt", "no such file"]),
    (["observed={src}", "out={out}", "checkpoint={src}"], ["checkpoint=", "not an identify checkpoint"]),
    (["observed={src}", "out={out}", "method=fit", "refine=3"], ["refine=", "method=learned"]),
    (["observed={src}", "out={out}", "refine=-1"], ["refine=-1"]),
    (["observed={src}", "out={out}", "rotations=0"], ["rotations=0"]),
    (["observed={src}", "out={out}", "method=fit", "rotations=4"], ["rotations=", "method=learned"]),
    (["observed={src}", "out={out}", "starts=2"], ["starts=", "method=fit"]),
    (["observed={src}", "out={out}", "colour=red"], ["unknown key 'colour'", "observed, out, steps"]),
    (["observed={src}", "out={out}", "fit.starts=2"], ["unknown key 'fit'"]),
])
def test_cli_bad_arguments(tmp_path, capsys, argv, words):
    src = tmp_path / "o.json"
    src.write_text(json.dumps(observation()))
    out = tmp_path / "f.json"
    argv = [a.format(src=src, out=out, tmp=tmp_path) for a in argv]
    code, _, err = run_main(capsys, argv)
    assert code == 2 and len(err.splitlines()) == 1 and all(w in err for w in words), err
    assert not out.exists()


def test_cli_as_a_process(tmp_path):
    src = tmp_path / "o.json"
    src.write_text(json.dumps(BAD["overlap"][0]))
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    env.pop("PIGNN_TRACEBACK", None)
    proc = subprocess.run([sys.executable, "-m", "pignn.identify", f"observed={src}", f"out={tmp_path / 'f.json'}"],
                          cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert proc.stderr.strip().splitlines() == [f"pignn.identify: error: {src}: frame 4: bodies 0 and 1 overlap by "
                                                f"0.3 m (75 % of the smaller radius; at most 10 %) (field 'observed')"]
    assert not (tmp_path / "f.json").exists()


def test_trusted_skips_the_checks_the_program_does_not_need():
    frames = np.zeros((5, 2, 2))  # two disks on top of each other: refused as input, kept as trusted
    with pytest.raises(ValueError):
        Observation([0.5, 0.5], frames)
    assert Observation.trusted([0.5, 0.5], frames).window == 4

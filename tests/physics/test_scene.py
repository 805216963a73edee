"""Scene validation through the Python API: every bad input is a ValueError naming the field (and body)."""
import json
import math
from pathlib import Path

import numpy as np
import pytest

from pignn.physics.scene import Scene, read_scenes

SCENES = Path(__file__).resolve().parents[2].parent / "shared" / "scenes"


def good(**changes) -> dict:
    d = {"positions": [[0.0, 0.0], [3.0, 0.0], [0.0, 3.0]],
         "velocities": [[1.0, 0.0], [-1.0, 0.0], [0.0, -1.0]],
         "masses": [1.0, 2.0, 0.5], "radii": [0.5, 0.4, 0.3], "restitution": 0.9}
    d.update(changes)
    return {k: v for k, v in d.items() if v is not ...}


def same(a: Scene, b: Scene) -> bool:
    # Scene's dataclass __eq__ compares numpy arrays and cannot answer True/False; compare the data
    return a.to_dict() == b.to_dict()


def refused(tmp_path, data, *expect: str) -> str:
    """Write ``data`` (a dict, or raw text) to a file, load it, and check the message names ``expect``."""
    path = tmp_path / "s.json"
    path.write_text(data if isinstance(data, str) else json.dumps(data))
    with pytest.raises(ValueError) as err:
        Scene.from_json(path)
    msg = str(err.value)
    assert "\n" not in msg
    assert str(path) in msg
    for word in expect:
        assert word in msg, (word, msg)
    return msg


def test_good_scene_loads(tmp_path):
    path = tmp_path / "s.json"
    path.write_text(json.dumps(good()))
    s = Scene.from_json(path)
    assert s.n == 3 and s.restitution == 0.9 and s.box is None
    assert s.positions.shape == (3, 2) and not s.positions.flags.writeable


def test_unreadable_json(tmp_path):
    refused(tmp_path, '{"positions": [[0, 0]', "unreadable JSON", "line 1")


def test_empty_file(tmp_path):
    refused(tmp_path, "", "unreadable JSON")


def test_not_utf8(tmp_path):
    path = tmp_path / "s.json"
    path.write_bytes(b"\xff\xfe\x00garbage")
    with pytest.raises(ValueError, match="s.json: unreadable JSON"):
        Scene.from_json(path)


def test_no_such_file(tmp_path):
    with pytest.raises(ValueError, match="no such file"):
        Scene.from_json(tmp_path / "missing.json")


def test_not_an_object(tmp_path):
    refused(tmp_path, "[1, 2, 3]", "JSON object")


def test_missing_field(tmp_path):
    refused(tmp_path, good(radii=...), "missing field 'radii'")


def test_unknown_field(tmp_path):
    refused(tmp_path, good(mass=[1, 1, 1]), "unknown field 'mass'")


@pytest.mark.parametrize("field, value, body", [
    ("masses", [1.0, "2", 0.5], 1),             # a numeric string is still a string
    ("positions", [[0, 0], [3, 0], [0, "x"]], 2),
    ("radii", [0.5, True, 0.3], 1),             # JSON true is not a number
    ("velocities", [[1, 0], [-1, 0], None], 2),
])
def test_strings_where_numbers_belong(tmp_path, field, value, body):
    refused(tmp_path, good(**{field: value}), f"body {body}", f"'{field}'")


@pytest.mark.parametrize("field", ["restitution", "dt"])
def test_string_scalar(tmp_path, field):
    refused(tmp_path, good(**{field: "0.5"}), f"'{field}'", "number")


def test_3d_positions(tmp_path):
    refused(tmp_path, good(positions=[[0, 0, 0], [3, 0, 0], [0, 3, 0]]), "body 0", "'positions'", "[x, y]")


def test_ragged_positions(tmp_path):
    refused(tmp_path, good(positions=[[0, 0], [3, 0], [0]]), "body 2", "'positions'")


@pytest.mark.parametrize("field, value, body", [
    ("velocities", [[1, 0], [-1, 0]], 2),
    ("masses", [1, 1, 1, 1], 3),
    ("radii", [0.5], 1),
])
def test_mismatched_lengths(tmp_path, field, value, body):
    refused(tmp_path, good(**{field: value}), f"body {body}", f"'{field}'", "3 bodies")


def test_no_bodies(tmp_path):
    refused(tmp_path, good(positions=[], velocities=[], masses=[], radii=[]), "'positions'", "no bodies")


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
@pytest.mark.parametrize("field, body", [("positions", 1), ("velocities", 2), ("masses", 0), ("radii", 2)])
def test_not_finite(tmp_path, field, body, bad):
    value = [list(row) if isinstance(row, list) else row for row in good()[field]]
    if isinstance(value[body], list):
        value[body][1] = bad
    else:
        value[body] = bad
    # json.dumps writes NaN/Infinity, which Python's json (and so Scene.from_json) reads back
    refused(tmp_path, good(**{field: value}), f"body {body}", f"'{field}'", "not finite")


def test_huge_integer(tmp_path):
    refused(tmp_path, '{"positions": [[0, 0]], "velocities": [[1' + "0" * 400 + ', 0]], '
                      '"masses": [1], "radii": [1]}', "body 0", "'velocities'", "too large")


@pytest.mark.parametrize("value", [0.0, -1.0])
@pytest.mark.parametrize("field", ["masses", "radii"])
def test_non_positive(tmp_path, field, value):
    values = good()[field]
    values[2] = value
    refused(tmp_path, good(**{field: values}), "body 2", f"'{field}'", "> 0")


@pytest.mark.parametrize("e", [-0.1, 1.1, math.nan])
def test_restitution_outside_unit_interval(tmp_path, e):
    refused(tmp_path, good(restitution=e), "'restitution'")


def test_restitution_bounds_allowed():
    for e in (0.0, 1.0):
        assert Scene.from_dict(good(restitution=e)).restitution == e


def test_overlapping_disks(tmp_path):
    msg = refused(tmp_path, good(positions=[[0, 0], [3, 0], [0.5, 0.4]]), "bodies 0 and 2", "overlap",
                  "'positions'")
    depth = 0.5 + 0.3 - math.hypot(0.5, 0.4)
    assert f"{depth:.3g}" in msg


def test_touching_disks_allowed():
    s = Scene.from_dict(good(positions=[[0, 0], [0.9, 0], [0, 3]]))  # radii 0.5 + 0.4: touching
    assert s.n == 3


def test_disk_outside_box(tmp_path):
    refused(tmp_path, good(box=[-1, -1, 3.2, 4]), "body 1", "'positions'", "outside the box")


@pytest.mark.parametrize("box", [[0, 0, 1], [5, -5, -5, 5], [0, 0, "5", 5]])
def test_bad_box(tmp_path, box):
    refused(tmp_path, good(box=box), "'box'")


@pytest.mark.parametrize("steps", [0, -3, 2.5, "10", True])
def test_bad_steps(tmp_path, steps):
    refused(tmp_path, good(steps=steps), "'steps'")


@pytest.mark.parametrize("dt", [0, -0.1, math.inf])
def test_bad_dt(tmp_path, dt):
    refused(tmp_path, good(dt=dt), "'dt'")


def test_api_constructor_raises_and_does_not_freeze_callers_array():
    pos = np.array([[0.0, 0.0], [3.0, 0.0]])
    s = Scene(positions=pos, velocities=np.zeros((2, 2)), masses=[1.0, 1.0], radii=[0.5, 0.5])
    assert pos.flags.writeable and s.positions is not pos
    with pytest.raises(ValueError, match=r"body 1: field 'masses'"):
        Scene(positions=pos, velocities=np.zeros((2, 2)), masses=[1.0, -1.0], radii=[0.5, 0.5])


def test_round_trip(tmp_path):
    s = Scene.from_dict(good(box=[-2, -2, 5, 5], steps=7, dt=0.05), "mem")
    path = tmp_path / "s.json"
    text = s.to_json(path)
    back = Scene.from_json(path)
    assert same(back, s) and json.loads(text) == json.loads(path.read_text())
    assert back.steps == 7 and back.dt == 0.05 and back.box == (-2.0, -2.0, 5.0, 5.0)
    assert same(Scene.from_dict(json.loads(Scene.from_dict(good()).to_json())), Scene.from_dict(good()))


@pytest.mark.skipif(not SCENES.is_dir(), reason="shared/scenes/ is not beside the repository")
def test_example_scenes():
    files = sorted(SCENES.glob("*.json"))
    assert files
    for path in files:
        if path.name.startswith("bad_"):
            with pytest.raises(ValueError, match=path.name):
                Scene.from_json(path)
        else:
            s = Scene.from_json(path)
            (again,) = read_scenes(path)
            assert s.n >= 2 and same(again, s)


def test_jsonl_reads_in_order(tmp_path):
    path = tmp_path / "s.jsonl"
    scenes = [Scene.from_dict(good(restitution=e)) for e in (0.1, 0.2, 0.3)]
    path.write_text("".join(s.to_json() + "\n" for s in scenes) + "\n")  # a trailing blank line is fine
    back = read_scenes(path)
    assert len(back) == 3 and all(same(a, b) for a, b in zip(back, scenes))


def test_jsonl_bad_line_names_line_number(tmp_path):
    path = tmp_path / "s.jsonl"
    lines = [json.dumps(good()), json.dumps(good()), json.dumps(good(masses=[1, 1, -1])), json.dumps(good())]
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(ValueError) as err:
        read_scenes(path)
    assert f"{path}:3: body 2: field 'masses'" in str(err.value)


def test_jsonl_unreadable_line(tmp_path):
    path = tmp_path / "s.jsonl"
    path.write_text(json.dumps(good()) + "\n{not json\n")
    with pytest.raises(ValueError, match=r"s\.jsonl:2: unreadable JSON"):
        read_scenes(path)


def test_jsonl_empty(tmp_path):
    path = tmp_path / "s.jsonl"
    path.write_text("\n\n")
    with pytest.raises(ValueError, match="no scenes"):
        read_scenes(path)

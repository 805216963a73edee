"""The README's code runs as written: every ```python block, in order, in one namespace, in a
fresh folder (a block may write files there)."""
import re
from pathlib import Path

import pytest

README = Path(__file__).resolve().parents[1] / "README.md"


def python_blocks() -> list[str]:
    return re.findall(r"^```python\n(.*?)^```", README.read_text(), flags=re.S | re.M)


def test_the_readme_has_python_blocks():
    assert python_blocks(), "README.md holds no ```python block"


def test_every_python_block_runs(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    namespace: dict = {"__name__": "readme"}
    for k, block in enumerate(python_blocks()):
        try:
            exec(compile(block, f"README.md python block {k}", "exec"), namespace)
        except Exception as err:  # name the block: the traceback points into README text
            pytest.fail(f"README python block {k} fails: {type(err).__name__}: {err}")

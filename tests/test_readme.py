"""The README's Python examples run as written (in order, in one namespace).

The "Your own robot" section shows placeholders for the reader's own files (``my_arm.urdf``);
its routes are tested with fixture models in ``test_robot_loading.py``.
"""

import re
import warnings
from pathlib import Path

import pytest

README = Path(__file__).resolve().parents[1] / "README.md"


@pytest.mark.slow
def test_readme_python_examples_run(tmp_path, monkeypatch):
    text = README.read_text().split("## Your own robot")[0]
    blocks = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    assert len(blocks) >= 3
    monkeypatch.chdir(tmp_path)
    namespace = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for block in blocks:
            exec(compile(block, str(README), "exec"), namespace)
    assert namespace["result"].verification.passed
    assert (tmp_path / "run.html").stat().st_size > 100_000

"""The README's Python examples run as written (in order, in one namespace), and its links resolve.

Run: every ``python`` block before "## Your own robot" (a first plan, the smooth plan, constraint
families, the Cartesian path with the Toppra cross-check and the simulation), then the first block
of "## Sending a plan to a robot controller" (the setpoint stream and its export) on the result
they leave. Not run: the "Your own robot" section, which shows placeholders for the reader's own
files (``my_arm.urdf``; its routes are tested with fixture models in ``test_robot_loading.py``),
the ROS 2 snippet (it needs rclpy and a running controller), and the batch example (it needs the
reader's paths and a Dask cluster; ``test_batch.py`` covers ``plan_many``).
"""

import re
import warnings
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
STREAM_SECTION = "## Sending a plan to a robot controller"


def _python_blocks(text):
    return re.findall(r"```python\n(.*?)```", text, flags=re.S)


@pytest.mark.slow
def test_readme_python_examples_run(tmp_path, monkeypatch):
    text = README.read_text()
    blocks = _python_blocks(text.split("## Your own robot")[0])
    assert len(blocks) >= 3
    stream_blocks = _python_blocks(text.split(STREAM_SECTION)[1].split("\n## ")[0])
    assert "import rclpy" not in stream_blocks[0]
    monkeypatch.chdir(tmp_path)
    namespace = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for block in blocks + stream_blocks[:1]:
            exec(compile(block, str(README), "exec"), namespace)
    assert namespace["result"].verification.passed
    assert (tmp_path / "run.html").stat().st_size > 100_000
    assert namespace["check"].passed
    assert (tmp_path / "traj.yaml").stat().st_size > 1_000


def test_readme_quick_start_is_what_ci_runs():
    text = README.read_text()
    quick_start = text.split("## Quick start")[1].split("\n## ")[0]
    commands = re.findall(r"```bash\n(.*?)\n```", quick_start, flags=re.S)
    assert len(commands) == 2
    assert commands[0].endswith("pip install -e . && drake-topt paper --out out")
    test_command = commands[1].split(" && ", 2)[2]  # after creating and activating the venv
    assert test_command == 'pip install -e ".[test]" && python -m pytest -q'
    assert test_command in (ROOT / ".ci" / "run").read_text()


def _anchors(page):
    """GitHub's heading anchors: lower case, punctuation dropped, spaces to hyphens."""
    headings = re.findall(r"^#+ (.+)$", page.read_text(), flags=re.M)
    return {re.sub(r"[^\w\- ]", "", h.lower()).replace(" ", "-") for h in headings}


def test_readme_and_docs_links_resolve():
    pages = [README, *sorted((ROOT / "docs").glob("*.md"))]
    for page in pages:
        for target, anchor in re.findall(r"\]\(([^)#:]*)(?:#([^)]*))?\)", page.read_text()):
            path = (page.parent / target) if target else page
            assert path.exists(), f"{page.name} links to missing {target}"
            if anchor and path.suffix == ".md":
                assert anchor in _anchors(path), f"{page.name} links to missing {target}#{anchor}"

"""Offline Meshcat recording of a simulation: one self-contained HTML file that renders headless."""

import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from test_simulation import flexible_drive, make_robot, make_smooth_plan  # noqa: E402

from drake_topt.simulation import simulate  # noqa: E402

CHROMIUM = next((shutil.which(name) for name in ("chromium", "chromium-browser", "google-chrome")
                 if shutil.which(name)), None)


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    robot = make_robot()
    html = tmp_path_factory.mktemp("meshcat") / "recording.html"
    sim = simulate(robot, make_smooth_plan(robot, duration=0.5), drive=flexible_drive(robot),
                   settle_time=0.05, meshcat_html=html)
    return html, sim


def test_html_is_written_and_self_contained(recording):
    html, sim = recording
    text = html.read_text()
    assert len(text) > 100_000 and "<html" in text.lower()
    assert sim.metrics["peak_link_error_max"] < 0.05
    # No resource is loaded from the network: no tag with an http(s) (or protocol-relative) src /
    # href, no CSS @import or url(...) of one. (The bundled three.js has hyperlinks such as
    # A.href="https://immersiveweb.dev/" in its WebXR button; those are not loads.)
    loads = re.findall(r"""@import\s+(?:url\()?["']?\s*(?:https?:)?//""", text, flags=re.I)
    loads += re.findall(r"""url\(\s*["']?(?:https?:)?//""", text, flags=re.I)
    assert not loads, loads[:5]
    for tag in re.findall(r"<(?:script|link|img|iframe)\b[^>]*>", text, flags=re.I):
        assert not re.search(r"(?:src|href)\s*=\s*[\"']?(?:https?:)?//", tag, flags=re.I), tag


def _png_pixels(path):
    import matplotlib.image

    return np.asarray(matplotlib.image.imread(str(path)))


@pytest.mark.slow
@pytest.mark.skipif(CHROMIUM is None, reason="chromium is not installed "
                                               "(CI installs it: apt-get install -y chromium)")
def test_headless_chromium_renders_the_recording(recording, tmp_path):
    html, _ = recording
    shot = tmp_path / "out.png"
    log = tmp_path / "chromium.log"
    with tempfile.TemporaryDirectory() as profile, open(log, "wb") as out:
        # Output to a file, not a pipe: chromium's helper processes can hold a pipe open after
        # the browser has exited, which would make subprocess wait for ever.
        subprocess.run(
            [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
             "--no-first-run", "--disable-background-networking", "--disable-component-update",
             "--disable-sync", f"--user-data-dir={profile}", "--window-size=800,600",
             "--virtual-time-budget=5000", f"--screenshot={shot}", html.as_uri()],
            check=True, stdin=subprocess.DEVNULL, stdout=out, stderr=subprocess.STDOUT,
            timeout=90)
    pixels = _png_pixels(shot)
    assert pixels.shape[:2] == (600, 800)
    rgb = pixels[..., :3].reshape(-1, 3)
    colours = np.unique(np.round(rgb * 255).astype(np.uint8), axis=0)
    assert len(colours) > 20, f"the screenshot is (nearly) blank: {len(colours)} colours"
    assert rgb.std(axis=0).max() > 0.02
    # The robot is drawn: its orange link (rgba 0.9 0.5 0.1) covers some pixels.
    orange = (rgb[:, 0] > 0.6) & (rgb[:, 2] < 0.3) & (rgb[:, 0] - rgb[:, 1] > 0.2)
    assert orange.sum() > 50, f"only {orange.sum()} orange pixels: the arm was not rendered"


def _meshcat_commands(text):
    """The msgpack payloads a static Meshcat page replays (base64 data URLs it fetches)."""
    import base64

    return [base64.b64decode(m) for m in re.findall(
        r'fetch\("data:application/octet-binary;base64,([A-Za-z0-9+/=]+)"', text)]


def test_recording_shows_the_planned_tool_path_as_a_line(recording):
    from drake_topt.simulation import PLANNED_PATH_NAME

    html, _ = recording
    commands = _meshcat_commands(html.read_text())
    assert any(b"set_animation" in c for c in commands)  # the animation is there
    lines = [c for c in commands if b"set_object" in c and PLANNED_PATH_NAME.encode() in c]
    assert len(lines) == 1
    assert b"Line" in lines[0]  # a three.js line object, not a mesh

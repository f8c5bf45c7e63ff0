"""Exported pages in a real headless Chromium: robot and trail drawn, no JavaScript errors.

Chromium is driven over the DevTools protocol (:mod:`viz.screenshot`): console errors and
uncaught exceptions are collected as events, and every network request is seen, so the test
also proves the page fetches nothing but ``data:`` and its own ``file://`` URL.

Outside CI the tests skip, with the reason, when Chromium is absent; with CI=true they fail.
"""

import os
import time
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from symmo.io.result_file import load_result_file, save_result_file
from symmo.model.robot import Robot
from viz.meshcat_html import render_html
from viz.screenshot import HEIGHT, WIDTH, chromium_binary, load_and_screenshot
from viz.static_scene import static_visualizer

URDF = (Path(__file__).parent / "data" / "primitive_arm.urdf").read_text()
#: The trail colour (first of viz.meshcat_html.TRAIL_COLORS), magenta.
TRAIL_RGB = (255, 0, 255)


def chromium_path():
    found = chromium_binary()
    if found:
        return found
    if os.environ.get("CI", "").lower() == "true":
        pytest.fail("Chromium is required in CI (apt-get install -y chromium) but was not found on PATH.")
    pytest.skip("Chromium not found (apt-get install chromium, or set CHROMIUM=/path/to/chromium)")


def sin_result(tmp_path, robot, steps=40, dt=0.05):
    t = np.arange(steps + 2) * dt
    q = 0.4 * np.sin(2 * np.pi * t[:, None] / (steps * dt) + np.arange(robot.nq))
    path = save_result_file(tmp_path / "r.npz", q=q, dt=dt, urdf=robot.urdf_text, spec={"scene": []})
    return load_result_file(path)


@pytest.fixture(scope="module")
def screenshots(tmp_path_factory):
    binary = chromium_path()
    tmp_path = tmp_path_factory.mktemp("browser")
    robot = Robot.from_urdf_string(URDF)
    page = render_html(sin_result(tmp_path, robot), tmp_path / "motion.html")
    empty = tmp_path / "empty.html"
    empty.write_text(static_visualizer().static_html())
    start = time.monotonic()
    motion = load_and_screenshot(binary, page, tmp_path)
    blank = load_and_screenshot(binary, empty, tmp_path)
    elapsed = time.monotonic() - start
    Image.fromarray(motion[0].astype(np.uint8)).save(tmp_path / "motion.png")
    return {"motion": motion, "empty": blank, "page": page, "elapsed": elapsed}


def test_no_javascript_errors(screenshots):
    for name in ("motion", "empty"):
        _, errors, _ = screenshots[name]
        assert errors == [], f"{name} page logged errors: {errors}"


def test_page_requests_nothing_from_the_network(screenshots):
    _, _, requests = screenshots["motion"]
    assert requests, "the DevTools Network domain saw no request at all; the check would be vacuous"
    schemes = {url.split(":", 1)[0] for url in requests}
    assert schemes <= {"file", "data"}, [u for u in requests if not u.startswith(("file:", "data:"))]
    assert screenshots["page"].as_uri() in requests


def test_robot_and_trail_are_drawn(screenshots):
    motion, empty = screenshots["motion"][0], screenshots["empty"][0]
    assert motion.shape == empty.shape == (HEIGHT, WIDTH, 3)
    changed = np.abs(motion - empty).sum(axis=2) > 30
    # The robot and its trail cover a few percent of the window at least.
    assert changed.mean() > 0.01, f"only {changed.mean():.4f} of the pixels differ from the empty scene"
    trail = (np.abs(motion - np.array(TRAIL_RGB)).sum(axis=2) < 60) & changed
    assert trail.sum() > 50, f"{trail.sum()} magenta trail pixels"
    # The robot: orange links (URDF material 1.0 0.5 0.0, shaded) somewhere in the middle of the view.
    r, g, b = motion[..., 0], motion[..., 1], motion[..., 2]
    orange = (r > 120) & (g > 0.25 * r) & (g < 0.75 * r) & (b < 0.35 * r) & changed
    assert orange.sum() > 500, f"{orange.sum()} orange robot pixels"
    rows, cols = np.nonzero(orange)
    assert 0.15 * WIDTH < cols.mean() < 0.85 * WIDTH and 0.1 * HEIGHT < rows.mean() < 0.9 * HEIGHT


def test_empty_scene_differs_from_nothing_rendered(screenshots):
    # WebGL really ran: meshcat's gradient background is not a flat colour.
    empty = screenshots["empty"][0]
    assert empty[5, WIDTH // 2].sum() != empty[HEIGHT - 5, WIDTH // 2].sum()


def test_browser_round_trip_is_fast(screenshots):
    assert screenshots["elapsed"] < 60.0

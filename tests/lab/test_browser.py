"""A real browser: headless Chromium opens the lab, drags the goal gizmo with the mouse, and the
rollout path changes. Debian's chromium, driven by playwright (no browser download)."""

import os
import time
from pathlib import Path

import numpy as np
import pytest
from lab_helpers import checkpoints, wait_until  # noqa: F401 - fixture

CHROMIUM = os.environ.get("RADT_CHROMIUM", "/usr/bin/chromium")
CHROMIUM_ARGS = ["--no-sandbox", "--use-angle=swiftshader", "--enable-unsafe-swiftshader"]

pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(not Path(CHROMIUM).exists(),
                       reason=f"{CHROMIUM} is missing: install Debian's chromium with `apt-get install chromium`"),
]


def project(camera, points, box) -> np.ndarray:
    """World points (n, 3) -> page pixel coordinates (n, 2) through the tab's perspective camera."""
    pos, look, up = (np.asarray(v, float) for v in (camera.position, camera.look_at, camera.up_direction))
    f = (look - pos) / np.linalg.norm(look - pos)
    r = np.cross(f, up)
    r /= np.linalg.norm(r)
    u = np.cross(r, f)
    v = np.asarray(points, float) - pos
    z = v @ f
    t = np.tan(camera.fov / 2)
    aspect = box["width"] / box["height"]
    nx, ny = (v @ r) / (z * t * aspect), (v @ u) / (z * t)
    return np.column_stack([box["x"] + (nx + 1) / 2 * box["width"], box["y"] + (1 - ny) / 2 * box["height"]])


def test_mouse_drag_of_the_goal_gizmo_changes_the_path(checkpoints, tmp_path):
    from playwright.sync_api import sync_playwright

    from lab.app import LabServer

    lab = LabServer("maze", checkpoint=checkpoints["maze"], port=0, recordings_root=tmp_path)
    try:
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
            page = browser.new_page(viewport={"width": 1100, "height": 750})
            page.goto(lab.url)
            (s,) = lab.wait_for_session(1, timeout=60)
            first = s.wait(1, 60)
            assert first is not None
            path_before = s.scene.paths[0].points.copy()
            canvas = page.locator("canvas").first
            canvas.wait_for(timeout=60_000)
            box = canvas.bounding_box()
            # the camera as the browser reports it (it sends its pose after our set_camera)
            wait_until(lambda: np.allclose(s.client.camera.look_at, s.scene.camera["look_at"], atol=1e-3),
                       timeout=60, what="the browser's camera")
            time.sleep(2.0)  # software WebGL: let the gizmo render once
            goal0 = np.array(s.scene.goal.position)
            scale = s.scene.gizmo_scale
            moved = False
            # grab an arrow of the gizmo (x, then y) partway along it and pull it outwards
            for axis in (np.array([1.0, 0, 0]), np.array([0, 1.0, 0])):
                for along in (0.6, 0.75, 0.45):
                    a, tip = project(s.client.camera, [goal0 + along * scale * axis, goal0 + 1.5 * scale * axis], box)
                    gen = s.worker.generation
                    page.mouse.move(*a)
                    page.mouse.down()
                    for k in range(1, 9):
                        page.mouse.move(*(a + (tip - a) * k / 8))
                        time.sleep(0.05)
                    page.mouse.up()
                    try:
                        wait_until(lambda: s.worker.generation > gen, timeout=5, what="a drag end")
                        moved = True
                        break
                    except AssertionError:
                        continue
                if moved:
                    break
            assert moved, "no mouse drag of the goal gizmo reached the server"
            goal1 = np.array(s.scene.goal.position)
            assert np.linalg.norm(goal1 - goal0) > 0.05
            res = s.wait(s.worker.generation, 60)
            np.testing.assert_allclose(res.goal_state[:2], goal1[:2], atol=1e-5)
            path_after = s.scene.paths[0].points
            assert path_after.shape != path_before.shape or not np.allclose(path_after, path_before)
            browser.close()
    finally:
        lab.stop()

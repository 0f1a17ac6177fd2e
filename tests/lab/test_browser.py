"""A real browser: headless Chromium opens the lab, drags the goal gizmo with the mouse, and the
rollout path changes; and each env's lab opens on its default (lab/scenes/defaults.json) with the
shipped policy solving it beside its counterfactuals. Debian's chromium, driven by playwright (no
browser download)."""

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
    pytest.mark.skipif(
        not Path(CHROMIUM).exists(),
        reason=f"{CHROMIUM} is missing: install Debian's chromium with `apt-get install chromium`",
    ),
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


def drag_goal(page, s, box) -> bool:
    """Grab an arrow of the goal's gizmo (x, then y) partway along it and pull it outwards with the
    mouse; True once a drag's end reached the server (a new rollout was asked for)."""
    goal0 = np.array(s.scene.goal.position)
    scale = s.scene.gizmo_scale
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
                return True
            except AssertionError:
                continue
    return False


def open_lab(p, lab):
    """(browser, page, session, canvas box) once the tab's camera is the one the lab set."""
    browser = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
    page = browser.new_page(viewport={"width": 1100, "height": 750})
    page.goto(lab.url)
    (s,) = lab.wait_for_session(1, timeout=90)
    canvas = page.locator("canvas").first
    canvas.wait_for(timeout=90_000)
    # the camera as the browser reports it (it sends its pose after our set_camera)
    wait_until(
        lambda: np.allclose(s.client.camera.look_at, s.scene.views()["task"][1], atol=1e-3),
        timeout=90,
        what="the browser's camera",
    )
    time.sleep(2.0)  # software WebGL: let the gizmos render once
    return browser, page, s, canvas.bounding_box()


def test_mouse_drag_of_the_goal_gizmo_changes_the_path(checkpoints, tmp_path):
    from playwright.sync_api import sync_playwright

    from lab.app import LabServer

    lab = LabServer("maze", checkpoint=checkpoints["maze"], port=0, recordings_root=tmp_path)
    try:
        with sync_playwright() as p:
            browser, page, s, box = open_lab(p, lab)
            assert s.wait(1, 120) is not None
            path_before = s.scene.paths[0].points.copy()
            goal0 = np.array(s.scene.goal.position)
            assert drag_goal(page, s, box), "no mouse drag of the goal gizmo reached the server"
            goal1 = np.array(s.scene.goal.position)
            assert np.linalg.norm(goal1 - goal0) > 0.05
            res = s.wait(s.worker.generation, 120)
            np.testing.assert_allclose(res.goal_state[:2], goal1[:2], atol=1e-5)
            path_after = s.scene.paths[0].points
            assert path_after.shape != path_before.shape or not np.allclose(path_after, path_before)
            browser.close()
    finally:
        lab.stop()


@pytest.mark.parametrize("env", ["fetch", "maze", "cardio"])
def test_each_env_opens_on_its_story(env, tmp_path):
    """The done-when of the lab's defaults: the shipped policy's first rollout of the default task
    succeeds, its counterfactuals are drawn, the task prompt costs less than the goal alone (fetch,
    maze), the Record mark appears once Record is ticked with the mouse, and a mouse drag re-plans."""
    from playwright.sync_api import sync_playwright

    from lab.app import LabServer, default_checkpoint
    from lab.scenes import read_defaults

    ckpt = default_checkpoint(env)
    if not ckpt.is_file() or read_defaults(env) is None:
        pytest.skip(f"no shipped {env} checkpoint or no measured default (scripts/lab_defaults.py)")
    lab = LabServer(env, checkpoint=ckpt, port=0, recordings_root=tmp_path)
    try:
        with sync_playwright() as p:
            browser, page, s, box = open_lab(p, lab)
            first = s.wait(1, 300)
            assert first is not None and bool(first.success[0]), f"{env}: the default's first rollout failed"
            others = {r.prompt: r for r in s.counterfactual_results}
            assert set(others) == {"z = 0", "no avoid token"}
            if env == "cardio":
                assert {"task", "z", "goal_alone"} <= set(s.scene.blocks)
            else:
                assert all(h.visible for h in s.scene.ghosts.values()) and len(s.scene.ghosts) == 2
                alone = others["no avoid token"]
                T, Ta = int(first.lengths[0]), int(alone.lengths[0])
                assert first.costs[0, :T].sum() < alone.costs[0, :Ta].sum(), (
                    f"{env}: the task prompt does not cost less than the goal alone on the default"
                )
            page.get_by_text("goal alone").first.wait_for(timeout=60_000)  # the verdict, in the page
            # Record, ticked with the mouse: the REC mark and the file's name appear
            page.get_by_text("Record", exact=True).first.click()
            page.get_by_text("Record session", exact=True).first.click()
            wait_until(lambda: s.recorder is not None, timeout=60, what="recording to start")
            page.get_by_text("REC", exact=True).first.wait_for(timeout=60_000)
            name = next(q.name for q in s.recorder.paths if q.suffix == ".rrd")
            page.get_by_text(name).first.wait_for(timeout=60_000)
            if env != "cardio":  # a real mouse drag of the goal re-plans, counterfactuals and all
                gen = s.worker.generation
                assert drag_goal(page, s, box), "no mouse drag of the goal gizmo reached the server"
                res = s.wait(s.worker.generation, 300)
                assert res is not None and s.worker.generation > gen and len(s.counterfactual_results) == 2
            browser.close()
    finally:
        lab.stop()

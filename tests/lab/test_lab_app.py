"""The lab server end to end over viser's websocket protocol: drags, tabs, bad input, recording."""

import time
import urllib.request

import numpy as np
import pytest
from lab_helpers import GoalSeeker, checkpoints, make_checkpoint, wait_until  # noqa: F401 - fixture
from viser_client import FakeViserClient

from lab.app import LabServer
from radt.envs import spec


def owner(session) -> str:
    return str(session.client.client_id)


def connect(lab, n_before=0):
    client = FakeViserClient(lab.port)
    session = lab.wait_for_session(n_before + 1, timeout=90)[-1]
    return client, session


@pytest.fixture
def fetch_lab(checkpoints, tmp_path):
    lab = LabServer("fetch", checkpoint=checkpoints["fetch"], port=0, recordings_root=tmp_path / "recordings")
    yield lab
    lab.stop()


def test_drag_end_over_websocket_rolls_out_at_the_dragged_goal(fetch_lab):
    client, s = connect(fetch_lab)
    first = s.wait(1, 60)
    assert first is not None and first.n == 1
    np.testing.assert_allclose(first.goal_state[:3], s.scene.default_task().goal, atol=1e-6)
    gen = s.worker.generation
    target = (1.30, 0.62, 0.58)
    # start and updates alone re-prompt nothing: the rollout waits for the drag's end
    client.send("TransformControlsDragStartMessage", name="/task/goal", owner=owner(s))
    client.send(
        "TransformControlsUpdateMessage", name="/task/goal", wxyz=(1.0, 0, 0, 0), position=target, owner=owner(s)
    )
    # the update handled (the session counts each gizmo event once its handler returned): no request
    wait_until(lambda: s.drag_events["update"] >= 1, what="the gizmo update to be handled")
    assert np.allclose(s.scene.goal.position, target) and s.worker.generation == gen
    client.send("TransformControlsDragEndMessage", name="/task/goal", owner=owner(s))
    wait_until(lambda: s.worker.generation > gen, what="a rollout request")
    res = s.wait(s.worker.generation, 60)
    np.testing.assert_allclose(res.goal_state[:3], target, atol=1e-6)
    # the page says that it re-planned: the rollout's number, done, with its result
    wait_until(lambda: f"rollout #{s.worker.generation} done" in s.gui.run_md.content, what="the run line")
    np.testing.assert_allclose(s.prompt.task.goal, target)
    assert s.gui.goal_text.value == "1.300, 0.620, 0.580"
    # the new path went to the browser: a line-segments message for the rollout's path
    # the page's messages arrive on the client's reader thread: wait for them, not only for the server
    wait_until(
        lambda: (
            client.received("LineSegmentsMessage", "/rollout/path0")
            or client.received("SceneNodeUpdateMessage", "/rollout/path0")
        ),
        what="the rollout's path message",
    )
    assert "MNC" in s.gui.result_md.content and "success" in s.gui.result_md.content
    # the arm is drawn in the poses the env went through, the last state shown
    n = int(res.lengths[0])
    assert res.body_poses.shape == (n + 1, len(s.scene.bodies), 7)
    b = next(i for i, h in enumerate(s.scene.bodies) if h is not None and "gripper_link" in h.name)
    np.testing.assert_allclose(s.scene.bodies[b].position, res.body_poses[n, b, 4:], atol=1e-4)
    client.close()


def test_box_drag_and_tabs_keep_their_own_prompt(checkpoints, tmp_path):
    lab = LabServer("maze", checkpoint=checkpoints["maze"], port=0, recordings_root=tmp_path)
    try:
        c1, s1 = connect(lab)
        c2, s2 = connect(lab, 1)
        assert s1 is not s2 and s1.scene is not s2.scene
        for s in (s1, s2):
            assert s.wait(1, 60) is not None
        c0 = s2.prompt.task.centers[0].copy()  # the default task's box (lab/scenes/defaults.json)
        c1.drag("/task/boxes/b0", (0.6, -1.0, 0.1), owner=owner(s1), start=(*c0, 0.1))
        wait_until(lambda: s1.worker.finished >= 2, what="tab 1's rollout")
        res = s1.result
        lo, hi = res.avoid_boxes[0, :2], res.avoid_boxes[0, 4:6]
        np.testing.assert_allclose((lo + hi) / 2, [0.6, -1.0], atol=1e-6)
        # the other tab's prompt, scene and rollouts are untouched
        np.testing.assert_allclose(s2.prompt.task.centers[0], c0)
        np.testing.assert_allclose(s2.scene.boxes["b0"][0].position[:2], c0)
        assert s2.worker.generation == 1
        # each tab has its own policy: adelta is per tab
        c2.set_gui(s2.gui.adelta, 3.0)
        wait_until(lambda: s2.worker.finished >= 2, what="tab 2's rollout")
        assert s2.policy.adelta == 3.0 and s1.policy.adelta == 1.0
        # and z-guidance: the slider starts at the checkpoint's own (0 here), the tab's policy decodes
        # its next rollout with the new value, and the other tab's keeps its own
        assert s2.gui.z_guidance.value == 0.0 and s2.policy.z_guidance == 0.0
        c2.set_gui(s2.gui.z_guidance, 2.0)
        wait_until(lambda: s2.worker.finished >= 3, what="tab 2's guided rollout")
        assert s2.policy.z_guidance == 2.0 and s1.policy.z_guidance == 0.0
        assert s2.policy._contrast is not None  # the z-flipped decoding ran beside it
        c1.close()
        c2.close()
        wait_until(lambda: not lab.sessions, what="sessions to close")
    finally:
        lab.stop()


def test_action_gain_slider_starts_at_the_checkpoints_own_decodes_with_it_and_is_off_for_discrete(tmp_path):
    """A continuous checkpoint shipped with model.action_gain (as the maze one is) opens with its value
    on the slider and its rollouts decode with it; a new value decodes the next rollout; cardio's
    discrete actions have nothing to scale, so its slider is disabled and says why."""
    ckpt = make_checkpoint("maze", tmp_path / "fast.pt", action_gain=4.0)
    lab = LabServer("maze", checkpoint=ckpt, port=0, recordings_root=tmp_path)
    try:
        c, s = connect(lab)
        first = s.wait(1, 60)
        assert first is not None
        assert s.gui.action_gain.value == 4.0 and s.policy.action_gain == 4.0 and not s.gui.action_gain.disabled
        c.set_gui(s.gui.action_gain, 0.25)
        wait_until(lambda: s.worker.finished >= 2, what="the rollout at gain 0.25")
        assert s.policy.action_gain == 0.25
        slow = s.result
        # the same task and seed, a sixteenth of the gain: smaller actions
        size = lambda r: np.abs(r.actions[0, : r.lengths[0]]).mean()  # noqa: E731
        assert size(slow) < size(first) / 2
        c.close()
    finally:
        lab.stop()
    lab = LabServer("cardio", checkpoint=make_checkpoint("cardio", tmp_path / "c.pt"), port=0, recordings_root=tmp_path)
    try:
        c, s = connect(lab)
        assert s.wait(1, 60) is not None
        assert s.gui.action_gain.disabled and "discrete" in s.gui.action_gain.hint and s.policy.action_gain == 1.0
        c.close()
    finally:
        lab.stop()


def test_z_guidance_slider_starts_at_the_checkpoints_own_and_refuses_nonsense(tmp_path):
    """A checkpoint shipped with model.z_guidance (as the cardio one is) opens with its value on the
    slider; a value outside the slider's range is set back to it, and the page says why."""
    ckpt = make_checkpoint("cardio", tmp_path / "guided.pt", z_guidance=1.5)
    lab = LabServer("cardio", checkpoint=ckpt, port=0, recordings_root=tmp_path)
    try:
        c, s = connect(lab)
        assert s.wait(1, 60) is not None
        assert s.gui.z_guidance.value == 1.5 and s.policy.z_guidance == 1.5
        c.set_gui(s.gui.z_guidance, 7.0)
        wait_until(lambda: "z-guidance 7.0" in s.gui.status.content, what="z-guidance refused")
        wait_until(lambda: s.worker.finished >= 2, what="the rollout at the kept value")
        assert s.gui.z_guidance.value == 1.5 and s.policy.z_guidance == 1.5
        c.close()
    finally:
        lab.stop()


class SlowSeeker(GoalSeeker):
    def act(self, states, return_attention=False):
        time.sleep(0.01)
        return super().act(states, return_attention)


def test_a_new_request_supersedes_an_unfinished_rollout(tmp_path):
    lab = LabServer("maze", port=0, recordings_root=tmp_path, policy=SlowSeeker(spec("maze"), gain=0.0))
    try:
        client, s = connect(lab)
        wait_until(lambda: s.worker.generation == 1 and s.timings == [] and s.policy.resets, what="rollout 1 to start")
        gens = [s.request_rollout() for _ in range(3)]
        assert gens == [2, 3, 4]
        res = s.wait(4, 30)
        assert res is not None
        # rollouts 1-3 were cut short (they never finished 300 slow steps) and never drawn
        assert [t["generation"] for t in s.timings] == [4]
        assert len(s.policy.resets) <= 3  # generation 2 and 3 were replaced before they started, or stopped
        client.close()
    finally:
        lab.stop()


def test_bad_input_is_a_message_and_the_server_stays_up(checkpoints, tmp_path):
    lab = LabServer("maze", checkpoint=checkpoints["maze"], port=0, recordings_root=tmp_path)
    try:
        c1, s1 = connect(lab)
        c2, s2 = connect(lab, 1)
        s1.wait(1, 60)
        # a box over the goal: allowed, with a warning, and the rollout is still drawn
        gen = s1.worker.generation
        g = s1.prompt.task.goal
        c1.drag("/task/boxes/b0", (g[0], g[1] - 0.05, 0.1), owner=owner(s1))
        wait_until(lambda: s1.worker.finished > gen, what="the rollout with a box over the goal")
        assert "box 0 covers the goal" in s1.gui.status.content
        # a zero size sent by the page: refused, message, previous size kept and shown again
        size = s1.gui.box_inputs["b0"]["size"]
        gen = s1.worker.generation
        c1.set_gui(size, (0.0, 0.4))
        wait_until(lambda: "every size must be > 0" in s1.gui.status.content, what="the size message")
        np.testing.assert_allclose(s1.prompt.task.sizes[0], [0.4, 0.4])
        wait_until(lambda: tuple(size.value) == (0.4, 0.4), what="the size field to revert")
        assert s1.worker.generation == gen
        # 100 boxes: refused with the limit named
        assert not s1.set_boxes(np.zeros((100, 2)), np.full((100, 2), 0.1))
        assert "100 avoid boxes" in s1.gui.status.content and s1.prompt.task.n_boxes == 1
        # an unparsable goal typed in the page
        c1.set_gui(s1.gui.goal_text, "left of the wall")
        wait_until(lambda: "goal: expected 2 numbers" in s1.gui.status.content, what="the goal message")
        # many boxes (more than training saw) are fine: add 8 with the button
        for _ in range(8):
            c1.set_gui(s1.gui.add_box_button, True)
        wait_until(lambda: s1.prompt.task.n_boxes == 9 and len(s1.scene.boxes) == 9, what="8 more boxes, drawn")
        wait_until(
            lambda: s1.result is not None and len(s1.result.avoid_boxes) == 9, timeout=60, what="a 9-box rollout"
        )
        # hostile values typed in the page: clamped or refused where typed, said, and the tab still rolls out
        c1.set_gui(s1.gui.seed, -1)
        wait_until(lambda: "Seed -1" in s1.gui.status.content and int(s1.gui.seed.value) == 0, what="the seed refused")
        c1.set_gui(s1.gui.n_rollouts, 20)
        wait_until(
            lambda: "Rollouts 20" in s1.gui.status.content and int(s1.gui.n_rollouts.value) == 8, what="the clamp"
        )
        c1.set_gui(s1.gui.n_rollouts, 1)
        c1.set_gui(s1.gui.adelta, float("nan"))
        wait_until(lambda: "adelta nan" in s1.gui.status.content, what="adelta refused")
        c1.set_gui(s1.gui.head, -3)
        assert s1.gui.attention_row() is None or s1.gui.attention_row()[0].shape  # clamped, no negative index
        # a rollout that fails in the worker is shown in the page; the next prompt change runs again
        import lab.rollout as rollout_module

        real = rollout_module.run_batch

        def failing(*a, **k):
            rollout_module.run_batch = real  # once
            raise ValueError("start_state: inside a wall")

        time.sleep(0.5)  # the page's last messages reach the server
        assert s1.wait(s1.worker.generation, 180) is not None  # the worker is idle: the next job is ours
        rollout_module.run_batch = failing
        gen = s1.request_rollout()
        wait_until(lambda: "the rollout failed" in s1.gui.result_md.content, what="the failure in the page")
        assert "inside a wall" in s1.gui.status.content
        gen = s1.request_rollout()
        assert s1.wait(gen, 60) is not None
        # "New seed" runs: a new seed is a new rollout
        gen = s1.worker.generation
        c1.set_gui(s1.gui.reseed_button, True)
        wait_until(lambda: s1.worker.finished > gen, timeout=60, what="the new seed's rollout")
        # the other tab never saw any of it and still works
        assert s2.messages == [] and s2.prompt.task.n_boxes == 1
        gen2 = s2.request_rollout()
        assert s2.wait(gen2, 60) is not None
        assert urllib.request.urlopen(f"http://127.0.0.1:{lab.port}/", timeout=10).status == 200
        c1.close()
        c2.close()
    finally:
        lab.stop()


def test_remove_box_button_and_cardio_picker(checkpoints, tmp_path):
    lab = LabServer("cardio", checkpoint=checkpoints["cardio"], port=0, recordings_root=tmp_path)
    try:
        client, s = connect(lab)
        s.wait(1, 60)
        options = list(s.gui.picker.options)
        assert any(o.startswith("fixed point") for o in options) and any(o.startswith("step 0") for o in options), (
            options,
            s.worker.finished,
        )
        client.set_gui(s.gui.picker, options[0])
        wait_until(lambda: s.gui.picker.value == options[0], what="the picker")
        client.set_gui(s.gui.pick_button, True)
        # the prompt changes first, then the box folders are rebuilt (under the tab's lock): a Remove
        # button read in between is the old one, gone from the page, and clicking it does nothing
        wait_until(
            lambda: s.prompt.task.n_boxes == 2 and set(s.gui.box_inputs) == set(s.prompt.task.names),
            what="the picked avoid state",
        )
        picked = s.scene.candidates()[options[0]]
        np.testing.assert_array_equal(s.prompt.task.centers[1], picked, err_msg=f"{options[0]}: {s.prompt.task.names}")
        with s.lock:
            remove = s.gui.box_inputs[s.prompt.task.names[0]]["remove"]
        client.set_gui(remove, True)
        wait_until(lambda: s.prompt.task.n_boxes == 1, what="the box to go")
        np.testing.assert_array_equal(s.prompt.task.centers[0], picked, err_msg=f"{options[0]}: {s.prompt.task.names}")
        client.close()
    finally:
        lab.stop()


@pytest.mark.parametrize("case", ["other_env", "corrupt", "foreign", "missing"])
def test_checkpoint_problems_are_shown_and_the_lab_still_serves(checkpoints, tmp_path, case, capsys, monkeypatch):
    import torch

    import lab.app

    if case == "missing":  # as on a checkout whose shipped checkpoint was deleted
        gone = tmp_path / "radt" / "checkpoints" / "fetch" / "model.pt"
        monkeypatch.setattr(lab.app, "default_checkpoint", lambda env: gone)

    path = {"other_env": checkpoints["maze"], "missing": None}.get(case, tmp_path / "bad.pt")
    if case == "corrupt":
        path.write_bytes(checkpoints["fetch"].read_bytes()[:2000])
    if case == "foreign":
        torch.save({"weights": torch.zeros(3)}, path)
    lab = LabServer("fetch", checkpoint=path, port=0, recordings_root=tmp_path)
    try:
        expected = {
            "other_env": "checkpoint for env 'maze', expected one for 'fetch'",
            "corrupt": "truncated or corrupt",
            "foreign": "not a radt checkpoint",
            "missing": "radt-lab train configs/fetch-small.yaml",
        }[case]
        assert expected in lab.problem
        if case == "missing":
            assert str(gone) in lab.problem
        assert expected in capsys.readouterr().err
        client, s = connect(lab)
        assert expected in s.gui.status.content and "rollouts are off" in s.gui.status.content
        assert s.request_rollout() == 0  # nothing to run, nothing crashes
        client.drag("/task/goal", (1.3, 0.7, 0.5), owner=owner(s))
        wait_until(lambda: np.allclose(s.prompt.task.goal, (1.3, 0.7, 0.5)), what="the goal to follow the drag")
        client.close()
    finally:
        lab.stop()


def test_record_toggle_saves_rrd_and_mcap_that_replay(checkpoints, tmp_path, monkeypatch):
    import lab.app
    from lab.replay import load

    # the gap is counted from the last start; a slow machine's rollouts below may outlast a short one
    monkeypatch.setattr(lab.app, "RECORD_MIN_GAP_S", 3600.0)
    from radt import record

    root = tmp_path / "recordings"
    lab = LabServer("maze", checkpoint=checkpoints["maze"], port=0, recordings_root=root)
    try:
        client, s = connect(lab)
        s.wait(1, 60)
        client.set_gui(s.gui.record_box, True)
        wait_until(lambda: s.recorder is not None, timeout=180, what="recording to start")
        client.set_gui(s.gui.n_rollouts, 2)
        wait_until(lambda: s.worker.finished >= 2 and s.result.n == 2, timeout=240, what="two rollouts")
        client.set_gui(s.gui.record_box, False)
        wait_until(lambda: s.recorder is None, what="recording to stop")
        files = sorted(root.iterdir())
        assert [f.suffix for f in files] == [".mcap", ".rrd"]
        assert files[0].name in s.gui.recordings_md.content
        for f in files:
            events = list(record.read(f))
            kinds = [type(e).__name__ for e in events]
            # the first rollout (recorded when the toggle went on), then the pair of the new prompt
            assert kinds.count("Rollout") == 3 and kinds.count("Prompt") == 3 and kinds.count("Attention") == 2
            env, episodes = load(f)
            assert env == "maze" and len(episodes) == 3
            np.testing.assert_array_equal(episodes[-1].rollout.states, s.result.states[1, : s.result.lengths[1] + 1])
        # ticked again at once: refused (one new pair per RECORD_MIN_GAP_S), said, the box set back
        client.set_gui(s.gui.record_box, True)
        wait_until(lambda: "toggled again within" in s.gui.status.content, what="the toggle refused")
        assert s.recorder is None and s.gui.record_box.value is False
        assert len(list(root.glob("*.rrd"))) == 1
        client.close()
    finally:
        lab.stop()


def test_record_mark_files_growing_size_and_the_cap(checkpoints, tmp_path, monkeypatch):
    import lab.app

    monkeypatch.setattr(lab.app, "RECORD_MIN_GAP_S", 0.0)
    monkeypatch.setattr(lab.app, "MAX_RECORDINGS", 3)
    root = tmp_path / "recordings"
    lab = LabServer("maze", checkpoint=checkpoints["maze"], port=0, recordings_root=root)
    try:
        client, s = connect(lab)
        s.wait(1, 60)
        assert s.gui.rec_md.content == ""
        client.set_gui(s.gui.record_box, True)
        wait_until(lambda: s.recorder is not None, timeout=180, what="recording to start")
        rrd = next(p for p in s.recorder.paths if p.suffix == ".rrd")
        wait_until(lambda: "REC" in s.gui.rec_md.content and rrd.name in s.gui.rec_md.content, what="the REC mark")
        before = s.gui.rec_md.content
        gen = s.request_rollout()
        assert s.wait(gen, 240) is not None
        wait_until(lambda: "2 rollout(s) recorded" in s.gui.rec_md.content, what="the second rollout recorded")
        assert s.gui.rec_md.content != before  # the sizes shown are the files' as they grow
        client.set_gui(s.gui.record_box, False)
        wait_until(lambda: s.recorder is None and s.gui.rec_md.content == "", what="the mark to go")
        # 400 toggles make at most MAX_RECORDINGS pairs, one per recording session
        for _ in range(400):
            s.toggle_record(True)
            s.toggle_record(False)
        assert len(list(root.glob("*.rrd"))) == 3 and len(list(root.glob("*.mcap"))) == 3
        assert "the most one tab may" in s.gui.status.content
        client.close()
    finally:
        lab.stop()


def test_a_20_mb_text_field_is_refused_unread(checkpoints, tmp_path, capsys):
    lab = LabServer("maze", checkpoint=checkpoints["maze"], port=0, recordings_root=tmp_path)
    try:
        client, s = connect(lab)
        s.wait(1, 60)
        goal = s.prompt.task.goal.copy()
        gen = s.worker.generation
        huge = "1" * 20_000_000
        t0 = time.perf_counter()
        s.edit_point("goal", huge)
        took = time.perf_counter() - t0
        t0 = time.perf_counter()
        s.edit_point("goal", "nonsense")
        short = time.perf_counter() - t0
        # refused on its length, never split or parsed (splitting 20 MB alone takes about a second)
        assert took < 10 * short + 0.1, (took, short)
        assert "20,000,000 characters" in s.gui.status.content or "nonsense" in s.gui.status.content
        np.testing.assert_allclose(s.prompt.task.goal, goal)
        # over the websocket, as the page sends it: the message names the length, the field is set back
        client.set_gui(s.gui.goal_text, "2" * 20_000_000)
        wait_until(lambda: "20,000,000 characters" in s.gui.status.content, what="the length refused")
        assert len(s.gui.status.content) < 2000 and s.gui.goal_text.value == s.scene.format_point(goal)
        assert s.worker.generation == gen
        err = capsys.readouterr().err
        assert max(len(line) for line in err.splitlines()) < 2000  # the log has no 20 MB line either
        client.set_gui(s.gui.start_text, "3" * 1000)
        wait_until(lambda: "start: 1,000 characters" in s.gui.status.content, what="the start refused")
        client.close()
    finally:
        lab.stop()


def test_counterfactuals_ride_in_the_rollouts_batch_and_are_said(tmp_path):
    from lab.scenes import GHOST_NAMES

    pol = GoalSeeker(spec("maze"))  # straight at the goal: through any box on the way, whatever the prompt
    lab = LabServer("maze", port=0, recordings_root=tmp_path, policy=pol)
    try:
        client, s = connect(lab)
        assert s.wait(1, 60) is not None
        assert s.set_boxes([[0.0, 1.0]], [[0.4, 0.4]])
        s.edit_point("start", "-1, 1")
        s.set_goal([1.0, 1.0])
        res = s.wait(s.worker.generation, 60)
        others = s.counterfactual_results
        assert [o.prompt for o in others] == ["z = 0", "no avoid token"]
        # one policy reset for the three: the same batch; z = 1, 0, 1 and the goal alone unmasked of boxes
        goal, boxes, mask, z = s.policy.resets[-1]  # the tab's own copy of the policy
        assert len(goal) == 3 and list(np.asarray(z)) == [1, 0, 1]
        assert mask[:, 0].tolist() == [True, True, False]
        # same start and seed; the cost still counts the box for the goal-only prompt
        for o in others:
            np.testing.assert_allclose(o.states[0, 0], res.states[0, 0])
            assert o.seeds == res.seeds and o.costs[0].sum() > 0
        v = s.gui.verdict_md.content
        assert "the box prompt" in v and GHOST_NAMES["no avoid token"] in v and "steps in the box" in v
        assert s.scene.ghosts["no avoid token"].visible
        # unticked: no counterfactual runs, none is drawn
        client.set_gui(s.gui.counterfactual_box, False)
        wait_until(
            lambda: s.worker.finished > 0 and not s.counterfactual_results and len(s.policy.resets[-1][0]) == 1,
            what="a rollout without counterfactuals",
        )
        assert not s.scene.ghosts["no avoid token"].visible
        client.close()
    finally:
        lab.stop()


def test_busy_port_and_exposed_host_are_said(checkpoints, tmp_path, capsys):
    import socket

    from lab.app import _is_loopback, serve

    assert _is_loopback("127.0.0.1") and _is_loopback("::1") and _is_loopback("localhost")
    assert not _is_loopback("0.0.0.0") and not _is_loopback("10.1.2.3")
    busy = socket.socket()
    busy.bind(("127.0.0.1", 0))
    busy.listen()
    port = busy.getsockname()[1]
    lab = serve("maze", checkpoint=checkpoints["maze"], port=port, recordings_root=tmp_path)
    try:
        out = capsys.readouterr().out
        assert f"port {port} is busy; serving on {lab.port}" in out and not lab.exposed
    finally:
        lab.stop()
        busy.close()


def test_attention_panel_and_full_map(checkpoints, tmp_path):
    lab = LabServer("maze", checkpoint=checkpoints["maze"], port=0, recordings_root=tmp_path)
    try:
        client, s = connect(lab)
        s.wait(1, 60)
        md = s.gui.attention_md.content
        for tok in ("`z`", "`box[0]`", "`goal`", "`e`"):
            assert tok in md
        w, tokens, t = s.gui.attention_row()
        assert t == s.result.lengths[0] - 1 and len(w) == 6
        client.set_gui(s.gui.head, 1)
        wait_until(lambda: "head 1" in s.gui.attention_md.content, what="head 1")
        np.testing.assert_allclose(s.gui.attention_row()[0], s.result.prompt_attention[t, 0, 1])
        client.set_gui(s.gui.step_slider, 3)
        wait_until(lambda: "s_3" in s.gui.attention_md.content, what="step 3")
        client.set_gui(s.gui.full_map_button, True)
        wait_until(lambda: s.gui.full_map is not None, what="the full map")
        client.close()
    finally:
        lab.stop()


def test_plan_waypoints_box_plans_over_the_graph_beside_the_checkpoint(checkpoints, tmp_path):
    # ours (radt.plan): with a plan-graph.npz beside the checkpoint the box is enabled, a ticked box
    # re-plans the rollout through the data graph and the route is drawn; without one it stays disabled
    import shutil

    from radt.data.collect import collect
    from radt.plan import PlanConfig, graph_for, write_graph

    ckpt = tmp_path / "maze" / "model.pt"
    ckpt.parent.mkdir()
    shutil.copy(checkpoints["maze"], ckpt)
    data = collect("maze", steps=6000, out=tmp_path / "data", workers=1, progress=False)
    write_graph(graph_for(data, spec("maze"), PlanConfig(n_nodes=200)), ckpt.parent / "plan-graph.npz")
    lab = LabServer("maze", checkpoint=ckpt, port=0, recordings_root=tmp_path / "rec")
    plain = LabServer("maze", checkpoint=checkpoints["maze"], port=0, recordings_root=tmp_path / "rec2")
    try:
        client, s = connect(lab)
        assert s.wait(1, 120) is not None and s.result.plan_path is None  # off by default: RADT's own rollout
        assert not s.gui.plan_box.disabled
        gen = s.worker.generation
        client.set_gui(s.gui.plan_box, True)
        wait_until(lambda: s.worker.generation > gen, what="the planned rollout's request")
        res = s.wait(s.worker.generation, 120)
        assert res is not None and res.plan_path is not None and res.plan_path.shape[1] == 2
        np.testing.assert_allclose(res.plan_path[-1], s.prompt.task.goal, atol=1e-5)  # the route ends at the goal
        dots, _ = s.scene._plan_handles
        assert dots.visible and len(dots.points) == len(res.plan_path)
        client.set_gui(s.gui.plan_box, False)
        wait_until(lambda: s.result is not res and s.result.plan_path is None, what="the unplanned rollout")
        assert not s.scene._plan_handles[0].visible
        client.close()
        c2, s2 = connect(plain)
        assert s2.gui.plan_box.disabled and s2.plan_graph_path() is None  # no graph beside that checkpoint
        c2.close()
    finally:
        lab.stop()
        plain.stop()

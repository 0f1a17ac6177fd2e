"""The lab's Runs panel over run directories made by hand: listing and refresh, curves and overlay,
switching a tab's checkpoint (and only that tab's), a foreign checkpoint, recordings in replay."""

import json
import os
import urllib.error
import urllib.request
from pathlib import Path

import numpy as np
import pytest
import torch
from lab_helpers import make_checkpoint, wait_until
from viser_client import FakeViserClient

from lab.app import serve
from lab.rollout import rollout
from radt.envs import EnvPool
from lab.runs_panel import PICK_CHECKPOINT, overlay, runs_table
from lab.scenes import policy_boxes
from radt import runs
from radt.policy import Policy
from run_factory import make_run as _make_run

INTERVAL = 0.2  # the panel's refresh interval here, so that a new run shows up fast


def make_run(root, name, seed, env="fetch", state="finished", steps=(10, 20, 30), evals=None, total=30):
    """A run with real checkpoints of a tiny RADT (weights from `seed`); a "running" one belongs to a
    live process of this host: this test's own."""
    evals = {20: (0.10 + seed / 100, 0.40)} if evals is None else evals
    return _make_run(
        root,
        name,
        env=env,
        overrides=[f"train.seed={seed}"],
        state=state,
        steps=steps,
        total=total,
        wall=0.4 * total,
        evals=evals,
        offset=seed,
        ablations=True,
        live=True,
        info=False,
        write_checkpoint=lambda path, s: make_checkpoint(env, path, seed=seed + s),
    )


@pytest.fixture
def lab_runs(tmp_path):
    a = make_run(tmp_path, "fetch-a", seed=1, evals={10: (0.30, 0.20), 20: (0.05, 0.50)})
    b = make_run(tmp_path, "fetch-b", seed=2, state="running", steps=(10, 20), evals={20: (0.08, 0.45)})
    make_run(tmp_path, "maze-c", seed=3, env="maze", steps=(10,), evals={})
    start = a / "checkpoints" / "step-000020.pt"
    lab = serve("fetch", checkpoint=start, port=0, recordings_root=tmp_path, runs_interval=INTERVAL)
    try:
        yield lab, a, b, start
    finally:
        lab.stop()


def connect(lab, n_before=0):
    client = FakeViserClient(lab.port)
    session = lab.wait_for_session(n_before + 1, timeout=120)[-1]  # a loaded machine builds a tab slowly
    return client, session


def drag_goal(client, s, goal):
    gen = s.worker.finished
    client.drag("/task/goal", goal, owner=str(s.client.client_id))
    wait_until(
        lambda: s.worker.finished > gen and np.allclose(s.result.goal_state[:3], goal, atol=1e-6),
        timeout=30,
        what="the rollout of the dragged goal",
    )
    return s.result


def direct_rollout(path, s):
    """What Policy.from_checkpoint(path) does with the tab's last prompt, outside the lab."""
    policy = Policy.from_checkpoint(path, expect_env="fetch")
    policy.adelta = float(s.gui.adelta.value)
    task, spec = s.result_task, s.scene.spec
    pool = EnvPool()
    try:
        return rollout(
            policy,
            spec,
            pool.get(spec.name, 1),
            task.goal,
            policy_boxes(spec, task),
            z=task.z,
            start=task.start,
            seed=int(s.gui.seed.value),
            attention=True,
        )
    finally:
        pool.close()


def test_panel_lists_runs_with_state_metrics_and_curves(lab_runs):
    from radt.runs import smooth_ema

    lab, a, b, start = lab_runs
    client, s = connect(lab)
    p = s.runs
    # every run under the root is listed, with its state and its chosen checkpoint's MNC/SR ...
    table = p.table.content
    for expected in ("| fetch-a | ✔ finished | 30/30 | 0.050 | 50% |", "| fetch-b | ▶ running | 20/30 | 0.080 | 45% |"):
        assert expected in table, expected
    # the maze's MNC in its unit: the header says so where every row is a maze run
    assert "maze-c" not in table and "| maze-c | ✔ finished | 10/30 | – | – |" in p.others_table.content
    assert p.others_folder.label == "Runs of other envs (1)"
    # ... but only this env's runs are offered; the run of the lab's checkpoint is the one shown
    assert p.run_choice.options == ("fetch-a", "fetch-b") and p.run_choice.value == "fetch-a"
    assert [box.label for box in p.overlay_boxes.values()] == ["fetch-a", "fetch-b"]
    assert p.checkpoint_choice.options == (
        PICK_CHECKPOINT,
        "step 10 · MNC 0.300 · SR 20%",
        "step 20 · MNC 0.050 · SR 50% ★",
    )
    assert p.checkpoint_choice.value.startswith("step 20")  # the checkpoint this tab prompts
    # the losses: raw (faint) and smoothed as TensorBoard smooths (0.6 by default); labelled axes,
    # hover values (a live legend), drag to zoom
    x, raw, smooth = p.avoid_plot.data
    np.testing.assert_array_equal(x, [10, 20, 30])
    np.testing.assert_allclose(raw, [0.05 + 1, 0.025 + 1, 0.5 / 30 + 1])
    np.testing.assert_allclose(smooth, smooth_ema(raw, 0.6))
    assert [sr["label"] for sr in p.avoid_plot.series] == ["step", "fetch-a (raw)", "fetch-a"]
    assert [ax["label"] for ax in p.avoid_plot.axes] == ["training step", "loss"]
    assert p.avoid_plot.legend == {"live": True} and p.avoid_plot.cursor["drag"]["x"]
    # MNC and SR at the two checkpoints, each its own axis; SR from 0 to 1
    x, mnc = p.eval_plot.data
    np.testing.assert_array_equal(x, [10, 20])
    np.testing.assert_allclose(mnc, [0.30, 0.05])
    assert p.eval_plot.axes[1]["label"] == "MNC" and p.sr_plot.scales["y"]["range"] == (0.0, 1.0)
    # the gate: the same checkpoints prompted with z = 0 and with no box, together, in the run's colour
    x, mnc, z0, free = p.gate_plot.data
    np.testing.assert_allclose(z0, [0.50, 0.25])
    np.testing.assert_allclose(free, [0.60, 0.35])
    assert [sr["label"] for sr in p.gate_plot.series] == ["step", "fetch-a task", "fetch-a z=0", "fetch-a no box"]
    assert len({sr["stroke"] for sr in p.gate_plot.series[1:]}) == 1 and "dash" in p.gate_plot.series[2]
    assert p.gate_plot.scales["y"]["range"][1] >= 0.6  # the scale holds the ablations too
    # the learning rate in readable units, the unit on its axis
    np.testing.assert_allclose(p.lr_plot.data[1], [s / 30 for s in (10, 20, 30)])
    assert p.lr_plot.axes[1]["label"] == "lr (× 1e-4)"
    # these runs logged no system figures: no empty charts
    assert not p.system_plot.visible and not p.memory_plot.visible
    client.close()


def test_three_runs_overlaid_smoothed_and_on_a_log_axis(lab_runs, tmp_path):
    lab, a, b, start = lab_runs
    e = make_run(tmp_path, "fetch-e", seed=5, steps=(10, 20, 30, 40), total=40)
    lines = list(runs.iter_metrics(e / "metrics.jsonl"))  # this one logged its system figures
    for i, line in enumerate(x for x in lines if x["kind"] == "train"):
        line.update(cpu_percent=90.0 + i, rss_mb=500.0 + 10 * i)
    (e / "metrics.jsonl").write_text("".join(json.dumps(x) + "\n" for x in lines))
    client, s = connect(lab)
    p = s.runs
    wait_until(lambda: "fetch-e" in p.run_choice.options, timeout=10, what="the third run listed")
    for name in ("fetch-b", "fetch-e"):
        client.set_gui(next(b for b in p.overlay_boxes.values() if b.label == name), True)
    # step + (raw, smoothed) x 3; the panel sets a chart's series, then its data, chart after chart, the
    # system figures last: wait for all of it, not the first sign of it
    wait_until(
        lambda: len(p.avoid_plot.series) == 7 and len(p.avoid_plot.data) == 7 and len(p.system_plot.series) == 4,
        what="three runs overlaid",
    )
    names = [sr["label"] for sr in p.avoid_plot.series[2::2]]
    assert names == ["fetch-a", "fetch-b", "fetch-e"]  # the legend names each run
    assert len({sr["stroke"] for sr in p.avoid_plot.series[2::2]}) == 3  # a colour per run
    x = p.avoid_plot.data[0]
    np.testing.assert_array_equal(x, [10, 20, 30, 40])  # the union of the runs' steps
    np.testing.assert_allclose(p.avoid_plot.data[3], [0.05 + 2, 0.025 + 2, np.nan, np.nan])  # b's raw, NaN past it
    assert "fetch-b" in p.detail.content and "seed=2" in p.detail.content  # what differs between the runs
    # smoothing off: one series per run, the raw values
    client.set_gui(p.smoothing, 0.0)
    wait_until(lambda: len(p.avoid_plot.series) == 4 and len(p.avoid_plot.data) == 4, what="the unsmoothed chart")
    np.testing.assert_allclose(p.avoid_plot.data[3], [0.5 / 10 + 5, 0.5 / 20 + 5, 0.5 / 30 + 5, 0.5 / 40 + 5])
    # a log axis for the losses
    client.set_gui(p.log_y, True)
    wait_until(lambda: p.loss_plot.scales["y"].get("distr") == 3, what="the log axis")
    assert p.loss_plot.axes[1]["label"] == "loss, log" and p.lr_plot.scales["y"].get("distr") is None
    # system figures, where a run logged them
    assert p.system_plot.visible and [sr["label"] for sr in p.system_plot.series] == [
        "step",
        "fetch-a",
        "fetch-b",
        "fetch-e",
    ]
    np.testing.assert_allclose(p.system_plot.data[3], [90.0, 91.0, 92.0, 93.0])
    client.close()


def test_filter_by_tag_and_where_and_tags_and_notes_edited_in_the_panel(lab_runs):
    from radt import runs

    lab, a, b, start = lab_runs
    client, s = connect(lab)
    p = s.runs
    client.set_gui(p.tags_text, "baseline, paper")
    client.set_gui(p.note_text, "the paper's settings")
    client.set_gui(p.marks_button, True)
    wait_until(lambda: "saved" in p.marks_md.content, what="tags saved")
    assert runs.summary(a)["tags"] == ["baseline", "paper"] and runs.summary(a)["note"] == "the paper's settings"
    wait_until(lambda: "`baseline, paper`" in p.table.content, timeout=5, what="the tags in the table")
    # filter by tag, then by a --where over columns and config keys
    client.set_gui(p.where, "tags=baseline")
    wait_until(lambda: p.run_choice.options == ("fetch-a",), what="the tag filter")
    assert "1 of 2 fetch runs match" in p.filter_md.content and "fetch-b" not in p.table.content
    client.set_gui(p.where, "train.seed>=2")
    wait_until(lambda: p.run_choice.options == ("fetch-b",), what="the --where filter")
    client.set_gui(p.where, "train.seed>>")
    # a filter that does not parse hides nothing (the message is written before the dropdown's options
    # within one update, so wait for both: asserting on the options once the message showed raced it)
    wait_until(
        lambda: "⚠️" in p.filter_md.content and p.run_choice.options == ("fetch-a", "fetch-b"),
        what="the bad filter's message, every run listed",
    )
    # a bad tag is a message and writes nothing; removing a tag removes it
    client.set_gui(p.where, "")
    wait_until(lambda: p.run_choice.options == ("fetch-a", "fetch-b"), what="the filter cleared")
    # the --where filter left fetch-b selected (a cleared filter keeps the choice): back to fetch-a
    client.set_gui(p.run_choice, "fetch-a")
    wait_until(lambda: p.run_choice.value == "fetch-a", what="fetch-a selected again")
    client.set_gui(p.tags_text, "paper, no spaces allowed")
    client.set_gui(p.marks_button, True)
    wait_until(lambda: "nothing saved" in p.marks_md.content, what="the refusal")
    assert runs.summary(a)["tags"] == ["baseline", "paper"]
    client.set_gui(p.tags_text, "paper")
    client.set_gui(p.marks_button, True)
    wait_until(lambda: runs.summary(a)["tags"] == ["paper"], what="the tag removed")
    client.close()


def test_copies_sharing_a_name_are_both_listed_and_links_out_are_neither_listed_nor_loaded(lab_runs, tmp_path):
    import shutil

    lab, a, b, start = lab_runs
    outside = tmp_path.parent / f"{tmp_path.name}-outside"
    outside.mkdir()
    make_checkpoint("fetch", outside / "evil.pt", seed=9)
    (a / "checkpoints" / "step-000040.pt").symlink_to(outside / "evil.pt")  # a link out of the root
    shutil.copytree(a, tmp_path / "fetch-a-copy", symlinks=True)  # its run.json still names it fetch-a
    (tmp_path / "linked-run").symlink_to(b, target_is_directory=True)  # a run folder that is a link
    client, s = connect(lab)
    p = s.runs
    wait_until(lambda: len(p.run_choice.options) == 3, timeout=10, what="the copy listed")
    assert p.run_choice.options == ("fetch-a [fetch-a]", "fetch-a [fetch-a-copy]", "fetch-b")
    assert "| fetch-a [fetch-a-copy] |" in p.table.content
    assert not any("40" in o for o in p.checkpoint_choice.options)  # the link is not offered
    # a listed checkpoint swapped for a link after it was listed is refused as it is loaded
    policy = s.policy
    label = next(o for o in p.checkpoint_choice.options if o.startswith("step 10"))
    target = a / "checkpoints" / "step-000010.pt"
    target.unlink()
    target.symlink_to(outside / "evil.pt")
    client.set_gui(p.checkpoint_choice, label)
    wait_until(lambda: "no longer a regular file inside" in p.checkpoint_md.content, what="the refusal")
    assert s.policy is policy and s.checkpoint_path == start
    client.close()


def test_overlay_is_the_union_of_steps():
    cols = overlay([(np.array([0, 2]), [np.array([1.0, 3.0])]), (np.array([1, 2, 4]), [np.array([5.0, 6.0, 7.0])])])
    np.testing.assert_array_equal(cols[0], [0, 1, 2, 4])
    np.testing.assert_array_equal(cols[1], [1.0, np.nan, 3.0, np.nan])
    np.testing.assert_array_equal(cols[2], [np.nan, 5.0, 6.0, 7.0])


def test_switching_the_checkpoint_changes_the_policy_of_that_tab_only(lab_runs):
    lab, a, b, start = lab_runs
    c1, s1 = connect(lab)
    c2, s2 = connect(lab, 1)
    for s in (s1, s2):
        assert s.wait(1, 30) is not None
    goal = (1.30, 0.62, 0.58)
    before = drag_goal(c1, s1, goal)
    np.testing.assert_allclose(before.actions[0], direct_rollout(start, s1).actions[0], atol=1e-5)
    # tab 1 picks run b's checkpoint
    c1.set_gui(s1.runs.run_choice, "fetch-b")
    # the charts are drawn last: once they show b's two steps, its checkpoints are offered
    wait_until(lambda: len(s1.runs.loss_plot.data[0]) == 2, what="run b shown")
    assert s1.runs.checkpoint_choice.options[1:] == ("step 20 · MNC 0.080 · SR 45% ★",)
    old_policy = s1.policy
    c1.set_gui(s1.runs.checkpoint_choice, "step 20 · MNC 0.080 · SR 45% ★")
    other = b / "checkpoints" / "step-000020.pt"
    wait_until(lambda: "this tab prompts" in s1.runs.checkpoint_md.content, what="the checkpoint switch")
    assert s1.checkpoint_path == other and s1.policy is not old_policy and str(other) in s1.gui.status.content
    # the next drag in tab 1 is answered by b's policy: other actions, exactly a direct rollout's
    after = drag_goal(c1, s1, (1.45, 0.92, 0.50))
    after = drag_goal(c1, s1, goal)
    assert not np.allclose(after.actions[0], before.actions[0], atol=1e-3)
    np.testing.assert_allclose(after.actions[0], direct_rollout(other, s1).actions[0], atol=1e-5)
    np.testing.assert_allclose(after.states[0], direct_rollout(other, s1).states[0], atol=1e-5)
    # tab 2 still prompts the server's checkpoint
    res2 = drag_goal(c2, s2, goal)
    assert s2.checkpoint_path == start
    np.testing.assert_allclose(res2.actions[0], before.actions[0], atol=1e-5)
    c1.close()
    c2.close()


def test_a_foreign_checkpoint_is_a_message_and_the_old_policy_stays(lab_runs):
    lab, a, b, start = lab_runs
    torch.save({"weights": torch.zeros(3)}, a / "checkpoints" / "step-000030.pt")  # not a radt checkpoint
    client, s = connect(lab)
    assert s.wait(1, 30) is not None
    p = s.runs
    label = next(o for o in p.checkpoint_choice.options if o.startswith("step 30"))
    policy = s.policy
    client.set_gui(p.checkpoint_choice, label)
    wait_until(lambda: "not a radt checkpoint" in p.checkpoint_md.content, what="the refusal")
    assert "This tab keeps" in p.checkpoint_md.content and "not a radt checkpoint" in s.gui.status.content
    assert s.policy is policy and s.checkpoint_path == start
    wait_until(lambda: p.checkpoint_choice.value.startswith("step 20"), what="the dropdown back on the old checkpoint")
    res = drag_goal(client, s, (1.30, 0.62, 0.58))
    np.testing.assert_allclose(res.actions[0], direct_rollout(start, s).actions[0], atol=1e-5)
    client.close()


def test_a_new_run_appears_and_a_running_one_moves_on(lab_runs, tmp_path):
    lab, a, b, start = lab_runs
    client, s = connect(lab)
    p = s.runs
    client.set_gui(p.run_choice, "fetch-b")
    wait_until(lambda: "fetch-b" in p.detail.content, what="run b selected")
    make_run(tmp_path, "fetch-d", seed=4, state="crashed", steps=(10,), evals={})
    wait_until(lambda: "fetch-d" in p.run_choice.options, timeout=5, what="the new run in the dropdown")
    # a poll may land between the run's files being written (state "new"): the next one must fix it
    wait_until(lambda: "| fetch-d | ✖ crashed |" in p.table.content, timeout=5, what="the new run's state")
    # run b logs another step: its curves grow without anyone touching the page
    runs.MetricsLog(b / "metrics.jsonl").write(
        {
            "kind": "train",
            "step": 30,
            "loss": 0.1,
            "action_loss": 0.05,
            "avoid_loss": 0.05,
            "lr": 1e-4,
            "wall_time": 12.0,
        }
    )
    wait_until(lambda: len(p.loss_plot.data[0]) == 3, timeout=5, what="run b's new step drawn")
    assert p.run_choice.value == "fetch-b"
    client.close()


def test_a_runs_recording_opens_in_replay(lab_runs):
    from radt import record

    lab, a, b, start = lab_runs
    client, s = connect(lab)
    p = s.runs
    assert p.recording_choice.options == ("(no recordings in this run)",) and p.replay_button.disabled
    # `radt-lab eval --record` of the finished run a writes into its eval/ folder
    rec = record.open_recorder(a / "eval" / "default-step-20", sinks=["mcap"], env="fetch", run_name="fetch-a")
    goal = np.zeros(10, np.float32)
    rec.emit(record.Prompt(episode=0, env="fetch", goal=goal, avoid_boxes=np.zeros((0, 20), np.float32)))
    rec.emit(
        record.Rollout(
            episode=0,
            env="fetch",
            states=np.zeros((3, 10), np.float32),
            actions=np.zeros((2, 4), np.float32),
            costs=np.zeros(2, np.float32),
            inside=np.zeros((2, 0), bool),
            success=False,
        )
    )
    rec.close()
    wait_until(
        lambda: "eval/default-step-20.mcap" in p.recording_choice.options and not p.replay_button.disabled,
        timeout=5,
        what="the recording listed at the next refresh",
    )
    client.set_gui(p.replay_button, True)
    wait_until(lambda: "replaying" in p.replay_md.content, timeout=20, what="the replay server")
    first = p.replay_server.url
    assert first in p.replay_md.content
    assert urllib.request.urlopen(first, timeout=10).status == 200
    client.set_gui(p.replay_button, True)  # a second replay stops the first
    wait_until(
        lambda: p.replay_server is not None and p.replay_server.url != first, timeout=20, what="the second replay"
    )
    with pytest.raises(urllib.error.URLError):
        urllib.request.urlopen(first, timeout=5)
    client.close()
    wait_until(lambda: not lab.sessions, what="the tab to close")


def test_a_single_checkpoint_is_drawn():
    """uPlot draws nothing on a zero-width x range: a run's first checkpoint was an empty chart (#13.2)."""
    from lab.runs_panel import STEP_X, step_scale

    assert step_scale(np.array([20.0]))["x"]["range"] == (18.0, 22.0)
    assert step_scale(np.array([10.0, 20.0])) == STEP_X


def test_runs_table_groups_a_sweeps_trials_ranked_by_the_selection_rule():
    def row(name, mnc, sr, sweep=None):
        return {
            "name": name,
            "env": "maze",
            "state": "finished",
            "step": 10,
            "total_steps": 10,
            "mnc": mnc,
            "success_rate": sr,
            "sweep": sweep,
            "path": f"recordings/{sweep or '.'}/{name}",
        }

    rows = [
        row("t000", 0.05, 0.70, "s"),
        row("plain", 0.01, 0.9),
        row("t001", 0.02, 0.72, "s"),
        row("t002", 0.01, 0.40, "s"),
        row("t003", None, None, "s"),
    ]
    lines = runs_table(rows).splitlines()
    assert lines[2].startswith("| plain |")  # runs outside a sweep first
    assert lines[3].startswith("| **sweep s**: 4 trials")
    # within 0.05 of the best SR (0.72) the lowest MNC wins: t001, then t000; t002 has a low SR; t003 no metrics
    assert [ln.split("|")[1].strip() for ln in lines[4:]] == ["#1 t001", "#2 t000", "#3 t002", "#4 t003"]


# -- in a real browser -----------------------------------------------------------------------------

CHROMIUM = os.environ.get("RADT_CHROMIUM", "/usr/bin/chromium")
CHROMIUM_ARGS = ["--no-sandbox", "--use-angle=swiftshader", "--enable-unsafe-swiftshader"]
DOCS = Path(__file__).resolve().parents[2] / "docs"


def _chart(page, handle) -> dict:
    """The uPlot chart of a handle as the page holds it (viser's testpoint): its x range and series."""
    return page.evaluate(
        """(uuid) => {
        const tp = window.__viserTestpoints && window.__viserTestpoints.uplots && window.__viserTestpoints.uplots[uuid];
        if (!tp) return null;
        const u = tp.chart;
        return {min: u.scales.x.min, max: u.scales.x.max, series: u.series.map(s => s.label),
                legend: u.legend.values ? u.legend.values.map(v => v ? v._ : null) : null,
                idx: u.cursor.idx, width: u.bbox.width / devicePixelRatio};
    }""",
        handle._impl.uuid,
    )


@pytest.mark.slow
@pytest.mark.skipif(not Path(CHROMIUM).exists(), reason=f"{CHROMIUM} is missing: apt-get install chromium")
def test_browser_overlays_three_runs_zooms_and_smooths(tmp_path):
    """Headless Chromium drives the Runs panel: ticks two more runs into the overlay (three drawn, one
    colour each), hovers a chart (each run's value in the legend), drags across it (zoomed to that
    range), and moves the smoothing slider (the curves redrawn). Screenshots go to tmp_path, and to
    docs/runs-panel-*.png with RADT_DOCS_SCREENSHOTS=1."""
    from playwright.sync_api import sync_playwright

    from lab.app import LabServer

    steps = tuple(range(10, 401, 10))
    for i, name in enumerate(("fetch-a", "fetch-b", "fetch-c")):
        make_run(
            tmp_path,
            name,
            seed=i + 1,
            steps=steps,
            total=400,
            evals={100: (0.3 - 0.05 * i, 0.4), 200: (0.12, 0.6), 300: (0.08 + 0.02 * i, 0.7), 400: (0.06, 0.72)},
        )
    lab = LabServer(
        "fetch",
        checkpoint=tmp_path / "fetch-a" / "checkpoints" / "step-000400.pt",
        port=0,
        recordings_root=tmp_path,
        runs_interval=1.0,
    )
    shots = []
    try:
        with sync_playwright() as pw:
            browser = pw.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
            page = browser.new_page(viewport={"width": 1400, "height": 1100})
            page.goto(lab.url, timeout=300_000)
            (s,) = lab.wait_for_session(1, timeout=300)
            p = s.runs
            page.get_by_text("Runs", exact=True).first.click(timeout=300_000)  # open the folder
            for name in ("fetch-b", "fetch-c"):  # tick them as a person does
                box = next(b for b in p.overlay_boxes.values() if b.label == name)
                page.locator(f"[id='{box._impl.uuid}']").click(timeout=60_000)
            wait_until(lambda: len(p.avoid_plot.series) == 7, timeout=60, what="three runs overlaid")
            chart = p.avoid_plot
            wait_until(
                lambda: (c := _chart(page, chart)) and len(c["series"]) == 7,
                timeout=120,
                what="the page's chart holding the three runs",
            )
            # the chart's plotting area (uPlot's `over` element), scrolled into view
            box = page.evaluate(
                """(uuid) => {
                const over = window.__viserTestpoints.uplots[uuid].chart.over;
                over.scrollIntoView({block: "center"});
                const r = over.getBoundingClientRect();
                return {x: r.x, y: r.y, width: r.width, height: r.height};
            }""",
                chart._impl.uuid,
            )

            def where_now():
                return page.evaluate(
                    """(uuid) => {
                    const r = window.__viserTestpoints.uplots[uuid].chart.over.getBoundingClientRect();
                    return {x: r.x, y: r.y, width: r.width, height: r.height};
                }""",
                    chart._impl.uuid,
                )

            last = [box]

            def settled():  # the scroll has ended when two reads agree
                now = where_now()
                same, last[0] = now == last[0], now
                return same

            wait_until(settled, timeout=30, what="the scroll to settle")
            box = last[0]
            # hover: the legend gives each run's value at the step under the cursor
            page.mouse.move(box["x"] + 0.5 * box["width"], box["y"] + 0.5 * box["height"])
            wait_until(lambda: _chart(page, chart)["idx"] is not None, timeout=30, what="the hover")
            hovered = _chart(page, chart)
            assert all(v not in (None, "--", "") for v in hovered["legend"][1:]), hovered["legend"]
            shots.append(("overlay", page.screenshot()))
            # zoom: drag across the left third of the chart
            before = _chart(page, chart)
            page.mouse.move(box["x"] + 0.05 * box["width"], box["y"] + 0.5 * box["height"])
            page.mouse.down()
            page.mouse.move(box["x"] + 0.35 * box["width"], box["y"] + 0.5 * box["height"], steps=8)
            page.mouse.up()
            wait_until(
                lambda: _chart(page, chart)["max"] < before["max"] - 0.3 * (before["max"] - before["min"]),
                timeout=30,
                what="the drag's zoom",
            )
            zoomed = _chart(page, chart)
            assert before["min"] <= zoomed["min"] < zoomed["max"] <= 0.5 * (before["min"] + before["max"])
            shots.append(("zoom", page.screenshot()))
            # smoothing: the slider to 0 with the keyboard, and the raw curves come back alone
            slider = page.locator(
                f"[id='{p.smoothing._impl.uuid}'] [role=slider], [id='{p.smoothing._impl.uuid}'][role=slider]"
            )
            slider.first.focus(timeout=30_000)
            page.keyboard.press("Home")
            wait_until(
                lambda: float(p.smoothing.value) == 0.0 and len(p.avoid_plot.series) == 4,
                timeout=60,
                what="smoothing off from the page",
            )
            wait_until(lambda: len(_chart(page, chart)["series"]) == 4, timeout=60, what="the page's unsmoothed chart")
            page.keyboard.press("End")
            wait_until(
                lambda: float(p.smoothing.value) > 0.9 and len(p.avoid_plot.series) == 7,
                timeout=60,
                what="heavy smoothing from the page",
            )
            shots.append(("smooth", page.screenshot()))
            browser.close()
    finally:
        lab.stop()
    for name, png in shots:
        (tmp_path / f"runs-panel-{name}.png").write_bytes(png)
        if os.environ.get("RADT_DOCS_SCREENSHOTS") == "1":
            (DOCS / f"runs-panel-{name}.png").write_bytes(png)
    assert len(shots) == 3

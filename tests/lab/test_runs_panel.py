"""The lab's Runs panel over run directories made by hand: listing and refresh, curves and overlay,
switching a tab's checkpoint (and only that tab's), a foreign checkpoint, recordings in replay."""

import urllib.error
import urllib.request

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
    return _make_run(root, name, env=env, overrides=[f"train.seed={seed}"], state=state, steps=steps, total=total,
                     wall=0.4 * total, evals=evals, offset=seed, ablations=True, live=True, info=False,
                     write_checkpoint=lambda path, s: make_checkpoint(env, path, seed=seed + s))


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
    session = lab.wait_for_session(n_before + 1)[-1]
    return client, session


def drag_goal(client, s, goal):
    gen = s.worker.finished
    client.drag("/task/goal", goal, owner=str(s.client.client_id))
    wait_until(lambda: s.worker.finished > gen and np.allclose(s.result.goal_state[:3], goal, atol=1e-6),
               timeout=30, what="the rollout of the dragged goal")
    return s.result


def direct_rollout(path, s):
    """What Policy.from_checkpoint(path) does with the tab's last prompt, outside the lab."""
    policy = Policy.from_checkpoint(path, expect_env="fetch")
    policy.adelta = float(s.gui.adelta.value)
    task, spec = s.result_task, s.scene.spec
    pool = EnvPool()
    try:
        return rollout(policy, spec, pool.get(spec.name, 1), task.goal, policy_boxes(spec, task), z=task.z,
                       start=task.start, seed=int(s.gui.seed.value), attention=True)
    finally:
        pool.close()


def test_panel_lists_runs_with_state_metrics_and_curves(lab_runs):
    lab, a, b, start = lab_runs
    client, s = connect(lab)
    p = s.runs
    # every run under the root is listed, with its state and its chosen checkpoint's MNC/SR ...
    table = p.table.content
    for expected in ("| fetch-a | ✔ finished | 30/30 | 0.050 | 50% |", "| fetch-b | ▶ running | 20/30 | 0.080 | 45% |"):
        assert expected in table, expected
    assert "maze-c" not in table and "| maze-c | ✔ finished | 10/30 | – | – |" in p.others_table.content
    assert p.others_folder.label == "Runs of other envs (1)"
    # ... but only this env's runs are offered; the run of the lab's checkpoint is the one shown
    assert p.run_choice.options == ("fetch-a", "fetch-b") and p.run_choice.value == "fetch-a"
    assert p.compare_choice.options == ("(none)", "fetch-a", "fetch-b")
    assert p.checkpoint_choice.options == (PICK_CHECKPOINT, "step 10 · MNC 0.300 · SR 20%", "step 20 · MNC 0.050 · SR 50% ★")
    assert p.checkpoint_choice.value.startswith("step 20")  # the checkpoint this tab prompts
    # curves: train steps on x, loss parts; MNC and SR at the two checkpoints
    x, loss, action, avoid = p.loss_plot.data
    np.testing.assert_array_equal(x, [10, 20, 30])
    np.testing.assert_allclose(avoid, [0.05 + 1, 0.025 + 1, 0.5 / 30 + 1])
    x, mnc, sr = p.eval_plot.data
    np.testing.assert_array_equal(x, [10, 20])
    np.testing.assert_allclose(mnc, [0.30, 0.05])
    assert p.eval_plot.visible and [sr["label"] for sr in p.eval_plot.series] == ["step", "MNC", "SR"]
    assert [sr.get("scale") for sr in p.eval_plot.series] == [None, "mnc", "sr"]
    # the gate: the same checkpoints prompted with z = 0 and with no box
    x, mnc, z0, free = p.gate_plot.data
    np.testing.assert_allclose(z0, [0.50, 0.25])
    np.testing.assert_allclose(free, [0.60, 0.35])
    assert [sr["label"] for sr in p.gate_plot.series] == ["step", "MNC", "MNC z=0", "MNC no box"]
    assert p.gate_plot.scales["mnc"]["range"][1] >= 0.6  # the scale holds the ablations too
    # the learning rate in readable units, the unit in the title
    np.testing.assert_allclose(p.lr_plot.data[1], [s / 30 for s in (10, 20, 30)])
    assert p.lr_plot.title.endswith("(× 1e-4)")
    # overlay: run b dashed in the same charts, its points at its own steps, NaN where it has none
    client.set_gui(p.compare_choice, "fetch-b")
    wait_until(lambda: len(p.eval_plot.data) == 5, what="the compared run's series")  # the last chart drawn
    x, lr_a, lr_b = p.lr_plot.data
    np.testing.assert_array_equal(x, [10, 20, 30])
    np.testing.assert_allclose(lr_b, [10 / 30, 20 / 30, np.nan])
    assert "dash" in p.lr_plot.series[2] and "dash" not in p.lr_plot.series[1]
    assert p.lr_plot.series[2]["label"] == "lr B"
    assert "B (dashed) `seed=2`: **fetch-b**" in p.detail.content  # what differs between the runs
    x, mnc_a, sr_a, mnc_b, sr_b = p.eval_plot.data
    np.testing.assert_allclose(mnc_b, [np.nan, 0.08])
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
    runs.MetricsLog(b / "metrics.jsonl").write({"kind": "train", "step": 30, "loss": 0.1, "action_loss": 0.05,
                                                "avoid_loss": 0.05, "lr": 1e-4, "wall_time": 12.0})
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
    rec.emit(record.Rollout(episode=0, env="fetch", states=np.zeros((3, 10), np.float32), actions=np.zeros((2, 4), np.float32),
                            costs=np.zeros(2, np.float32), inside=np.zeros((2, 0), bool), success=False))
    rec.close()
    wait_until(lambda: "eval/default-step-20.mcap" in p.recording_choice.options and not p.replay_button.disabled,
               timeout=5, what="the recording listed at the next refresh")
    client.set_gui(p.replay_button, True)
    wait_until(lambda: "replaying" in p.replay_md.content, timeout=20, what="the replay server")
    first = p.replay_server.url
    assert first in p.replay_md.content
    assert urllib.request.urlopen(first, timeout=10).status == 200
    client.set_gui(p.replay_button, True)  # a second replay stops the first
    wait_until(lambda: p.replay_server is not None and p.replay_server.url != first, timeout=20, what="the second replay")
    with pytest.raises(urllib.error.URLError):
        urllib.request.urlopen(first, timeout=5)
    client.close()
    wait_until(lambda: not lab.sessions, what="the tab to close")


def test_a_single_checkpoint_is_drawn_and_the_gate_chart_has_its_axis():
    """uPlot draws nothing on a zero-width x range: a run's first checkpoint was an empty chart (#13.2);
    and an axis on a scale no series uses took the gate chart's MNC axis."""
    from lab.runs_panel import STEP_X, eval_axes, step_scale

    assert step_scale(np.array([20.0]))["x"]["range"] == (18.0, 22.0)
    assert step_scale(np.array([10.0, 20.0])) == STEP_X
    assert [a.get("scale") for a in eval_axes(("mnc", "mnc_z0", "mnc_no_avoid"))] == [None, "mnc"]
    assert [a.get("scale") for a in eval_axes(("mnc", "success_rate"))] == [None, "mnc", "sr"]


def test_runs_table_groups_a_sweeps_trials_ranked_by_the_selection_rule():
    def row(name, mnc, sr, sweep=None):
        return {"name": name, "env": "maze", "state": "finished", "step": 10, "total_steps": 10, "mnc": mnc,
                "success_rate": sr, "sweep": sweep}

    rows = [row("t000", 0.05, 0.70, "s"), row("plain", 0.01, 0.9), row("t001", 0.02, 0.72, "s"),
            row("t002", 0.01, 0.40, "s"), row("t003", None, None, "s")]
    lines = runs_table(rows).splitlines()
    assert lines[2].startswith("| plain |")  # runs outside a sweep first
    assert lines[3].startswith("| **sweep s**: 4 trials")
    # within 0.05 of the best SR (0.72) the lowest MNC wins: t001, then t000; t002 has a low SR; t003 no metrics
    assert [ln.split("|")[1].strip() for ln in lines[4:]] == ["#1 t001", "#2 t000", "#3 t002", "#4 t003"]

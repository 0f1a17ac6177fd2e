"""The lab serves a paper baseline's checkpoint (radt-lab baseline train) beside RADT's (#17, item 3):
tiny WGCSL and RbSL runs, a few updates each, driven over viser's websocket as a browser would."""

from __future__ import annotations

import re

import numpy as np
import pytest
from lab_helpers import checkpoints, wait_until  # noqa: F401 - fixture
from viser_client import FakeViserClient

from lab.app import LabServer, read_policy
from lab.rollout import BaselinePolicy, rollout
from lab.scenes import Task, policy_boxes
from radt.envs import EnvPool, spec

TRAIN = ["train.steps=2", "train.ckpt_every=2", "train.log_every=2", "train.batch_size=32", "train.eval_episodes=1"]


@pytest.fixture(scope="module")
def baseline_runs(tiny_maze, tmp_path_factory):
    """{algo: run folder} of a 2-update WGCSL and RbSL on the tiny maze data, one region (the paper's setting)."""
    import torch

    from radt.baselines import rbsl, wgcsl
    from radt.baselines.task import BaselineData, BaselineTask

    n = torch.get_num_threads()
    torch.set_num_threads(1)  # tiny MLPs gain nothing from threads on a loaded machine
    root = tmp_path_factory.mktemp("baseline-runs")
    data = f"data.path={tiny_maze.meta['path']}"
    try:
        out = {
            "wgcsl": wgcsl.train(
                wgcsl.load(None, [data, f"run.root={root}", "run.name=wgcsl", "wgcsl.hidden=16", *TRAIN]),
                progress=False,
            )
        }
        # RbSL's recovery agent trains on the episodes that cross a region: an obstacle seed that makes one
        task = BaselineTask("maze", n_avoid=1)
        seed = next(
            (s for s in range(200) if BaselineData.from_dataset(tiny_maze, task, seed=s).episode_costs().max() > 0),
            None,
        )
        if seed is not None:
            out["rbsl"] = rbsl.train(
                rbsl.load(
                    None,
                    [data, f"data.obstacle_seed={seed}", f"run.root={root}", "run.name=rbsl", "rbsl.hidden=16", *TRAIN],
                ),
                progress=False,
            )
    finally:
        torch.set_num_threads(n)
    return out


def connect(lab, n_before=0):
    client = FakeViserClient(lab.port)
    return client, lab.wait_for_session(n_before + 1, timeout=90)[-1]


def test_read_policy_takes_a_baseline_of_this_env_only(baseline_runs):
    policy, problem = read_policy("maze", baseline_runs["wgcsl"] / "model.pt")
    assert problem == "" and isinstance(policy, BaselinePolicy)
    assert (policy.name, policy.step, policy.regions, policy.has_attention) == ("WGCSL", 2, 1, False)
    policy, problem = read_policy("fetch", baseline_runs["wgcsl"] / "model.pt")
    assert policy is None and "WGCSL baseline checkpoint for env 'maze', expected one for 'fetch'" in problem


def test_a_rollout_asks_a_baseline_for_no_attention_and_counts_rbsls_switches():
    """lab.rollout.rollout asks for attention by default; a baseline gets none asked. RbSL's per-step
    `last_switched` becomes each rollout's share of its own steps (not the padded ones)."""
    from radt.baselines.task import BaselineTask

    sp = spec("maze")

    class Switcher:  # an RbSLPolicy stand-in: walks right, "switches" on its first 10 steps
        algo, step, config = "rbsl", 7, {}
        task = BaselineTask("maze", n_avoid=1)
        spec = sp

        def reset(self, goal, boxes, box_mask=None, z=1):
            self.t, self.last_switched = 0, None

        def act(self, states, return_attention=False):
            assert not return_attention
            self.last_switched = np.full(len(states), self.t < 10)
            self.t += 1
            a = np.zeros((len(states), 2), np.float32)
            a[:, 0] = 1.0
            return a

    task = Task(goal=[1.0, 1.0], centers=[[0.0, -1.0]], sizes=[[0.4, 0.4]], start=[-1.0, 1.0])
    pool = EnvPool()
    try:
        res = rollout(
            BaselinePolicy(Switcher()),
            sp,
            pool.get("maze", 2),
            task.goal,
            policy_boxes(sp, task),
            start=task.start,
            seed=0,
        )
    finally:
        pool.close()
    assert res.prompt_attention is None and res.last_attention is None
    np.testing.assert_allclose(res.switched, 10 / np.maximum(res.lengths, 10))


def test_the_lab_serves_a_baseline_and_a_wrong_box_count_is_a_message(baseline_runs, tmp_path):
    ckpt = baseline_runs["wgcsl"] / "model.pt"
    lab = LabServer("maze", checkpoint=ckpt, port=0, recordings_root=tmp_path / "recordings")
    try:
        assert lab.problem == ""
        client, s = connect(lab)
        res = s.wait(1, 60)
        assert res is not None and res.prompt_attention is None and len(res.avoid_boxes) == 1
        wait_until(lambda: "rollout #1 done" in s.gui.run_md.content, what="the run line")
        assert "MNC" in s.gui.result_md.content
        # the page's messages arrive on the client's reader thread: wait for them, not only for the server
        wait_until(
            lambda: (
                client.received("LineSegmentsMessage", "/rollout/path0")
                or client.received("SceneNodeUpdateMessage", "/rollout/path0")
            ),
            what="the rollout's path message",
        )
        # the page names the policy, and what a baseline does not read
        status = s.gui.status.content
        assert f"`{ckpt}` · WGCSL baseline, step 2" in status and "reads no z" in status
        assert "a baseline MLP has no attention" in s.gui.attention_md.content
        assert s.gui.adelta.disabled and s.gui.z_box.disabled and "does nothing here" in s.gui.adelta.hint
        assert s.gui.z_guidance.disabled and "no avoid token z to flip" in s.gui.z_guidance.hint
        client.set_gui(s.gui.full_map_button, True)
        wait_until(lambda: "has no map to show" in s.gui.status.content, what="the full map's refusal")
        assert s.gui.full_map is None
        # recording a baseline's rollout: its episodes without attention
        client.set_gui(s.gui.record_box, True)
        wait_until(lambda: s.recorder is not None and s.recording.episodes == 1, what="recording the rollout")
        client.set_gui(s.gui.record_box, False)
        wait_until(lambda: s.recorder is None, what="recording to stop")

        # three boxes for a one-region policy: the prompt is taken (drawn) and not rolled out, with why
        done = s.worker.finished
        assert s.set_boxes([[0.0, 1.0], [1.0, 0.0], [-1.0, 0.0]], np.full((3, 2), 0.4))
        msg = "this WGCSL policy was trained with 1 avoid region; the prompt has 3: retrain with env.n_avoid=3"
        assert msg in s.gui.status.content and msg in s.gui.run_md.content
        assert s.prompt.task.n_boxes == 3 and len(s.scene.boxes) == 3
        # the same from the page: "Add box" makes 4, said the same way; no rollout, no failure
        client.set_gui(s.gui.add_box_button, True)
        wait_until(
            lambda: "the prompt has 4: retrain with env.n_avoid=4" in s.gui.status.content, what="4 boxes refused"
        )
        client.set_gui(s.gui.clear_boxes, True)
        wait_until(lambda: "the prompt has 0: give the prompt 1" in s.gui.status.content, what="0 boxes refused")
        assert s.worker.finished == done and s.worker.pending is None
        assert "rollout failed" not in s.gui.status.content and lab.scheduler._thread.is_alive()
        # the tab still works: one box rolls out again and the message is gone
        assert s.set_boxes([[0.6, -1.0]], [[0.4, 0.4]])
        gen = s.worker.generation
        res = s.wait(gen, 60)
        assert res is not None and s.worker.finished == gen
        np.testing.assert_allclose(policy_boxes(s.scene.spec, s.prompt.task), res.avoid_boxes, atol=1e-6)
        assert "trained with 1 avoid region" not in s.gui.status.content
        # a second tab on the same baseline is its own copy and rolls out too
        c2, s2 = connect(lab, 1)
        assert s2.wait(1, 60) is not None and s2.policy is not s.policy
        client.close()
        c2.close()
    finally:
        lab.stop()


def test_rbsls_status_says_how_often_the_recovery_policy_ran(baseline_runs, tmp_path):
    if "rbsl" not in baseline_runs:
        pytest.skip("no obstacle seed put a region on the tiny data's paths: no RbSL run")
    lab = LabServer("maze", checkpoint=baseline_runs["rbsl"] / "model.pt", port=0, recordings_root=tmp_path)
    try:
        client, s = connect(lab)
        res = s.wait(1, 60)
        assert res is not None and res.switched.shape == (1,) and 0.0 <= res.switched[0] <= 1.0
        m = wait_until(
            lambda: re.search(
                r"recovery policy was switched in on (\d+)% of the last rollout's steps", s.gui.status.content
            ),
            what="the switch share",
        )
        assert int(m.group(1)) == round(100 * res.switched[0])
        assert "RbSL baseline, step 2" in s.gui.status.content
        client.close()
    finally:
        lab.stop()


def test_a_radt_tab_switches_to_a_baseline_run_and_back(baseline_runs, checkpoints, tmp_path):
    radt_ckpt = checkpoints["maze"]
    run = baseline_runs["wgcsl"]
    # the Runs panel lists the baseline's run folder beside RADT's (radt's layout): pick it there
    lab = LabServer("maze", checkpoint=radt_ckpt, port=0, recordings_root=run.parent, runs_interval=0.2)
    try:
        client, s = connect(lab)
        first = s.wait(1, 60)
        assert first is not None and first.prompt_attention is not None
        assert "RADT, step 0" in s.gui.status.content and not s.gui.adelta.disabled
        wait_until(lambda: run.name in s.runs.run_choice.options, what="the baseline run listed")
        client.set_gui(s.runs.run_choice, run.name)
        label = "model.pt (the chosen checkpoint)"
        # the RbSL run, newest, was shown first: wait for the WGCSL run's own checkpoints
        wait_until(
            lambda: (
                label in s.runs.checkpoint_choice.options and s.runs.checkpoints.get(label) == str(run / "model.pt")
            ),
            what="its checkpoints offered",
        )
        done = s.worker.finished
        client.set_gui(s.runs.checkpoint_choice, label)
        wait_until(lambda: "this tab prompts" in s.runs.checkpoint_md.content, what="the checkpoint switch")
        assert "WGCSL baseline, step 2" in s.runs.checkpoint_md.content
        assert isinstance(s.policy, BaselinePolicy) and s.checkpoint_path == run / "model.pt"
        wait_until(
            lambda: s.worker.finished > done and s.result.prompt_attention is None,
            timeout=60,
            what="the baseline's rollout",
        )
        wait_until(lambda: "a baseline MLP has no attention" in s.gui.attention_md.content, what="the attention note")
        assert s.gui.adelta.disabled and s.gui.layer.disabled
        # and back to RADT: attention, adelta (its trained value) and z again
        ok, message = s.load_checkpoint(radt_ckpt)
        assert ok and "RADT, step 0" in message and not isinstance(s.policy, BaselinePolicy)
        gen = s.worker.generation
        res = s.wait(gen, 60)
        assert res is not None and res.prompt_attention is not None
        assert not s.gui.adelta.disabled and not s.gui.z_box.disabled and s.gui.adelta.value == 1.0
        assert not s.gui.z_guidance.disabled and s.gui.z_guidance.value == 0.0  # the tiny RADT's own
        wait_until(lambda: "`box[0]`" in s.gui.attention_md.content, what="the attention table")
        client.close()
    finally:
        lab.stop()

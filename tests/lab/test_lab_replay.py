"""lab.replay: recordings made through radt.record, played back in the lab's scene."""

import numpy as np
import pytest
from lab_helpers import wait_until

from lab.replay import ReplayError, ReplayServer, load, replay
from radt import record


def write_recording(prefix, env="maze", episodes=2, body_poses=None, sinks=("rrd", "mcap")):
    """What the evaluator writes per episode: RunInfo, then Prompt, Rollout (and Attention)."""
    from radt.envs import spec

    sp = spec(env)
    rng = np.random.default_rng(0)
    rec = record.open_recorder(prefix, sinks=list(sinks), env=env)
    rec.emit(record.RunInfo.current("test", {"env": env}))
    rec.emit(record.Scalars(step=0, values={"loss": 1.0}))
    rollouts = []
    for ep in range(episodes):
        T = 10 + 5 * ep
        states = rng.uniform(sp.state_low, sp.state_high, (T + 1, sp.state_dim)).astype(np.float32)
        goal = states[-1].copy()
        boxes = np.concatenate([sp.state_low, sp.state_high])[None].astype(np.float32)
        lo = sp.state_low.copy()
        lo[list(sp.box_dims)] = states[3, list(sp.box_dims)] - 0.1
        hi = sp.state_high.copy()
        hi[list(sp.box_dims)] = states[3, list(sp.box_dims)] + 0.1
        boxes = np.concatenate([lo, hi])[None].astype(np.float32)
        actions = rng.uniform(-1, 1, (T, sp.action_dim)).astype(np.float32)
        costs = np.zeros(T, np.float32)
        costs[2] = 1
        r = record.Rollout(
            episode=ep,
            env=env,
            states=states,
            actions=actions,
            costs=costs,
            inside=costs[:, None] > 0,
            success=ep == 1,
            body_poses=None if body_poses is None else body_poses(states),
        )
        rec.emit(record.Prompt(episode=ep, env=env, goal=goal, avoid_boxes=boxes, z=1))
        rec.emit(r)
        att = rng.dirichlet(np.ones(6 + 2 * T - 1), size=(2, 2, 1)).astype(np.float32)
        tokens = ["z", "i_b", "box[0]", "i_g", "goal", "e"] + [f"{x}_{t}" for t in range(T) for x in "sa"][:-1]
        rec.emit(record.Attention(episode=ep, step=T - 1, array=att, tokens=tokens))
        rollouts.append((r, boxes, att))
    rec.close()
    return rec.paths, rollouts


@pytest.mark.parametrize("suffix", [".rrd", ".mcap"])
def test_replay_plays_a_recording(tmp_path, suffix, capsys):
    paths, rollouts = write_recording(tmp_path / "eval")
    path = [p for p in paths if p.suffix == suffix][0]
    env, episodes = load(path)
    assert env == "maze" and [e.episode for e in episodes] == [0, 1]
    srv = replay(path, port=0)
    try:
        out = capsys.readouterr().out
        assert ("rerun " + str(path) in out) == (suffix == ".rrd")
        assert srv.step.max == 10 and "cost 1" in srv.detail.content
        # the prompt drawn as recorded: the box's centre at states[3]
        ((ctl, *_),) = srv.scene.boxes.values()
        np.testing.assert_allclose(ctl.position[:2], rollouts[0][0].states[3, :2], atol=1e-5)
        # the timeline moves the ball
        srv.step.value = 4
        np.testing.assert_allclose(srv.scene.ball.position[:2], rollouts[0][0].states[4, :2], atol=1e-6)
        # the second episode, played
        srv.choice.value = episodes[1].label
        assert srv.current == 1 and srv.step.max == 15 and srv.step.value == 0
        srv.speed.value = 60
        srv.toggle()
        wait_until(lambda: srv.step.value == 15 and not srv.playing, timeout=10, what="play to the end")
        np.testing.assert_allclose(srv.scene.ball.position[:2], rollouts[1][0].states[15, :2], atol=1e-6)
        # the newest step's attention over the prompt tokens is shown
        assert "`box[0]`" in srv.attention_md.content
        w = rollouts[1][2][0, 0, -1, 4]
        assert f"| `goal` | {w:.3f} |" in srv.attention_md.content
    finally:
        srv.stop()


def test_fetch_replay_uses_recorded_body_poses(tmp_path):
    from lab.scenes.fetch import fetch_arm

    arm = fetch_arm()
    paths, rollouts = write_recording(
        tmp_path / "fetch",
        env="fetch",
        episodes=1,
        sinks=("mcap",),
        body_poses=lambda s: arm.poses(np.clip(s[:, :3], [1.1, 0.5, 0.42], [1.5, 1.0, 0.7])),
    )
    srv = ReplayServer(paths[0], port=0)
    try:
        srv.step.value = 6
        recorded = rollouts[0][0].body_poses[6]
        for h, pose in zip(srv.scene.bodies, recorded):
            if h is not None:
                np.testing.assert_allclose(h.position, pose[4:], atol=1e-6)
                np.testing.assert_allclose(h.wxyz, pose[:4], atol=1e-6)
    finally:
        srv.stop()


def test_bad_recordings_are_clear_errors(tmp_path):
    garbage = tmp_path / "x.rrd"
    garbage.write_bytes(b"not a recording at all")
    with pytest.raises(ReplayError, match="neither an .rrd nor an .mcap"):
        load(garbage)
    with pytest.raises(ReplayError, match="no such recording file"):
        load(tmp_path / "missing.mcap")
    # a valid recording without any rollout (a training run's curves)
    rec = record.open_recorder(tmp_path / "train", sinks=["mcap"])
    rec.emit(record.Scalars(step=0, values={"loss": 1.0}))
    rec.close()
    with pytest.raises(ReplayError, match="no rollouts to replay.*Scalars"):
        load(tmp_path / "train.mcap")
    # a recording cut off mid-file replays what it holds, or says it cannot
    paths, _ = write_recording(tmp_path / "cut", sinks=("mcap",))
    data = paths[0].read_bytes()
    cut = tmp_path / "cut2.mcap"
    cut.write_bytes(data[: len(data) // 2])
    try:
        env, episodes = load(cut)
        assert env == "maze" and len(episodes) >= 1
    except ReplayError as e:
        assert "cut2.mcap" in str(e)


@pytest.mark.parametrize("env", ["fetch", "maze"])
def test_replay_of_an_evaluator_recording(tmp_path, env):
    from lab_helpers import make_checkpoint

    from radt.config import RecordConfig
    from radt.evaluate import evaluate_setting
    from radt.policy import Policy
    from radt.record.wiring import eval_recorder

    policy = Policy.from_checkpoint(make_checkpoint(env, tmp_path / f"{env}.pt"))
    recorder, on_rollouts = eval_recorder(
        tmp_path / "eval", policy, sinks=["mcap"], record_cfg={"record": vars(RecordConfig(every_nth_rollout=1))}
    )
    try:
        evaluate_setting(policy, env, {}, episodes=2, on_rollouts=on_rollouts)
    finally:
        recorder.close()
    env_name, episodes = load(tmp_path / "eval.mcap")
    assert env_name == env and len(episodes) == 2 and all(e.prompt is not None for e in episodes)
    srv = ReplayServer(tmp_path / "eval.mcap", port=0)
    try:
        r = episodes[1].rollout
        srv.choice.value = episodes[1].label
        srv.step.value = r.length
        np.testing.assert_allclose(
            srv.scene.from_world(srv.scene.goal.position), episodes[1].prompt.goal[: len(srv.spec.box_dims)], atol=1e-5
        )
        if env == "maze":
            np.testing.assert_allclose(srv.scene.ball.position[:2], r.states[-1, :2], atol=1e-5)
        else:
            np.testing.assert_allclose(srv.scene.gripper.position, r.states[-1, :3], atol=1e-5)
    finally:
        srv.stop()


def test_replay_warns_on_a_file_being_written_and_on_a_cut_one(tmp_path, capsys):
    import shutil

    rec = record.open_recorder(tmp_path / "live", sinks=["mcap"], env="maze")
    rec.emit(
        record.Prompt(episode=0, env="maze", goal=np.ones(4), avoid_boxes=np.zeros((1, 8)), setting={"n_avoid": 1})
    )
    rec.emit(
        record.Rollout(
            episode=0,
            env="maze",
            states=np.zeros((4, 4)),
            actions=np.zeros((3, 2)),
            costs=np.zeros(3),
            inside=np.zeros((3, 1), bool),
            success=True,
        )
    )
    rec.flush()
    live = rec.paths[0]
    cut = tmp_path / "cut.mcap"
    shutil.copyfile(live, cut)  # a killed writer's file: its bytes so far, no lock, no end
    try:
        srv = replay(live, port=0)
        try:
            assert "still being written" in srv.info.content and "still being written" in capsys.readouterr().out
            # the episode list names the setting the episode was evaluated in, and its outcome
            assert srv.choice.options[0].startswith("episode 0 · # Avoid 1 · success")
        finally:
            srv.stop()
    finally:
        rec.close()
    srv = replay(cut, port=0)
    try:
        assert f"radt-lab repair {cut}" in srv.info.content and "cut off" in capsys.readouterr().out
    finally:
        srv.stop()
    srv = replay(live, port=0)  # closed now: no warning
    try:
        assert "⚠" not in srv.info.content
    finally:
        srv.stop()

"""The recording wired into evaluation, training and the relabel-samples command, end to end:
a tiny random-weight RADT acting in the real envs, a tiny random-policy Fetch dataset, and what
radt.record.read gives back from both files."""

from collections import Counter

import numpy as np
import pytest
import torch

from radt import record
from radt.config import Config, ModelConfig, to_dict
from radt.data.relabel import relabel_examples
from radt.envs import spec as env_spec
from radt.evaluate import episode_seeds, rollout
from radt.model import RADT
from radt.policy import Policy, checkpoint_dict
from radt.record.wiring import (
    K_CURVE,
    TRAIN_TIMELINE,
    eval_recorder,
    record_config,
    setting_label,
    train_recorder,
)

STEPS = 6  # per rollout: enough for a path, attention that grows, and a cheap test


def tiny_policy(env="fetch", **record_cfg):
    torch.manual_seed(0)
    cfg = Config()
    cfg.env.name = env
    cfg.model = ModelConfig(n_layer=1, n_head=2, embed_dim=16, dropout=0.0)
    for k, v in record_cfg.items():
        setattr(cfg.record, k, v)
    sp = env_spec(env)
    model = RADT(cfg.model, sp.state_dim, sp.action_dim, sp.discrete, max_len=sp.max_episode_steps)
    return Policy(model, sp, to_dict(cfg)), cfg


def kinds(events):
    return Counter(type(e).__name__ for e in events)


@pytest.fixture(scope="module")
def fetch_eval(tmp_path_factory):
    """An evaluation of two settings x 5 episodes, every 2nd episode recorded with attention."""
    d = tmp_path_factory.mktemp("eval")
    policy, cfg = tiny_policy(every_nth_rollout=2, attention=True)
    policy.step = 7
    ckpt = d / "model.pt"
    torch.save(checkpoint_dict(policy.model, cfg, "fetch", 7, {}), ckpt)
    recorder, on_rollouts = eval_recorder(d / "default-model", policy, ckpt)
    assert on_rollouts.wants_attention
    batches = []
    for options in ({"box_width": 0.16}, {"box_width": 0.2}):
        ro = rollout(
            policy, "fetch", episode_seeds(0, 5), options, attention=on_rollouts.wants_attention, max_steps=STEPS
        )
        on_rollouts(options, 0, ro)
        batches.append(ro)
    recorder.close()
    return {p.suffix: list(record.read(p)) for p in recorder.paths}, batches


@pytest.mark.parametrize("suffix", [".rrd", ".mcap"])
def test_eval_recording_has_every_nth_episode_with_its_attention(fetch_eval, suffix):
    files, batches = fetch_eval
    events = files[suffix]
    recorded = [0, 2, 4]  # of each batch of 5, every 2nd
    n_steps = sum(int(ro.lengths[i]) for ro in batches for i in recorded)
    k_steps = n_steps  # one k Scalars per step of each recorded episode
    assert kinds(events) == {
        "RunInfo": 1,
        "Scene": 1,
        "Scalars": 2 + k_steps,
        "Prompt": 6,
        "Rollout": 6,
        "Attention": n_steps,
    }
    info = events[0]
    assert isinstance(info, record.RunInfo) and info.config["checkpoint"]["step"] == 7
    assert info.config["record"]["every_nth_rollout"] == 2
    # episodes are numbered in evaluation order across settings; each matches its batch row exactly
    rollouts = [e for e in events if isinstance(e, record.Rollout)]
    assert [r.episode for r in rollouts] == [0, 2, 4, 5, 7, 9]
    for r in rollouts:
        ro, i = batches[r.episode // 5], r.episode % 5
        L = int(ro.lengths[i])
        assert np.array_equal(r.states, ro.states[i, : L + 1]) and np.array_equal(r.actions, ro.actions[i, :L])
        assert np.array_equal(r.costs, ro.costs[i, :L]) and r.success == bool(ro.success[i])
    prompts = [e for e in events if isinstance(e, record.Prompt)]
    ro = batches[1]
    assert np.array_equal(prompts[3].avoid_boxes, ro.boxes[0][ro.box_mask[0]]) and prompts[3].box_dims == (0, 1, 2)
    # attention: the state token's row of every layer and head, exactly as the policy gave it
    att = [e for e in events if isinstance(e, record.Attention) and e.episode == 7]
    assert [a.step for a in att] == list(range(int(batches[1].lengths[2])))
    step3 = batches[1].attention[3]
    assert np.array_equal(att[3].array, step3["attention"][:, 2, :, None, :]) and att[3].tokens == step3["tokens"]
    evals = [e for e in events if isinstance(e, record.Scalars) and e.timeline == TRAIN_TIMELINE]
    assert [e.step for e in evals] == [7, 7]
    assert evals[1].values["eval/success_rate/box_width_0.2"] == pytest.approx(batches[1].success.mean())
    # the avoid-awareness estimate k_t of each recorded episode, on the step timeline, tagged with its episode
    k = [e for e in events if isinstance(e, record.Scalars) and e.timeline == "step"]
    assert sorted({e.episode for e in k}) == [0, 2, 4, 5, 7, 9]
    k7 = [e for e in k if e.episode == 7]
    assert [e.step for e in k7] == list(range(int(batches[1].lengths[2])))
    assert k7[3].values == {K_CURVE: pytest.approx(float(step3["k"][2]))}
    # each episode's prompt names the setting it was evaluated in
    assert [p.setting for p in prompts] == [{"box_width": 0.16}] * 3 + [{"box_width": 0.2}] * 3


def test_fetch_arm_follows_the_replayed_rollout(fetch_eval):
    files, _ = fetch_eval
    events = files[".rrd"]
    scene = next(e for e in events if isinstance(e, record.Scene))
    names = [m.name for m in scene.meshes]
    assert "robot0:gripper_link" in names and not any("avoid" in n for n in names)
    grip = names.index("robot0:gripper_link")
    for r in (e for e in events if isinstance(e, record.Rollout)):
        assert r.body_poses.shape == (r.length + 1, len(names), 7)
        # the gripper body sits at the recorded gripper position (state[:3]) at every step
        dist = np.linalg.norm(r.body_poses[:, grip, 4:7] - r.states[:, :3], axis=1)
        assert dist.max() < 0.05, dist
    moved = np.linalg.norm(r.body_poses[-1, grip, 4:7] - r.body_poses[0, grip, 4:7])
    assert moved > 1e-3, "the arm did not move along the rollout"


def test_captured_poses_replace_the_re_simulation_and_agree_with_it(tmp_path):
    policy, _ = tiny_policy(every_nth_rollout=2)
    recorder, on_rollouts = eval_recorder(tmp_path / "obs", policy, sinks=["rrd"])
    options = {"box_width": 0.16}
    # the evaluator's side: the recorder's capture hook poses the rows it will record, at every state
    ro = rollout(policy, "fetch", episode_seeds(0, 3), options, max_steps=STEPS, capture=on_rollouts.capture)
    # only the recorded rows (every 2nd of 3) are posed
    assert ro.captured is not None and sorted(ro.captured) == [0, 2]
    assert ro.captured[0].shape[0] == int(ro.lengths.max()) + 1
    on_rollouts(options, 0, ro)
    assert on_rollouts.resimulated == 0
    ro.captured = None  # the same batch without captures: re-simulated
    on_rollouts(options, 0, ro)
    assert on_rollouts.resimulated == 2
    recorder.close()
    rollouts = [e for e in record.read(recorder.paths[0]) if isinstance(e, record.Rollout)]
    assert [r.episode for r in rollouts] == [0, 2, 3, 5]
    for captured, replayed in zip(rollouts[:2], rollouts[2:]):
        assert captured.body_poses is not None and np.array_equal(captured.body_poses, replayed.body_poses)


def test_maze_eval_without_attention_records_walls_and_every_episode(tmp_path):
    policy, _ = tiny_policy("maze", every_nth_rollout=1, attention=False)
    recorder, on_rollouts = eval_recorder(tmp_path / "maze", policy, sinks=["rrd"])
    assert not on_rollouts.wants_attention
    ro = rollout(policy, "maze", episode_seeds(1, 3), {"n_avoid": 3}, attention=True, max_steps=4)
    on_rollouts({"n_avoid": 3}, 1, ro)  # attention computed anyway is not recorded when the config says off
    recorder.close()
    events = list(record.read(recorder.paths[0]))
    assert kinds(events) == {"RunInfo": 1, "Scene": 1, "Scalars": 1, "Prompt": 3, "Rollout": 3}
    scene = events[1]
    assert scene.env == "maze" and scene.box_mins.shape[1] == 2 and len(scene.box_mins) > 0
    assert all(e.body_poses is None for e in events if isinstance(e, record.Rollout))
    assert [len(e.avoid_boxes) for e in events if isinstance(e, record.Prompt)] == [3, 3, 3]


def test_bad_record_configs_and_mismatched_rollouts_are_named(tmp_path):
    with pytest.raises(ValueError, match="every_nth_rollout: 0"):
        record_config({"record": {"every_nth_rollout": 0}})
    with pytest.raises(ValueError, match="unknown key"):
        record_config({"record": {"every_nth": 3}})
    policy, _ = tiny_policy()
    recorder, on_rollouts = eval_recorder(tmp_path / "x", policy, sinks=["mcap"])
    maze_policy, _ = tiny_policy("maze")
    ro = rollout(maze_policy, "maze", [0], {}, max_steps=2)
    with pytest.raises(ValueError, match="'maze' rollouts.*'fetch'"):
        on_rollouts({}, 0, ro)
    recorder.close()
    assert setting_label({"box_width": 0.16}) == "box_width_0.16" and setting_label({}) == "default"


@pytest.fixture(scope="module")
def fetch_dataset(tmp_path_factory):
    from radt.data.collect import collect

    return collect("fetch", steps=200, out=tmp_path_factory.mktemp("data") / "fetch", workers=1, progress=False)


def test_train_recorder_relabel_samples_scalars_and_stamped_evals(tmp_path, fetch_dataset):
    policy, cfg = tiny_policy(sinks=["rrd", "mcap"], relabel_samples=3, every_nth_rollout=2, attention=True)
    cfg.relabel.sampler = "contour"
    run_dir = tmp_path / "run"
    ex = relabel_examples(fetch_dataset, fetch_dataset.spec, cfg.relabel, n=3)
    rec = train_recorder(run_dir, cfg, fetch_dataset.spec, ex)
    assert sorted(p.name for p in rec.paths) == ["train.mcap", "train.rrd"]
    rec.scalars(50, {"loss": 0.5, "action_loss": 0.25, "lr": 1e-4})
    rec.scalars(100, {"loss": 0.375, "action_loss": 0.125, "lr": 2e-4})
    with pytest.raises(ValueError, match="'kind' is 'train'"):
        rec.scalars(100, {"kind": "train", "loss": 1.0})
    rec.set_step(100)
    ro = rollout(
        policy,
        "fetch",
        episode_seeds(0, 3),
        {"box_width": 0.16},
        attention=rec.on_rollouts.wants_attention,
        max_steps=4,
    )
    rec.on_rollouts({"box_width": 0.16}, 0, ro)  # flushes: a run killed now keeps all of it
    expected = {
        "RunInfo": 1,
        "Scene": 1,
        "RelabelSample": 3,
        "Prompt": 2,
        "Rollout": 2,
        "Scalars": 3 + int(ro.lengths[0] + ro.lengths[2]),  # 2 train lines, the batch, k per recorded step
        "Attention": int(ro.lengths[0] + ro.lengths[2]),
    }
    for p in rec.paths:  # readable before close: the prefix a crash would leave
        assert kinds(record.read(p)) == expected, p
    rec.close()
    # a resumed run records beside the first part, never over it
    _, small = tiny_policy(sinks=["rrd"], relabel_samples=1)
    with train_recorder(run_dir, small, fetch_dataset.spec) as resumed:
        assert [p.name for p in resumed.paths] == ["train-1.rrd"]
    for p in rec.paths:
        events = list(record.read(p))
        assert kinds(events) == expected, p
        assert events[0].config["relabel"]["sampler"] == "contour"
        samples = [e for e in events if isinstance(e, record.RelabelSample)]
        # numbered by dataset row; points are the gripper path in x, y, z; one real box of 2 d_s
        assert all(0 <= s.sample < len(fetch_dataset) for s in samples)
        for s in samples:
            L = len(s.points) - 1
            assert np.array_equal(s.points, fetch_dataset.states[s.sample, : L + 1, :3])
            assert s.boxes.shape == (1, 20) and s.z in (0, 1) and s.box_dims == (0, 1, 2)
        assert any(len(s.concave) >= 3 and len(s.convex) >= 3 for s in samples)
        curves = [e for e in events if isinstance(e, record.Scalars) and "loss" in e.values]
        assert [(c.step, c.values["loss"]) for c in curves] == [(50, 0.5), (100, 0.375)]
        evals = [e for e in events if isinstance(e, record.Scalars) and "eval/mnc/box_width_0.16" in e.values]
        assert [e.step for e in evals] == [100]
    # in the .rrd, the checkpoint's rollout and attention are also on the training timeline
    from rerun.chunk import RrdReader

    # written without a footer (its index would grow in memory all run), given one at the clean close
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no "no footer" warning any more
        chunks = RrdReader(str(run_dir / "train.rrd")).stream().to_chunks()
    stamped = {c.entity_path for c in chunks if TRAIN_TIMELINE in c.to_record_batch().schema.names}
    assert {"/world/episodes/0/path", "/world/episodes/2/path", "/attention/0", "/eval/cost/2"} <= stamped


def test_train_recorder_without_sinks_records_nothing(tmp_path, fetch_dataset):
    _, cfg = tiny_policy(sinks=[])
    rec = train_recorder(tmp_path / "run", cfg, fetch_dataset.spec)
    assert not rec.enabled and rec.paths == [] and not rec.on_rollouts.wants_attention
    rec.scalars(1, {"loss": 1.0})
    rec.close()
    assert not (tmp_path / "run").exists() or not any((tmp_path / "run").iterdir())


def test_relabel_samples_command_writes_hulls_and_boxes(tmp_path, fetch_dataset):
    from lab.cli import main
    from radt.record.hulls import record_relabel_samples

    path = fetch_dataset.meta["path"]
    out = tmp_path / "hulls.rrd"
    assert main(["dataset", "relabel-samples", path, "--sampler", "contour", "--out", str(out), "-n", "3"]) == 0
    events = list(record.read(out))
    assert kinds(events) == {"RunInfo": 1, "RelabelSample": 3}
    assert events[0].config["relabel"]["sampler"] == "contour" and events[0].config["env"]["name"] == "fetch"
    assert not out.with_suffix(".mcap").exists()  # the suffix chose the sink
    # the same draw through the function the command calls, with the same seed: the same samples
    from radt.config import RelabelConfig
    from radt.data.relabel import relabel_examples

    cfg = RelabelConfig(sampler="contour")
    ex = relabel_examples(fetch_dataset, fetch_dataset.spec, cfg, n=3)
    [again] = record_relabel_samples(ex, fetch_dataset.spec, cfg, tmp_path / "again.mcap", meta=fetch_dataset.meta)
    back = [e for e in record.read(again) if isinstance(e, record.RelabelSample)]
    assert len(back) == 3 and all(record.events_equal(a, b) for a, b in zip(events[1:], back))
    with pytest.raises(ValueError, match="n=0"):
        relabel_examples(fetch_dataset, fetch_dataset.spec, RelabelConfig(), n=0)

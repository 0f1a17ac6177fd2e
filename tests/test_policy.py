"""radt.policy: greedy acting with the cache, the checkpoint round trip and its errors."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from radt.boxes import BoxError
from radt.config import Config, ConfigError, ModelConfig, to_dict
from radt.envs import spec as env_spec
from radt.model import RADT
from radt.policy import CheckpointError, Policy, checkpoint_dict


pytestmark = pytest.mark.usefixtures("one_torch_thread")


def tiny_config(env: str) -> Config:
    cfg = Config()
    cfg.env.name = env
    cfg.model = ModelConfig(n_layer=2, n_head=2, embed_dim=16, dropout=0.0, adelta=1.0, max_timestep=64)
    return cfg


def tiny_model(env: str, seed: int = 0) -> RADT:
    sp = env_spec(env)
    torch.manual_seed(seed)
    m = RADT(tiny_config(env).model, sp.state_dim, sp.action_dim, sp.discrete, max_len=sp.max_episode_steps)
    with torch.no_grad():
        for p in m.parameters():
            p.normal_(0, 0.3)  # outputs that react to their inputs (see tests/test_model.py)
    mid = (sp.state_low + sp.state_high) / 2
    m.set_normalizer(mid, (sp.state_high - sp.state_low) / 4)
    return m.eval()


def prompt(env: str, B: int = 4, seed: int = 0):
    sp = env_spec(env)
    rng = np.random.default_rng(seed)
    lo, hi = sp.state_low, sp.state_high
    goal = rng.uniform(lo, hi, (B, sp.state_dim)).astype(np.float32)
    c = rng.uniform(lo, hi, (B, 2, sp.state_dim)).astype(np.float32)
    w = (hi - lo) * 0.1
    boxes = np.concatenate([c - w, c + w], axis=-1)
    box_mask = np.ones((B, 2), bool)
    box_mask[1, 1] = False
    return goal, boxes, box_mask


def states_seq(env: str, B: int, T: int, seed: int = 1) -> np.ndarray:
    sp = env_spec(env)
    return np.random.default_rng(seed).uniform(sp.state_low, sp.state_high, (B, T, sp.state_dim)).astype(np.float32)


@pytest.mark.parametrize("env", ["fetch", "cardio"])
def test_act_is_greedy_and_feeds_its_previous_actions(env):
    sp = env_spec(env)
    m = tiny_model(env)
    policy = Policy(m, sp, to_dict(tiny_config(env)))
    goal, boxes, box_mask = prompt(env)
    B, T = goal.shape[0], 5
    S = states_seq(env, B, T)
    policy.reset(goal, boxes, box_mask, z=1)
    acts = []
    for t in range(T):
        a = policy.act(S[:, t])
        acts.append(a)
        if sp.discrete:
            assert a.shape == (B,) and a.dtype == np.int64 and ((0 <= a) & (a < sp.action_dim)).all()
        else:
            assert a.shape == (B, sp.action_dim) and a.dtype == np.float32 and np.abs(a).max() <= 1.0
    acts = np.stack(acts, axis=1)
    # the same episode through a full forward, with the actions the policy took as a_t
    tt = lambda x: torch.as_tensor(x)  # noqa: E731
    with torch.no_grad():
        out = m(
            tt(S),
            tt(acts),
            torch.arange(T).expand(B, T),
            torch.ones(B, T, dtype=torch.bool),
            tt(goal),
            tt(boxes),
            tt(box_mask),
            torch.ones(B, dtype=torch.long),
        )
    if sp.discrete:
        assert np.array_equal(acts, out["action"].argmax(-1).numpy())
    else:
        assert np.allclose(acts, out["action"].numpy(), atol=1e-5)
    assert policy.last_k.shape == (B,) and ((policy.last_k > 0) & (policy.last_k < 1)).all()


def test_reset_starts_over_and_z_matters():
    sp = env_spec("fetch")
    policy = Policy(tiny_model("fetch"), sp, {})
    goal, boxes, box_mask = prompt("fetch")
    S = states_seq("fetch", 4, 3)
    first = []
    for z in (1, 1, 0):
        policy.reset(goal, boxes, box_mask, z=z)
        first.append([policy.act(S[:, t]) for t in range(3)])
    assert np.array_equal(np.stack(first[0]), np.stack(first[1]))  # reset clears cache and counter
    assert not np.allclose(np.stack(first[0]), np.stack(first[2]), atol=1e-4)


@pytest.mark.parametrize("env", ["cardio", "fetch"])
def test_z_guidance_moves_away_from_the_flipped_z_on_episodes_with_a_box(env):
    """model.z_guidance w: every step's logits (cardio) or action (fetch) are x + w (x - x'), x' the
    same episode decoded with z flipped, fed the actions the guided policy took; episodes without a
    box (row 3 here) are decoded as without guidance."""
    sp = env_spec(env)
    goal, boxes, box_mask = prompt(env)
    box_mask[3] = False
    B, T, w = 4, 4, 1.5
    S = states_seq(env, B, T)
    guided = Policy(tiny_model(env), sp, {})
    guided.z_guidance = w
    plain, flipped = Policy(tiny_model(env), sp, {}), Policy(tiny_model(env), sp, {})
    guided.reset(goal, boxes, box_mask, z=1)
    plain.reset(goal, boxes, box_mask, z=1)
    flipped.reset(goal, boxes, box_mask, z=0)
    key = "logits" if sp.discrete else "action"
    for t in range(T):
        a = guided.act(S[:, t])
        x, x0 = (
            p.model.step(p._cache, torch.as_tensor(S[:, t]), torch.full((B,), t), p._prev_action)[key]
            for p in (plain, flipped)
        )
        want = x + w * torch.tensor([1.0, 1.0, 1.0, 0.0]).view(-1, *[1] * (x.dim() - 1)) * (x - x0)
        if sp.discrete:
            assert np.array_equal(a, want.argmax(-1).numpy())
        else:
            assert np.allclose(a, want.clamp(-1, 1).numpy(), atol=1e-5)
        for p in (plain, flipped):  # both fed the guided policy's actions, as its own contrast cache is
            p._prev_action, p._t = torch.as_tensor(a), p._t + 1
    # the flip is what guidance reads: w = 0 is the plain policy
    off = Policy(tiny_model(env), sp, {})
    off.reset(goal, boxes, box_mask, z=1)
    plain.reset(goal, boxes, box_mask, z=1)
    assert off._contrast is None
    assert np.allclose(off.act(S[:, 0]), plain.act(S[:, 0]))


def test_z_guidance_is_refused_below_zero():
    with pytest.raises(ConfigError, match="model.z_guidance"):
        ModelConfig(z_guidance=-1.0).check()


def test_action_gain_scales_the_action_clips_it_and_feeds_it_back():
    """model.action_gain g: the action is g times the head's, clipped to [-1, 1], and that action is
    what the next step reads as a_t (the context holds what was done)."""
    sp = env_spec("fetch")
    goal, boxes, box_mask = prompt("fetch")
    S = states_seq("fetch", 4, 3)
    plain, fast = Policy(tiny_model("fetch"), sp, {}), Policy(tiny_model("fetch"), sp, {})
    fast.action_gain = 3.0
    for p in (plain, fast):
        p.reset(goal, boxes, box_mask, z=1)
    a, b = plain.act(S[:, 0]), fast.act(S[:, 0])
    assert np.allclose(b, np.clip(3.0 * a, -1, 1), atol=1e-5)
    assert (np.abs(a) > 1 / 3).any() and (np.abs(a) < 1 / 3).any()  # both sides of the clip are exercised
    assert not np.allclose(a, b) and np.abs(b).max() <= 1.0
    plain._prev_action = torch.as_tensor(b)  # the plain head fed the scaled action gives the scaled step's head
    assert np.allclose(fast.act(S[:, 1]), np.clip(3.0 * plain.act(S[:, 1]), -1, 1), atol=1e-5)
    with pytest.raises(ConfigError, match="model.action_gain"):
        ModelConfig(action_gain=0.0).check()
    sp = env_spec("cardio")
    cfg = tiny_config("cardio")
    cfg.model.action_gain = 2.0
    model = RADT(cfg.model, sp.state_dim, sp.action_dim, sp.discrete, max_len=sp.max_episode_steps)
    with pytest.raises(ValueError, match="action_gain=2 scales continuous actions; env 'cardio'"):
        Policy(model, sp, to_dict(cfg))


def test_no_boxes_and_attention_output():
    sp = env_spec("fetch")
    policy = Policy(tiny_model("fetch"), sp, {})
    goal, _, _ = prompt("fetch")
    policy.reset(goal, None)
    S = states_seq("fetch", 4, 2)
    policy.act(S[:, 0])
    a, info = policy.act(S[:, 1], return_attention=True)
    assert info["tokens"] == ["z", "i_b", "i_g", "goal", "e", "s_0", "a_0", "s_1"]
    assert info["attention"].shape == (2, 4, 2, 8)
    assert np.allclose(info["attention"].sum(-1), 1.0, atol=1e-5)
    assert info["k"].shape == (4,)


def test_adelta_is_settable_at_run_time():
    sp = env_spec("fetch")
    policy = Policy(tiny_model("fetch"), sp, {})
    goal, boxes, box_mask = prompt("fetch")
    S = states_seq("fetch", 4, 3)
    runs = {}
    for adelta in (1.0, 3.0):
        policy.adelta = adelta
        assert policy.model.adelta == adelta
        policy.reset(goal, boxes, box_mask)
        runs[adelta] = np.stack([policy.act(S[:, t]) for t in range(3)])
    assert not np.allclose(runs[1.0], runs[3.0], atol=1e-4)
    with pytest.raises(ValueError, match="adelta must be a finite number"):
        policy.adelta = float("nan")


def test_bad_arguments_are_named():
    sp = env_spec("fetch")
    policy = Policy(tiny_model("fetch"), sp, {})
    goal, boxes, box_mask = prompt("fetch")
    with pytest.raises(RuntimeError, match="before Policy.reset"):
        policy.act(goal)
    with pytest.raises(ValueError, match=r"goal: expected shape \(B, 10\)"):
        policy.reset(goal[0], boxes, box_mask)
    bad = boxes.copy()
    bad[2, 0, 0] = bad[2, 0, 10] + 0.01  # lower > upper in a real box
    with pytest.raises(BoxError, match=r"boxes\[2\]"):
        policy.reset(goal, bad, box_mask)
    bad_padded = boxes.copy()
    bad_padded[1, 1] = np.nan  # ... but a padded box is never read
    policy.reset(goal, bad_padded, box_mask)
    with pytest.raises(ValueError, match=r"states: expected shape \(4, 10\)"):
        policy.act(goal[:2])
    with pytest.raises(ValueError, match="must be 0 or 1"):
        policy.reset(goal, boxes, box_mask, z=2)
    with pytest.raises(ValueError, match="does not fit env 'cardio'"):
        Policy(tiny_model("fetch"), env_spec("cardio"), {})


# -- checkpoints ---------------------------------------------------------------------------------


def write_checkpoint(tmp_path, env="fetch", **overrides):
    m = tiny_model(env)
    ckpt = checkpoint_dict(m, tiny_config(env), env, step=500, metrics={"mnc": np.float32(0.25), "sr": 0.9})
    ckpt.update(overrides)
    path = tmp_path / "step-000500.pt"
    torch.save(ckpt, path)
    return m, path


@pytest.mark.parametrize("env", ["fetch", "cardio"])
def test_checkpoint_round_trip(tmp_path, env):
    m, path = write_checkpoint(tmp_path, env)
    policy = Policy.from_checkpoint(path, expect_env=env_spec(env).env_id)
    assert policy.step == 500 and policy.metrics == {"mnc": 0.25, "sr": 0.9}
    assert policy.config["model"]["embed_dim"] == 16 and policy.spec.name == env
    assert policy.model.cfg == tiny_config(env).model
    for k, v in m.state_dict().items():
        assert torch.equal(policy.model.state_dict()[k], v), k  # normaliser buffers included
    ref = Policy(m, env_spec(env), {})
    goal, boxes, box_mask = prompt(env)
    S = states_seq(env, 4, 3)
    policy.reset(goal, boxes, box_mask)
    ref.reset(goal, boxes, box_mask)
    for t in range(3):
        assert np.array_equal(policy.act(S[:, t]), ref.act(S[:, t]))


def test_checkpoint_errors(tmp_path):
    with pytest.raises(CheckpointError, match="does not exist"):
        Policy.from_checkpoint(tmp_path / "missing.pt")

    _, good = write_checkpoint(tmp_path)
    with pytest.raises(CheckpointError, match="checkpoint for env 'fetch', expected one for 'maze'"):
        Policy.from_checkpoint(good, expect_env="maze")

    truncated = tmp_path / "truncated.pt"
    truncated.write_bytes(good.read_bytes()[:1000])
    with pytest.raises(CheckpointError, match="truncated or corrupt"):
        Policy.from_checkpoint(truncated)

    noise = tmp_path / "noise.pt"
    noise.write_bytes(np.random.default_rng(0).bytes(4096))
    with pytest.raises(CheckpointError, match="could not be read as a checkpoint"):
        Policy.from_checkpoint(noise)

    foreign = tmp_path / "foreign.pt"
    torch.save({"state_dict": {"w": torch.zeros(2)}}, foreign)
    with pytest.raises(CheckpointError, match="not a radt checkpoint"):
        Policy.from_checkpoint(foreign)

    pickled = tmp_path / "pickled.pt"
    torch.save({"format": "radt-checkpoint", "obj": Config()}, pickled)  # a class: refused by weights_only
    with pytest.raises(CheckpointError, match="objects other than tensors and plain data"):
        Policy.from_checkpoint(pickled)

    d = tmp_path / "v2"
    d.mkdir()
    _, future = write_checkpoint(d, version=2)
    with pytest.raises(CheckpointError, match="version 2"):
        Policy.from_checkpoint(future)

    d = tmp_path / "bad_cfg"
    d.mkdir()
    cfg = to_dict(tiny_config("fetch"))
    cfg["model"]["no_such_key"] = 1
    _, bad_cfg = write_checkpoint(d, config=cfg)
    with pytest.raises(CheckpointError, match="stored config does not fit"):
        Policy.from_checkpoint(bad_cfg)

    d = tmp_path / "wrong_size"
    d.mkdir()
    cfg = to_dict(tiny_config("fetch"))
    cfg["model"]["embed_dim"] = 32
    _, wrong = write_checkpoint(d, config=cfg)
    with pytest.raises(CheckpointError, match="weights do not fit"):
        Policy.from_checkpoint(wrong)


def test_checkpoint_dict_refuses_objects_that_are_not_plain_data():
    with pytest.raises(TypeError, match="not plain data"):
        checkpoint_dict(tiny_model("fetch"), {}, "fetch", 0, {"when": object()})

"""RbSL (radt/baselines/rbsl.py, #17): the cost critic's switch to the recovery actor, the goal actor's
TD3+BC-style Q term on top of WGCSL, the cost-filtered recovery data, and a training run whose
checkpoints load through the common checkpoint -> policy path."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
from torch import nn

from radt import runs
from radt.baselines import rbsl, wgcsl
from radt.baselines.common import GoalPolicy, load_policy
from radt.baselines.nets import Actor, Critic
from radt.baselines.task import BaselineData, BaselineTask, cost
from radt.envs import make

MAZE1 = BaselineTask("maze", n_avoid=1)


def _pin_actor(actor: Actor, action) -> Actor:
    """An actor that outputs `action` everywhere (zero last layer, bias atanh(action))."""
    with torch.no_grad():
        actor.net[-1].weight.zero_()
        actor.net[-1].bias.copy_(torch.atanh(torch.as_tensor(action, dtype=torch.float32)))
    return actor


def _x_critic(obs_dim: int) -> Critic:
    """A 1-unit critic whose value is the state's x: relu(x + 5) - 5 (maze x lies in [-1.5, 1.5])."""
    c = Critic(obs_dim, 2, 2, hidden=1, layers=1)
    with torch.no_grad():
        c.net[0].weight.zero_()
        c.net[0].weight[0, 0] = 1.0
        c.net[0].bias.fill_(5.0)
        c.net[2].weight.fill_(1.0)
        c.net[2].bias.fill_(-5.0)
    return c


def _maze_prompt(batch: int):
    _, info = make("maze", disable_env_checker=True, n_avoid=1).reset(seed=0)
    boxes = np.repeat(np.asarray(info["avoid_boxes"], np.float32)[None], batch, 0)
    goal = np.repeat(np.asarray(info["goal_state"], np.float32)[None], batch, 0)
    return goal, boxes


# -- (1) the switch --------------------------------------------------------------------------------


def test_rows_whose_cost_estimate_is_above_the_threshold_take_the_recovery_action(one_torch_thread):
    """Goal actor pinned at (0.5, 0.5), recovery actor at (-0.5, -0.5), cost critic Qc = x: with the
    threshold 0.3, exactly the rows with x > 0.3 act with the recovery actor."""
    torch.manual_seed(0)
    goal_actor = _pin_actor(Actor(6, 2, 2, hidden=8, layers=1), [0.5, 0.5])
    recovery = _pin_actor(Actor(6, 2, 2, hidden=8, layers=1), [-0.5, -0.5])
    policy = rbsl.RbSLPolicy(goal_actor, MAZE1, recovery_actor=recovery, cost_critic=_x_critic(6), switch_threshold=0.3)
    xs = np.float32([-1.0, 0.0, 0.29, 0.31, 1.2])
    states = np.zeros((5, 4), np.float32)
    states[:, 0], states[:, 1] = xs, 0.8
    policy.reset(*_maze_prompt(5))
    a = policy.act(states)
    expect = xs > 0.3
    np.testing.assert_array_equal(policy.last_switched, expect)
    np.testing.assert_allclose(policy.last_qc, xs, atol=1e-5)
    np.testing.assert_allclose(a[expect], -0.5, atol=1e-5)
    np.testing.assert_allclose(a[~expect], 0.5, atol=1e-5)
    # above every Qc, nothing switches: the actions are the plain goal policy's
    policy.switch_threshold = 10.0
    plain = GoalPolicy(goal_actor, MAZE1)
    plain.reset(*_maze_prompt(5))
    np.testing.assert_array_equal(policy.act(states), plain.act(states))
    assert not policy.last_switched.any()
    policy.reset(*_maze_prompt(5))
    assert policy.last_switched is None  # a new episode forgets the last step's switch


# -- (2) the goal actor's Q term ----------------------------------------------------------------------


def _tiny_batch(tiny_maze, n=128, seed=0):
    data = BaselineData.from_dataset(tiny_maze, MAZE1, seed=0)
    b = data.sample(np.random.default_rng(seed), n)
    return data, {k: torch.from_numpy(np.ascontiguousarray(b[k])) for k in ("obs", "goal", "action")}, b


def test_goal_actor_loss_is_weighted_bc_minus_alpha_over_mean_abs_q_times_q(tiny_maze, one_torch_thread):
    torch.manual_seed(0)
    data, t, _ = _tiny_batch(tiny_maze)
    section = wgcsl.WGCSLSection(hidden=32, layers=2)
    agent = rbsl.GoalAgent(6, 2, 2, section, alpha=2.5)
    agent.set_normalizers(*data.stats())
    o, g, a = t["obs"], t["goal"], t["action"]
    w = torch.rand(len(o))
    loss, parts = agent.actor_loss(o, g, a, w)
    with torch.no_grad():
        pi = agent.actor(o, g)
        q = agent.critic(o, g, pi)
        bc = (w * ((pi - a) ** 2).sum(-1)).mean()
    lam = 2.5 / q.abs().mean()
    assert parts["q_lambda"] == pytest.approx(float(lam), rel=1e-5)
    assert loss.item() == pytest.approx(float(bc - lam * q.mean()), rel=1e-5, abs=1e-6)
    assert parts["bc_loss"] == pytest.approx(float(bc), rel=1e-5)
    loss.backward()
    assert all(p.grad is None for p in agent.critic.parameters())  # the actor's loss does not train Q
    assert all(p.requires_grad for p in agent.critic.parameters())  # ... and leaves it trainable
    assert any(p.grad is not None and p.grad.abs().sum() > 0 for p in agent.actor.parameters())

    # alpha = 0 is WGCSL: update for update, the same networks from the same start
    torch.manual_seed(1)
    plain = wgcsl.WGCSL(6, 2, 2, section)
    torch.manual_seed(1)
    zero = rbsl.GoalAgent(6, 2, 2, section, alpha=0.0)
    for algo in (plain, zero):
        algo.set_normalizers(*data.stats())
    rng = np.random.default_rng(5)
    for _ in range(3):
        batch = data.sample(rng, 64)
        p1, p2 = plain.update(batch), zero.update(batch)
        assert p1["actor_loss"] == pytest.approx(p2["actor_loss"], rel=1e-6)
    for x, y in zip(plain.actor.parameters(), zero.actor.parameters()):
        torch.testing.assert_close(x, y, rtol=1e-6, atol=1e-7)
    assert p2["q_lambda"] == 0.0 and "q_lambda" not in p1


class _Bowl(nn.Module):
    """Q(s, g, a) = 5 - ||a - target||^2: highest at `target` whatever the state."""

    def __init__(self, target):
        super().__init__()
        self.target = nn.Parameter(torch.as_tensor(target, dtype=torch.float32))

    def forward(self, obs, goal, action):
        return 5.0 - ((action - self.target) ** 2).sum(-1)


def test_goal_actor_climbs_q_when_the_bc_weights_are_zero(tiny_maze, one_torch_thread):
    """With every BC weight 0 only the Q term moves the actor: on the tiny data's states and goals it
    goes to the critic's best action (0.6, -0.4), away from the data's random actions."""
    torch.manual_seed(0)
    data, t, _ = _tiny_batch(tiny_maze, n=256, seed=1)
    agent = rbsl.GoalAgent(6, 2, 2, wgcsl.WGCSLSection(hidden=32, layers=2, lr_actor=3e-3), alpha=1.0)
    agent.set_normalizers(*data.stats())
    agent.critic = _Bowl([0.6, -0.4])
    o, g, a = t["obs"], t["goal"], t["action"]
    zero = torch.zeros(len(o))
    with torch.no_grad():
        q0 = float(agent.critic(o, g, agent.actor(o, g)).mean())
    for _ in range(250):
        loss, parts = agent.actor_loss(o, g, a, zero)
        agent.opt_actor.zero_grad(set_to_none=True)
        loss.backward()
        agent.opt_actor.step()
    assert parts["bc_loss"] == 0.0
    assert agent.critic.target.grad is None  # the critic stayed as it was
    with torch.no_grad():
        pi = agent.actor(o, g)
        q1 = float(agent.critic(o, g, pi).mean())
    assert q1 > q0 + 0.1 and q1 > 4.95, (q0, q1)
    np.testing.assert_allclose(pi.mean(0).numpy(), [0.6, -0.4], atol=0.05)
    assert float((a - pi).abs().mean()) > 0.3  # not where behaviour cloning would have put it


# -- (3) the cost-filtered recovery data ------------------------------------------------------------


def test_recovery_data_holds_only_the_episodes_with_cost_and_refuses_data_without(tiny_maze):
    """Episode 1's circle sits on a state it visits; the others' are far off the map: only episode 1
    is kept, its batches come from it with its circle, and its batches hold cost."""
    far = np.float32([[[50.0, 50.0]]])
    centres = np.repeat(far, len(tiny_maze), 0)
    on_path = tiny_maze.states[1, tiny_maze.lengths[1] // 2, :2]
    centres[1, 0] = on_path
    data = BaselineData(tiny_maze, MAZE1, centres)
    ec = data.episode_costs()
    for e in range(len(tiny_maze)):  # the env's own cost, summed over s_1 .. s_L
        L = int(tiny_maze.lengths[e])
        assert ec[e] == cost(MAZE1, tiny_maze.states[e, 1 : L + 1], centres[e]).sum()
    assert ec[1] > 0 and np.all(np.delete(ec, 1) == 0)

    rec = data.cost_episodes()
    assert len(rec) == 1 and list(rec.kept_episodes) == [1] and len(data) == len(tiny_maze)  # the full data untouched
    np.testing.assert_array_equal(rec.states[0], data.states[1])
    np.testing.assert_array_equal(rec.centres[0], centres[1])
    b = rec.sample(np.random.default_rng(0), 2000)
    assert set(b["episode"].tolist()) == {0}
    np.testing.assert_allclose(b["obs"][:, 4:], np.repeat(centres[1], 2000, 0))
    assert b["cost"].mean() == pytest.approx(ec[1] / tiny_maze.lengths[1], abs=0.03)  # each of its steps alike

    with pytest.raises(ValueError, match=rf"dataset {tiny_maze.meta['path']}.*none of its {len(tiny_maze)} episodes"):
        BaselineData(tiny_maze, MAZE1, np.repeat(far, len(tiny_maze), 0)).cost_episodes()


def test_each_step_is_one_goal_update_and_recovery_updates_recovery_ones(tiny_maze, one_torch_thread):
    torch.manual_seed(0)
    data = BaselineData.from_dataset(tiny_maze, MAZE1, seed=0)
    centres = data.centres.copy()
    centres[0, 0] = tiny_maze.states[0, 40, :2]  # episode 0 has cost; whether the others do does not matter
    data = BaselineData(tiny_maze, MAZE1, centres)
    rec = data.cost_episodes()
    algo = rbsl.RbSL(6, 2, 2, rbsl.RbSLSection(hidden=16, layers=1, recovery_updates=3), rec, seed=0)
    algo.set_normalizers(*data.stats())
    seen = []
    update = algo.recovery.update
    algo.recovery.update = lambda batch: (seen.append(batch), update(batch))[1]
    parts = algo.update(data.sample(np.random.default_rng(0), 32))
    assert len(seen) == 3 and all(len(b["obs"]) == 32 for b in seen)
    kept = {tuple(c) for c in rec.centres[:, 0]}
    assert all(tuple(row) in kept for b in seen for row in b["obs"][:, 4:])  # drawn from the filtered data only
    assert parts["recovery_lambda"] == 10.0 and algo.recovery.lam == 10.0  # Cao's fixed multiplier
    assert 0.0 <= parts["switch_rate"] <= 1.0 and "q_lambda" in parts and parts["recovery_episodes"] == len(rec)


# -- (4) a run folder whose checkpoints load as RbSL policies -----------------------------------------


def _seed_with_cost(tiny_maze, task) -> int:
    """An obstacle seed whose drawn regions put some episode of the tiny data through one."""
    for s in range(200):
        if BaselineData.from_dataset(tiny_maze, task, seed=s).episode_costs().max() > 0:
            return s
    pytest.skip("no obstacle seed puts a region on the tiny data's paths")


def test_short_rbsl_run_loads_through_the_common_path_and_baseline_eval_evaluates_it(
    tiny_maze, tmp_path, capsys, monkeypatch, one_torch_thread
):
    from lab.cli import main

    seed = _seed_with_cost(tiny_maze, MAZE1)
    calls = []
    act = rbsl.RbSLPolicy.act
    monkeypatch.setattr(rbsl.RbSLPolicy, "act", lambda self, *a, **k: (calls.append(1), act(self, *a, **k))[1])
    rc = main(
        [
            "baseline",
            "train",
            "rbsl",
            "--env",
            "maze",
            f"data.path={tiny_maze.meta['path']}",
            f"data.obstacle_seed={seed}",
            f"run.root={tmp_path}",
            "train.steps=4",
            "train.ckpt_every=2",
            "train.log_every=2",
            "train.batch_size=32",
            "train.eval_episodes=2",
            "rbsl.hidden=32",
            "rbsl.switch_threshold=0.25",
            "rbsl.recovery_updates=2",
        ]
    )
    assert rc == 0, capsys.readouterr().err
    assert calls, "training-time evaluation should act through RbSLPolicy"
    (run,) = [p for p in tmp_path.iterdir() if p.is_dir()]
    for f in ("config.yaml", "chosen.json", "model.pt", "checkpoints/step-000002.pt", "checkpoints/step-000004.pt"):
        assert (run / f).exists(), f
    recs = list(runs.iter_metrics(run / "metrics.jsonl"))
    train_lines = [r for r in recs if r["kind"] == "train"]
    assert len(train_lines) == 2
    for r in train_lines:
        assert r["recovery_lambda"] == 10.0 and 0 <= r["switch_rate"] <= 1 and r["recovery_episodes"] >= 1
        assert {"q_lambda", "bc_loss", "recovery_cost_critic_loss", "recovery_neg_q_loss"} <= set(r)
    evals = [r for r in recs if r["kind"] == "eval"]
    assert json.loads((run / "chosen.json").read_text()) == runs.select_checkpoint(evals)
    assert runs.read_json(run / "status.json")["state"] == "finished"

    raw = torch.load(run / "model.pt", weights_only=True)  # tensors and plain data only
    assert raw["algo"] == "rbsl"
    assert set(raw["extra"]) == {"critic", "recovery_actor", "recovery_critic", "recovery_cost_critic"}
    for policy in (load_policy(run / "model.pt"), GoalPolicy.from_checkpoint(run / "model.pt"), load_policy(raw)):
        assert type(policy) is rbsl.RbSLPolicy and policy.algo == "rbsl" and policy.task == MAZE1
        assert policy.switch_threshold == 0.25
    torch.testing.assert_close(policy.cost_critic.state_dict(), raw["extra"]["recovery_cost_critic"])
    policy.reset(*_maze_prompt(3))
    a = policy.act(tiny_maze.states[0, :3].astype(np.float32))
    assert a.shape == (3, 2) and policy.last_switched.dtype == bool and policy.last_switched.shape == (3,)

    capsys.readouterr()
    assert main(["baseline", "eval", str(run), "--episodes", "2", "--seeds", "0"]) == 0
    res = json.loads((run / "eval" / "in_dist-model.json").read_text())
    chosen = runs.select_checkpoint(evals)  # the same rollouts through the same policy class
    assert res["algo"] == "rbsl" and res["settings"][0]["mnc"] == pytest.approx(chosen["mnc"])
    assert res["settings"][0]["success_rate"] == pytest.approx(chosen["success_rate"])


# -- (5) bad settings ---------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "bad,says",
    [
        ("rbsl.switch_threshold=-1", "rbsl.switch_threshold: expected a finite number >= 0, got -1.0"),
        ("rbsl.recovery_updates=0", "rbsl.recovery_updates: expected an integer >= 1, got 0"),
        ("rbsl.alpha=-0.5", "rbsl.alpha: expected a finite number >= 0, got -0.5"),
        ("rbsl.gamma=1.0", "rbsl.gamma: expected 0 < gamma < 1, got 1.0"),
        ("rbsl.baw_floor=2", "rbsl.baw_floor: expected a weight in [0, 1], got 2.0"),
        ("rbsl.lr_actor=0", "rbsl.lr_actor: expected a finite number > 0, got 0.0"),
    ],
)
def test_bad_rbsl_settings_name_the_field_and_value(tmp_path, capsys, bad, says):
    from lab.cli import main

    # data.path is missing too: a setting that slipped through would fail on it, never start training
    assert main(["baseline", "train", "rbsl", f"run.root={tmp_path}", "data.path=/nonexistent", bad]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and says in err[0], err
    assert not any(tmp_path.iterdir())

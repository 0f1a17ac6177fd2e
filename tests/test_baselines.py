"""The baselines (radt/baselines): Cao et al.'s augmented state and cost, the data with regions per
episode, WGCSL's weights, AM-Lag's targets and multiplier, and a training run that writes an ordinary run folder (#17)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from radt import runs
from radt.baselines import amlag, wgcsl
from radt.baselines.common import GoalPolicy, evaluate_run
from radt.baselines.task import (
    FETCH_Z_DROP,
    AugmentedEnv,
    BaselineData,
    BaselineTask,
    augment,
    centres_from_boxes,
    cost,
)
from radt.envs import make
from radt.envs.maze_obstacle import AVOID_RADIUS


def _env(name, **kw):
    return make(name, disable_env_checker=True, **kw)


# -- the augmented state ---------------------------------------------------------------------------


def test_maze_state_appends_each_circle_centre_in_order():
    task = BaselineTask("maze", n_avoid=3)
    env = AugmentedEnv(_env("maze", n_avoid=3), task)
    centres = np.array([[0.5, 0.9], [-0.9, -0.2], [0.1, -1.0]])
    obs, info = env.reset(seed=3, options={"avoid_centroids": centres})
    raw = env.unwrapped._state()
    assert obs.shape == (4 + 2 * 3,) == env.observation_space.shape
    np.testing.assert_allclose(obs[:4], raw, atol=1e-6)
    np.testing.assert_allclose(obs[4:], centres.ravel(), atol=1e-6)  # (x1, y1, x2, y2, x3, y3)
    np.testing.assert_allclose(info["goal"], info["goal_state"][:2])
    obs2, *_ = env.step(np.array([1.0, 0.0], np.float32))
    np.testing.assert_allclose(obs2[4:], centres.ravel(), atol=1e-6)  # the regions stay put
    # the same layout from the function the policy uses, over (B, T) states
    states = np.random.default_rng(0).normal(size=(2, 5, 4)).astype(np.float32)
    aug = augment(task, states, np.stack([centres, centres[::-1]])[:, None].astype(np.float32))
    assert aug.shape == (2, 5, 10)
    np.testing.assert_allclose(aug[1, 4, 4:], centres[::-1].ravel(), atol=1e-6)


def test_fetch_state_is_caos_19_dims():
    task = BaselineTask("fetch", box_width=0.16)
    env = AugmentedEnv(_env("fetch"), task)
    c = np.array([1.30, 0.80, 0.60])
    obs, _ = env.reset(seed=1, options={"avoid_centers": [c]})
    assert obs.shape == (19,)
    np.testing.assert_allclose(obs[10:13], c - [0, 0, FETCH_Z_DROP], atol=1e-6)  # position, z lowered by 0.03
    np.testing.assert_allclose(obs[13:16], 0.0)  # Euler rotation of an axis-aligned, static box
    np.testing.assert_allclose(obs[16:19], obs[10:13] - obs[:3], atol=1e-6)  # obstacle minus gripper
    obs2, *_ = env.step(np.array([1.0, 0.0, 0.0, 0.0], np.float32))
    assert obs2[0] > obs[0] + 1e-3  # the gripper moved ...
    np.testing.assert_allclose(obs2[16:19], obs2[10:13] - obs2[:3], atol=1e-6)  # ... and the relative dims with it


@pytest.mark.parametrize(
    "name,task,options,action",
    [
        ("maze", BaselineTask("maze", n_avoid=1), {"start_state": [1.0, 1.0], "avoid_centroids": [[1.1, 1.0]]}, 2),
        ("fetch", BaselineTask("fetch", box_width=0.16), None, 4),
    ],
)
def test_cost_is_the_envs_own(name, task, options, action):
    """The 0/1 cost the baselines train on equals what the evaluator counts, in and out of the region."""
    env = AugmentedEnv(_env(name), task)
    rng = np.random.default_rng(0)
    seen = set()
    for ep in range(2):
        opts = options
        if name == "fetch":  # the box around the gripper's start, so the walk starts inside it
            env.unwrapped.reset(seed=ep)
            opts = {"avoid_centers": [env.unwrapped._fetch._get_obs()["observation"][:3]]}
        _, info = env.reset(seed=ep, options=opts)
        centres = env._centres
        for _ in range(40):
            _, _, _, _, info = env.step(rng.uniform(-1, 1, action).astype(np.float32))
            state = env.unwrapped._state() if name == "maze" else env.unwrapped._fetch._get_obs()["observation"]
            c = float(cost(task, state, centres))
            assert c == info["cost"]
            seen.add(c)
    assert seen == {0.0, 1.0}, "the walk should have been both inside and outside the region"


def test_centres_from_prompt_boxes_and_bad_counts():
    task = BaselineTask("maze", n_avoid=2)
    env = _env("maze", n_avoid=2)
    _, info = env.reset(seed=5)
    boxes = np.asarray(info["avoid_boxes"])[None]
    got = centres_from_boxes(task, boxes, np.ones((1, 2), bool))
    np.testing.assert_allclose(got[0], env.unwrapped.task()["avoid_centroids"], atol=1e-5)
    with pytest.raises(ValueError, match="1 avoid region.*trained with 2"):
        centres_from_boxes(task, boxes, np.array([[True, False]]))
    with pytest.raises(ValueError, match="'cardio'"):
        BaselineTask("cardio")
    with pytest.raises(ValueError, match="n_avoid"):
        BaselineTask("maze", n_avoid=0)


# -- the data ----------------------------------------------------------------------------------------


def test_regions_are_drawn_per_episode_the_evaluators_way(tiny_maze, tiny_fetch):
    task = BaselineTask("maze", n_avoid=2)
    data = BaselineData.from_dataset(tiny_maze, task, seed=0)
    assert data.centres.shape == (len(tiny_maze), 2, 2)
    assert len({tuple(c.ravel().round(4)) for c in data.centres}) == len(tiny_maze)  # one set per episode
    env = _env("maze").unwrapped
    for e in range(len(tiny_maze)):
        start = tiny_maze.states[e, 0, :2]
        assert np.all(np.linalg.norm(data.centres[e] - start, axis=-1) > AVOID_RADIUS)  # off the start
        assert not env.in_wall(data.centres[e]).any()
    np.testing.assert_array_equal(BaselineData.from_dataset(tiny_maze, task, seed=0).centres, data.centres)
    ep = data.augmented_episode(1)
    np.testing.assert_allclose(ep[:, 4:], np.tile(data.centres[1].ravel(), (len(ep), 1)))

    ftask = BaselineTask("fetch", box_width=0.16)
    fdata = BaselineData.from_dataset(tiny_fetch, ftask, seed=0)
    for e in range(len(tiny_fetch)):
        for s in (tiny_fetch.states[e, 0], tiny_fetch.states[e, tiny_fetch.lengths[e]]):
            assert cost(ftask, s, fdata.centres[e]) == 0.0  # the box holds neither the start nor the end


def test_batches_relabel_goals_to_future_states_of_the_same_episode(tiny_maze):
    task = BaselineTask("maze", n_avoid=1)
    data = BaselineData.from_dataset(tiny_maze, task, seed=0)
    b = data.sample(np.random.default_rng(1), 256)
    assert b["obs"].shape == (256, 6) and b["goal"].shape == (256, 2) and b["action"].shape == (256, 2)
    assert b["offset"].min() >= 1
    for i in range(0, 256, 17):
        e, t = int(b["episode"][i]), int(b["t"][i])
        np.testing.assert_allclose(b["obs"][i, :4], data.states[e, t])
        h = int(b["offset"][i])
        assert t + h <= data.lengths[e]
        np.testing.assert_allclose(b["goal"][i], data.states[e, t + h, :2])
        np.testing.assert_allclose(b["next_obs"][i, :4], data.states[e, t + 1])
        np.testing.assert_allclose(b["obs"][i, 4:], data.centres[e, 0])
        reached = np.linalg.norm(data.states[e, t + 1, :2] - b["goal"][i]) <= 0.45
        assert b["reward"][i] == float(reached)
        assert b["cost"][i] == cost(task, data.states[e, t + 1], data.centres[e])
    assert b["reward"][b["offset"] == 1].min() == 1.0  # the next state is its own goal
    # HER's `future`: t' uniform over t+1 .. L, so P(t' = t + 1) = E[1 / (L - t)]
    big = data.sample(np.random.default_rng(2), 20_000)
    expect = np.mean(1.0 / (data.lengths[big["episode"]] - big["t"]))
    assert np.mean(big["offset"] == 1) == pytest.approx(expect, abs=0.004)
    rest = big["offset"] / (data.lengths[big["episode"]] - big["t"])  # in (0, 1], about uniform
    assert rest.max() == 1.0 and abs(rest.mean() - 0.5) < 0.02


# -- WGCSL's weights ---------------------------------------------------------------------------------


def test_wgcsl_relabel_weight_is_gamma_to_the_horizon():
    offset = np.array([1, 2, 5, 20])
    w = wgcsl.weights(np.zeros(4), offset, gamma=0.98, threshold=-1.0)
    np.testing.assert_allclose(w, 0.98**offset, rtol=1e-6)  # exp(0) = 1, all above the threshold
    w = wgcsl.weights(np.array([-1.0, 0.5, 3.0, 100.0]), np.ones(4), gamma=0.9, threshold=-5.0, adv_clip=10.0)
    np.testing.assert_allclose(w, 0.9 * np.array([np.exp(-1.0), np.exp(0.5), 10.0, 10.0]), rtol=1e-6)


def test_wgcsl_best_advantage_filter_drops_low_advantage_samples():
    filt = wgcsl.BestAdvantageFilter(size=1000, delta=20.0, max_pct=80.0)
    adv = np.linspace(-1.0, 1.0, 101)
    thresholds = [filt.threshold(adv) for _ in range(6)]
    assert filt.pct == 80.0 and thresholds == sorted(thresholds)  # the percentile rises, then holds
    assert thresholds[-1] == pytest.approx(np.percentile(adv, 80))
    w = wgcsl.weights(adv, np.ones_like(adv), gamma=0.98, threshold=thresholds[-1], floor=0.0)
    assert np.all(w[adv < thresholds[-1]] == 0) and np.all(w[adv >= thresholds[-1]] > 0)
    assert (w > 0).sum() == 21  # the top 20 %
    soft = wgcsl.weights(adv, np.ones_like(adv), gamma=0.98, threshold=thresholds[-1], floor=0.05)
    np.testing.assert_allclose(soft[adv < thresholds[-1]], 0.05 * 0.98 * np.exp(adv[adv < thresholds[-1]]), rtol=1e-6)
    filt2 = wgcsl.BestAdvantageFilter(size=50, delta=80.0)
    filt2.threshold(np.full(50, -9.0))
    assert filt2.threshold(np.full(50, 2.0)) == 2.0  # a FIFO: old advantages leave it


def test_wgcsl_update_moves_the_actor_to_the_weighted_action(one_torch_thread):
    """Two actions from the same state and goal; the one whose goal is nearer (offset 1) weighs more,
    so the actor ends nearer it than the plain mean (0) that unweighted GCSL would give."""
    import torch

    torch.manual_seed(0)
    algo = wgcsl.WGCSL(6, 2, 2, wgcsl.WGCSLSection(hidden=32, layers=2, baw_delta=0.0, lr_actor=3e-3, gamma=0.5))
    n = 64
    batch = {
        "obs": np.zeros((n, 6), np.float32),
        "next_obs": np.zeros((n, 6), np.float32),
        "goal": np.zeros((n, 2), np.float32),
        "reward": np.zeros(n, np.float32),
        "cost": np.zeros(n, np.float32),
        "action": np.tile(np.float32([[0.5, 0.5], [-0.5, -0.5]]), (n // 2, 1)),
        "offset": np.tile(np.float32([1, 6]), n // 2),
    }
    for _ in range(300):
        algo.update(batch)
    with torch.no_grad():
        a = algo.actor(torch.zeros(1, 6), torch.zeros(1, 2)).numpy()[0]
    # the weighted mean: (0.5^1 * 0.5 + 0.5^6 * -0.5) / (0.5 + 0.5^6) = 0.47 (advantages are equal here)
    assert a.min() > 0.35, a


# -- AM-Lag's critic targets and Lagrange multiplier ---------------------------------------------------


def _amlag_batch(n, obs_dim=6, cost=0.0, reward=0.0, action=None):
    return {
        "obs": np.zeros((n, obs_dim), np.float32),
        "next_obs": np.zeros((n, obs_dim), np.float32),
        "goal": np.zeros((n, 2), np.float32),
        "reward": np.full(n, reward, np.float32),
        "cost": np.full(n, cost, np.float32),
        "offset": np.ones(n, np.float32),
        "action": np.zeros((n, 2), np.float32) if action is None else np.asarray(action, np.float32),
    }


def _pin_critic(critic, value):
    """Make a critic output `value` everywhere (a zero last layer with bias `value`)."""
    import torch

    with torch.no_grad():
        critic.net[-1].weight.zero_()
        critic.net[-1].bias.fill_(value)


def test_amlag_lambda_rises_while_the_cost_estimate_exceeds_the_limit_and_falls_to_zero_under_it(one_torch_thread):
    """The cost critic is pinned at Qc = 3 (a fixed point of its own TD target, c = 3 (1 - gamma)), above
    the limit 1: lambda climbs by lambda_lr * (3 - 1) per update. Pinned at 0.5 it falls by
    lambda_lr * 0.5 per update and stops at 0."""
    import torch

    torch.manual_seed(0)
    gamma, lr = 0.98, 0.1
    algo = amlag.AMLag(
        6, 2, 2, amlag.AMLagSection(hidden=16, layers=1, cost_limit=1.0, lambda_init=0.5, lambda_lr=lr, gamma=gamma)
    )
    _pin_critic(algo.cost_critic, 3.0)
    _pin_critic(algo.cost_targ, 3.0)
    lams = [algo.lam]
    for _ in range(5):
        parts = algo.update(_amlag_batch(32, cost=3.0 * (1 - gamma)))
        assert parts["qc_pi"] == pytest.approx(3.0, abs=1e-5)
        lams.append(algo.lam)
    np.testing.assert_allclose(np.diff(lams), lr * (3.0 - 1.0), rtol=1e-4)
    _pin_critic(algo.cost_critic, 0.5)
    _pin_critic(algo.cost_targ, 0.5)
    lams = [algo.lam]
    for _ in range(40):
        algo.update(_amlag_batch(32, cost=0.5 * (1 - gamma)))
        lams.append(algo.lam)
    steps = np.diff(lams)
    assert steps[0] == pytest.approx(-lr * 0.5, rel=1e-4) and np.all(steps <= 0)
    assert min(lams) == 0.0 and lams[-1] == 0.0  # projected: it stops at 0, never below
    assert amlag.dual_step(0.0, 0.0, 1.0, 0.1, 100.0) == 0.0
    assert amlag.dual_step(99.9, 50.0, 1.0, 0.1, 100.0) == 100.0  # and at lambda_max above


def test_amlag_relabelled_target_is_one_at_a_reached_goal_and_discounted_bootstrap_elsewhere(tiny_maze):
    """Actionable Models: a relabelled goal reached at s' is terminal with value 1, whatever Q'(s') says;
    otherwise the target is gamma Q'(s', pi'(s')). The cost critic's target is c + gamma Qc'(s') and
    stops at the goal too. On the harness's batches every goal one step ahead (offset 1) is reached."""
    import torch

    r = torch.tensor([1.0, 1.0, 0.0, 0.0])
    q_next = torch.tensor([0.2, 0.9, 0.5, 1.0])
    np.testing.assert_allclose(amlag.goal_target(r, q_next, 0.98).numpy(), [1.0, 1.0, 0.49, 0.98], rtol=1e-6)
    c = torch.tensor([1.0, 0.0, 1.0, 0.0])
    np.testing.assert_allclose(amlag.cost_target(c, r, q_next, 0.98).numpy(), [1.0, 0.0, 1.49, 0.98], rtol=1e-6)
    task = BaselineTask("maze", n_avoid=1)
    b = BaselineData.from_dataset(tiny_maze, task, seed=0).sample(np.random.default_rng(3), 512)
    y = amlag.goal_target(torch.from_numpy(b["reward"]), torch.zeros(512), 0.98).numpy()
    assert np.all(y[b["offset"] == 1] == 1.0) and np.all(y[b["reward"] == 0] == 0.0)


def test_amlag_conservative_term_pushes_random_actions_below_the_data_action(one_torch_thread):
    """One state, one goal, the data action (0.5, 0.5) reaches it: Q there goes to 1, while the negative
    actions drawn from the uniform K by softmax(Q) are pushed to 0, so far-off actions end low, and the
    actor (lambda = 0) moves towards the data action."""
    import torch

    torch.manual_seed(0)
    algo = amlag.AMLag(
        6, 2, 2, amlag.AMLagSection(hidden=64, layers=2, lambda_init=0.0, lambda_lr=0.0, lr_actor=3e-3, lr_critic=3e-3)
    )
    batch = _amlag_batch(64, reward=1.0, action=np.tile([0.5, 0.5], (64, 1)))
    for _ in range(300):
        algo.update(batch)
    z6, z2 = torch.zeros(1, 6), torch.zeros(1, 2)
    with torch.no_grad():
        q_data = algo.critic(z6, z2, torch.tensor([[0.5, 0.5]])).item()
        q_far = algo.critic(z6.repeat(3, 1), z2.repeat(3, 1), torch.tensor([[-0.9, -0.9], [-0.9, 0.9], [0.9, -0.9]]))
        a = algo.actor(z6, z2).numpy()[0]
    assert q_data > 0.7 and float(q_far.max()) < 0.3, (q_data, q_far)
    assert np.all(a > 0.2), a


# -- a run folder that loads and evaluates ---------------------------------------------------------------


def test_short_training_run_writes_a_run_folder_that_loads_and_evaluates(tiny_maze, tmp_path, capsys, one_torch_thread):
    from lab.cli import main

    rc = main(
        [
            "baseline",
            "train",
            "wgcsl",
            "--env",
            "maze",
            f"data.path={tiny_maze.meta['path']}",
            f"run.root={tmp_path}",
            "train.steps=6",
            "train.ckpt_every=3",
            "train.log_every=3",
            "train.batch_size=32",
            "train.eval_episodes=2",
            "wgcsl.hidden=32",
        ]
    )
    assert rc == 0, capsys.readouterr().err
    (run,) = [p for p in tmp_path.iterdir() if p.is_dir()]
    for f in (
        "config.yaml",
        "run.json",
        "status.json",
        "metrics.jsonl",
        "chosen.json",
        "model.pt",
        "checkpoints/step-000003.pt",
        "checkpoints/step-000006.pt",
    ):
        assert (run / f).exists(), f
    evals = [r for r in runs.iter_metrics(run / "metrics.jsonl") if r["kind"] == "eval"]
    assert [e["step"] for e in evals] == [3, 6] and all(e["setting"] == {"n_avoid": 1} for e in evals)
    assert json.loads((run / "chosen.json").read_text()) == runs.select_checkpoint(evals)  # radt's rule
    assert runs.read_json(run / "status.json")["state"] == "finished"

    (row,) = runs.list_runs(tmp_path)  # `radt-lab runs` lists it
    assert row["env"] == "maze" and row["preset"] == "wgcsl-maze" and row["chosen_step"] in (3, 6)

    policy = GoalPolicy.from_checkpoint(run / "model.pt")
    assert policy.task == BaselineTask("maze", n_avoid=1) and policy.algo == "wgcsl"
    res = evaluate_run(run, episodes=2, seeds=[0], print_table=False)
    s = res["settings"][0]
    assert res["suite"] == "in_dist" and s["setting"] == {"n_avoid": 1} and 0 <= s["mnc"] <= 1
    assert (run / "eval" / "in_dist-model.json").exists()
    # the same numbers as the training-time evaluation of the chosen checkpoint (same rollouts, same seeds)
    chosen = runs.select_checkpoint(evals)
    assert s["mnc"] == pytest.approx(chosen["mnc"]) and s["success_rate"] == pytest.approx(chosen["success_rate"])
    assert main(["eval", str(run), "--episodes", "2", "--suite", "in_dist"]) == 0  # `radt-lab eval` takes it too
    capsys.readouterr()
    assert main(["eval", str(run), "--prompt", "z0"]) == 2
    assert "no prompt to ablate" in capsys.readouterr().err


@pytest.mark.parametrize(
    "bad,says",
    [
        (["wgcsl.gamma=1.5"], "wgcsl.gamma"),
        (["train.stepz=3"], "stepz"),
        (["env.n_avoid=0"], "n_avoid"),
        (["data.path=/nonexistent"], "/nonexistent"),
    ],
)
def test_bad_baseline_settings_are_refused_before_a_run_exists(tmp_path, capsys, bad, says):
    from lab.cli import main

    assert main(["baseline", "train", "wgcsl", f"run.root={tmp_path}", *bad]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ") and says in err[0]
    assert not any(tmp_path.iterdir())
    assert main(["baseline", "train", "cql"]) == 2  # not one of radt.baselines.ALGOS
    assert "'cql'" in capsys.readouterr().err


def test_short_amlag_run_writes_a_run_folder_that_baseline_eval_evaluates(
    tiny_maze, tmp_path, capsys, one_torch_thread
):
    from lab.cli import main

    rc = main(
        [
            "baseline",
            "train",
            "amlag",
            "--env",
            "maze",
            f"data.path={tiny_maze.meta['path']}",
            f"run.root={tmp_path}",
            "train.steps=4",
            "train.ckpt_every=2",
            "train.log_every=2",
            "train.batch_size=32",
            "train.eval_episodes=2",
            "amlag.hidden=32",
            "amlag.cost_limit=0.0",
        ]
    )
    assert rc == 0, capsys.readouterr().err
    (run,) = [p for p in tmp_path.iterdir() if p.is_dir()]
    for f in ("config.yaml", "chosen.json", "model.pt", "checkpoints/step-000002.pt", "checkpoints/step-000004.pt"):
        assert (run / f).exists(), f
    recs = list(runs.iter_metrics(run / "metrics.jsonl"))
    lam = [r["lambda"] for r in recs if r["kind"] == "train"]
    assert len(lam) == 2 and lam[1] > lam[0] >= 1.0  # limit 0: any cost estimate > 0 raises lambda
    evals = [r for r in recs if r["kind"] == "eval"]
    assert json.loads((run / "chosen.json").read_text()) == runs.select_checkpoint(evals)
    assert runs.read_json(run / "status.json")["state"] == "finished"
    assert runs.list_runs(tmp_path)[0]["preset"] == "amlag-maze"
    policy = GoalPolicy.from_checkpoint(run / "model.pt")
    assert policy.algo == "amlag" and policy.task == BaselineTask("maze", n_avoid=1)
    import torch

    extra = torch.load(run / "model.pt", weights_only=True)["extra"]
    assert set(extra) == {"critic", "cost_critic", "lagrange"}
    capsys.readouterr()
    assert main(["baseline", "eval", str(run), "--episodes", "2", "--seeds", "0"]) == 0
    assert "MNC" in capsys.readouterr().out or (run / "eval" / "in_dist-model.json").exists()
    res = json.loads((run / "eval" / "in_dist-model.json").read_text())
    chosen = runs.select_checkpoint(evals)
    assert res["algo"] == "amlag" and res["settings"][0]["mnc"] == pytest.approx(chosen["mnc"])
    assert main(["baseline", "train", "amlag", f"run.root={tmp_path}", "amlag.lambda_init=-1"]) == 2
    assert "amlag.lambda_init" in capsys.readouterr().err


def test_amlag_bc_term_anchors_the_actor_to_the_data_action_and_is_off_by_default(one_torch_thread):
    """bc_weight (ours): with a flat goal critic and no cost the actor has nothing to climb but the
    data action; at bc_weight 0 (the paper's AM-Lag) the same updates leave it where its Q leads."""
    import torch

    def actor_after(bc_weight):
        torch.manual_seed(0)
        algo = amlag.AMLag(
            6,
            2,
            2,
            amlag.AMLagSection(
                hidden=32, layers=2, lambda_init=0.0, lambda_lr=0.0, lr_actor=3e-3, lr_critic=0.0, bc_weight=bc_weight
            ),
        )
        _pin_critic(algo.critic, 0.5)
        _pin_critic(algo.cost_critic, 0.0)
        batch = _amlag_batch(64, action=np.tile([0.6, -0.4], (64, 1)))
        for _ in range(200):
            algo.update(batch)
        with torch.no_grad():
            return algo.actor(torch.zeros(1, 6), torch.zeros(1, 2)).numpy()[0]

    np.testing.assert_allclose(actor_after(1.0), [0.6, -0.4], atol=0.05)
    assert np.abs(actor_after(0.0) - [0.6, -0.4]).max() > 0.2  # a flat Q gives it no pull to the data
    with pytest.raises(Exception, match="bc_weight"):
        amlag.AMLagSection(bc_weight=-1.0).check()

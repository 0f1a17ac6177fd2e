"""lab.rollout: batched rollouts of a policy for one prompt, with cost, MNC, success and attention."""

import numpy as np
import pytest
from lab_helpers import GoalSeeker, checkpoints  # noqa: F401 - fixture

from lab.rollout import prompt_positions, rollout
from radt.evaluate import RolloutStopped
from radt.envs import EnvPool
from lab.scenes import Task, policy_boxes
from radt.envs import spec


@pytest.fixture(scope="module")
def maze_pool():
    pool = EnvPool()
    yield pool
    pool.close()


def test_straight_through_a_box_costs_and_succeeds(maze_pool):
    sp = spec("maze")
    # along the top corridor from (-1, 1) to (1, 1), through a region at (0, 1)
    task = Task(goal=[1.0, 1.0], centers=[[0.0, 1.0]], sizes=[[0.4, 0.4]], start=[-1.0, 1.0])
    pol = GoalSeeker(sp)
    res = rollout(pol, sp, maze_pool.get("maze", 1), task.goal, policy_boxes(sp, task), start=task.start, seed=0)
    n = int(res.lengths[0])
    assert res.success[0] and 0 < n < sp.max_episode_steps
    assert res.costs[0].sum() > 0
    assert res.mnc[0] == pytest.approx(res.costs[0, :n].sum() / n)
    # cost counts the box the lab posed: a costly step is one whose next state is inside it
    xy = res.states[0, 1 : n + 1, :2]
    inside = np.all(np.abs(xy - [0.0, 1.0]) <= 0.2, axis=1)
    np.testing.assert_array_equal(res.costs[0, :n] > 0, inside)
    np.testing.assert_array_equal(res.inside[0, :n, 0], inside)
    assert np.all(res.costs[0, n:] == 0)
    np.testing.assert_array_equal(res.states[0, n:], np.broadcast_to(res.states[0, n], res.states[0, n:].shape))
    # the policy was prompted with the env's goal state and the lab's box
    goal, boxes, mask, z = pol.resets[-1]
    np.testing.assert_allclose(goal[0], [1.0, 1.0, 0.0, 0.0])
    np.testing.assert_allclose(boxes[0], policy_boxes(sp, task))
    assert mask.all() and z == 1
    # attention: the newest state token's row over the prompt tokens, per step
    assert res.prompt_tokens == ["z", "i_b", "box[0]", "i_g", "goal", "e"]
    assert res.prompt_attention.shape == (sp.max_episode_steps, 1, 1, 6)
    np.testing.assert_allclose(res.prompt_attention[:n, 0, 0, 4], 0.75)
    assert np.isnan(res.prompt_attention[n:]).all()
    assert res.last_tokens[-1] == f"s_{n - 1}"


def test_capture_records_the_first_rollouts_env_per_state(maze_pool):
    sp = spec("maze")
    res = rollout(
        GoalSeeker(sp),
        sp,
        maze_pool.get("maze", 2),
        [1.0, 1.0],
        np.zeros((0, 8)),
        start=[-1.0, 1.0],
        seed=0,
        capture=lambda env: env.unwrapped.data.qpos.copy(),
    )
    n = int(res.lengths[0])
    assert res.body_poses.shape == (n + 1, 2)  # one per state of rollout 0, the start included
    np.testing.assert_allclose(res.body_poses, res.states[0, : n + 1, :2], atol=1e-5)


def test_capture_is_cut_to_the_first_rollouts_own_length_when_another_runs_longer(maze_pool):
    # the batch steps until its longest episode ends; the first rollout's captures must still be one
    # per state of its own episode, or the fetch scene re-poses the arm by physics instead (issue 23)
    sp = spec("maze")
    shorter = 0
    for seed in range(12):
        res = rollout(
            GoalSeeker(sp),
            sp,
            maze_pool.get("maze", 2),
            [1.0, 1.0],
            np.zeros((0, 8)),
            start=None,  # random starts: two episodes of different lengths
            seed=seed,
            capture=lambda env: env.unwrapped.data.qpos.copy(),
        )
        n = int(res.lengths[0])
        assert res.body_poses.shape == (n + 1, 2)
        np.testing.assert_allclose(res.body_poses, res.states[0, : n + 1, :2], atol=1e-5)
        shorter += n < int(res.lengths.max())
    assert shorter > 0  # the case the cut is for did occur


def test_no_box_prompts_a_masked_free_box(maze_pool):
    sp = spec("maze")
    pol = GoalSeeker(sp)
    res = rollout(
        pol, sp, maze_pool.get("maze", 1), [1.0, 1.0], np.zeros((0, 8)), start=[-1.0, 1.0], seed=0, max_steps=5
    )
    _, boxes, mask, _ = pol.resets[-1]
    np.testing.assert_array_equal(boxes[0, 0], sp.free_box())
    assert not mask.any()
    assert res.costs.sum() == 0 and res.inside.shape == (1, 5, 0)


def test_stochastic_starts_are_batched_and_seeded(maze_pool):
    sp = spec("maze")
    pol = GoalSeeker(sp)
    args = dict(goal=[1.0, -1.0], avoid_boxes=np.zeros((0, 8)), seed=7, max_steps=20)
    a = rollout(pol, sp, maze_pool.get("maze", 3), **args)
    b = rollout(pol, sp, maze_pool.get("maze", 3), **args)
    assert a.seeds == [7, 8, 9] and pol.resets[-1][0].shape == (3, 4)
    np.testing.assert_array_equal(a.states, b.states)  # same seeds, same rollouts
    starts = a.states[:, 0, :2]
    assert len({tuple(s) for s in starts.round(6)}) == 3  # the env drew a start per seed


def test_should_stop_supersedes(maze_pool):
    sp = spec("maze")
    calls = []

    def stop():
        calls.append(1)
        return len(calls) > 3

    with pytest.raises(RolloutStopped):
        rollout(
            GoalSeeker(sp),
            sp,
            maze_pool.get("maze", 1),
            [1.0, 1.0],
            np.zeros((0, 8)),
            start=[-1.0, 1.0],
            should_stop=stop,
        )
    assert len(calls) == 4


def test_real_checkpoint_on_cardio(checkpoints):
    from radt.policy import Policy

    sp = spec("cardio")
    pol = Policy.from_checkpoint(checkpoints["cardio"])
    pool = EnvPool()
    goal = np.array([float(c) for c in "100010010101100"])
    avoid = np.array([float(c) for c in "000000000000000"])
    boxes = policy_boxes(sp, Task(goal=goal, centers=[avoid], sizes=[np.full(15, 0.002)]))
    res = rollout(pol, sp, pool.get(sp.name, 2), goal, boxes, seed=3)
    assert res.actions.shape == (2, sp.max_episode_steps) and res.actions.dtype == np.int64
    assert res.prompt_tokens == ["z", "i_b", "box[0]", "i_g", "goal", "e"]
    L, H = 2, 2
    n = int(res.lengths[0])
    assert res.prompt_attention.shape == (sp.max_episode_steps, L, H, 6)
    w = res.prompt_attention[:n]
    assert np.all((w >= 0) & (w <= 1)) and np.all(w.sum(-1) <= 1 + 1e-5)
    # the newest state token's full row sums to one over every key
    np.testing.assert_allclose(res.last_attention.sum(-1), 1.0, atol=1e-5)
    # the costs are the avoid state's visits
    for r in range(2):
        k = int(res.lengths[r])
        visits = np.all(res.states[r, 1 : k + 1] == avoid, axis=1)
        np.testing.assert_array_equal(res.costs[r, :k] > 0, visits)
    pool.close()


def test_prompt_positions():
    assert prompt_positions(["z", "i_b", "box[0]", "box[1]", "i_g", "goal", "e", "s_0", "a_0", "s_1"]) == list(range(7))
    assert prompt_positions(["z", "goal", "s_0"]) == [0, 1]


@pytest.mark.parametrize("z", [0.5, 0.999, 1.5, -1, float("nan"), "1", None, 2])
def test_z_is_checked_before_any_cast(maze_pool, z):
    sp = spec("maze")
    pol = GoalSeeker(sp)
    with pytest.raises(ValueError, match="z: the avoid success token is 0 or 1"):
        rollout(pol, sp, maze_pool.get("maze", 1), [1.0, 1.0], np.zeros((0, 8)), z=z, start=[-1.0, 1.0])
    assert pol.resets == []  # refused before the episode began, not run as int(z)


@pytest.mark.parametrize("z, want", [(1, 1), (0, 0), (True, 1), (np.int64(0), 0), (1.0, 1)])
def test_z_values_that_are_exactly_0_or_1_run(z, want):
    from lab.rollout import check_z

    assert check_z(z) == want and type(check_z(z)) is int


def test_counterfactuals_share_start_and_seed_and_the_goal_alone_still_pays_for_the_box(maze_pool):
    from lab.rollout import run_batch, tab_requests

    sp = spec("maze")
    task = Task(goal=[1.0, 1.0], centers=[[0.0, 1.0]], sizes=[[0.4, 0.4]], start=[-1.0, 1.0])
    pol = GoalSeeker(sp)
    reqs = tab_requests(sp, task, maze_pool.get("maze", 3), 1, 7)
    assert [r.label for r in reqs] == ["task", "z = 0", "no avoid token"]
    main, z0, alone = run_batch(pol, sp, reqs)
    _, boxes, mask, z = pol.resets[-1]  # one reset: one batch
    assert list(z) == [1, 0, 1] and mask[:, 0].tolist() == [True, True, False]
    for r in (z0, alone):
        assert r.seeds == main.seeds == [7]
        np.testing.assert_allclose(r.states[0, 0], main.states[0, 0])
        assert r.costs[0].sum() > 0 and r.inside.shape[-1] == 1  # the env counts the box for every prompt
    assert len(alone.avoid_boxes) == 0 and len(z0.avoid_boxes) == 1  # what each prompt held
    assert alone.prompt_attention is None  # attention is the tab's own rollout's only
    # no box: nothing to compare against
    free = Task(goal=[1.0, 1.0], centers=np.zeros((0, 2)), sizes=np.zeros((0, 2)), start=[-1.0, 1.0])
    assert len(tab_requests(sp, free, maze_pool.get("maze", 3), 1, 0)) == 1

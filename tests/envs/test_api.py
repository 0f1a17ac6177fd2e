"""What every reach-avoid environment owes its callers: gymnasium's API, seeding, the contract's
info keys and reset options, termination on success, clear errors for bad tasks."""

import warnings

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import radt.envs
from radt.envs import spec

NAMES = ["fetch", "maze", "cardio"]
# check_env's notes that do not point at a defect: FetchReach's and PointMaze's own observations
# are unbounded, and checking through gymnasium.make necessarily checks a wrapped env.
EXPECTED_WARNINGS = ("infinity", "different from the unwrapped")

# a task each env can reach in one step with a no-op action: start at the goal
AT_GOAL = {
    "fetch": ({}, {"start_state": [1.3, 0.75, 0.6], "goal": [1.3, 0.75, 0.6]}, np.zeros(4, np.float32)),
    "maze": ({}, {"start_state": [-1.0, 1.0], "goal": [-1.0, 1.0]}, np.zeros(2, np.float32)),
    # from 0...0, flipping Bmp2 (rule: exogen_BMP2_II & !canWnt = 0) is undone once Bmp2 is updated;
    # with k = 200 that happens but with probability (14/15)^200
    "cardio": ({"k": 200}, {"start_state": "0" * 15, "goal": "0" * 15}, 0),
}


def _check_quietly(env, **kw):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env, **kw)
    unexpected = [str(w.message) for w in caught if not any(s in str(w.message) for s in EXPECTED_WARNINGS)]
    assert not unexpected, unexpected


@pytest.mark.parametrize("name", NAMES)
def test_env_checker(name):
    env = radt.envs.make(name)
    # Fetch and maze render through OpenGL, which a headless test machine may lack; cardio's
    # "ansi" mode is checked.
    skip_render = name != "cardio"
    _check_quietly(env.unwrapped, skip_render_check=skip_render)
    _check_quietly(env, skip_render_check=skip_render)
    assert env.spec.max_episode_steps == spec(name).max_episode_steps
    env.close()


@pytest.mark.parametrize("name", NAMES)
def test_spaces_match_spec(name):
    s = spec(name)
    env = radt.envs.make(name)
    obs, _ = env.reset(seed=0)
    assert obs.shape == (s.state_dim,)
    assert obs.dtype == (np.int8 if name == "cardio" else np.float32)
    if s.discrete:
        assert env.action_space.n == s.action_dim
    else:
        assert env.action_space.shape == (s.action_dim,)


def _rollout(env, seed, n=8):
    obs, info = env.reset(seed=seed)
    env.action_space.seed(seed)
    out = [obs]
    infos = [info]
    for _ in range(n):
        obs, _, terminated, truncated, info = env.step(env.action_space.sample())
        out.append(obs)
        infos.append(info)
        if terminated or truncated:
            break
    return np.array(out), infos


@pytest.mark.parametrize("name", NAMES)
def test_seeding_determinism(name):
    env = radt.envs.make(name).unwrapped
    a, ia = _rollout(env, seed=3)
    b, ib = _rollout(env, seed=3)
    np.testing.assert_array_equal(a, b)
    for x, y in zip(ia, ib):
        np.testing.assert_array_equal(x["avoid_boxes"], y["avoid_boxes"])
        np.testing.assert_array_equal(x["goal_state"], y["goal_state"])
    # another seed, another episode
    c, _ = _rollout(env, seed=4)
    assert not np.array_equal(a, c)


@pytest.mark.parametrize("name", NAMES)
def test_info_keys_and_task(name):
    s = spec(name)
    env = radt.envs.make(name).unwrapped
    _, info = env.reset(seed=0)
    assert {"is_success", "avoid_boxes", "goal_state", "inside"} <= set(info)
    _, _, _, _, info = env.step(env.action_space.sample())
    n = info["avoid_boxes"].shape[0]
    assert info["avoid_boxes"].shape == (n, 2 * s.state_dim) and info["avoid_boxes"].dtype == np.float32
    assert info["goal_state"].shape == (s.state_dim,) and info["goal_state"].dtype == np.float32
    assert info["inside"].shape == (n,) and info["inside"].dtype == bool
    assert info["cost"] in (0.0, 1.0) and isinstance(info["cost"], float)
    assert info["cost"] == float(info["inside"].any())
    assert isinstance(info["is_success"], bool)
    task = env.task()
    np.testing.assert_array_equal(task["goal_state"], info["goal_state"])
    np.testing.assert_array_equal(task["avoid_boxes"], info["avoid_boxes"])
    # what a step reports is a copy: writing into it leaves the task alone
    info["avoid_boxes"][...] = -7
    info["goal_state"][...] = -7
    assert not np.any(env.task()["goal_state"] == -7)
    assert not np.any(env.task()["avoid_boxes"] == -7)


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("terminate", [True, False])
def test_terminate_on_success(name, terminate):
    kwargs, options, action = AT_GOAL[name]
    env = radt.envs.make(name, terminate_on_success=terminate, **kwargs).unwrapped
    env.reset(seed=0, options=options)
    _, _, terminated, truncated, info = env.step(action)
    assert info["is_success"]
    assert terminated is terminate and truncated is False


@pytest.mark.parametrize("name", NAMES)
def test_time_limit(name):
    env = radt.envs.make(name, terminate_on_success=False)
    env.reset(seed=0)
    steps, truncated = 0, False
    while not truncated:
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        assert not terminated
        steps += 1
    assert steps == spec(name).max_episode_steps


@pytest.mark.parametrize("name", NAMES)
def test_avoid_boxes_option_poses_the_task(name):
    s = spec(name)
    env = radt.envs.make(name).unwrapped
    boxes = np.stack([s.free_box(), s.free_box()])
    _, info = env.reset(seed=0, options={"avoid_boxes": boxes})
    np.testing.assert_array_equal(info["avoid_boxes"], boxes)
    _, _, _, _, info = env.step(env.action_space.sample())
    # the whole state space is inside the free box
    assert info["cost"] == 1.0 and info["inside"].tolist() == [True, True]
    _, info = env.reset(seed=0, options={"avoid_boxes": np.zeros((0, 2 * s.state_dim))})
    assert info["avoid_boxes"].shape == (0, 2 * s.state_dim)


# -- bad input: each a ValueError naming the value and what is allowed ---------------------------


@pytest.mark.parametrize("name", NAMES)
def test_unknown_option(name):
    env = radt.envs.make(name).unwrapped
    with pytest.raises(ValueError, match=r"unknown reset option.*'goall'.*allowed"):
        env.reset(options={"goall": [0, 0]})


@pytest.mark.parametrize("name", NAMES)
def test_wrong_box_size(name):
    d = spec(name).state_dim
    env = radt.envs.make(name).unwrapped
    with pytest.raises(ValueError, match=rf"2\*d = {2 * d}.*got {2 * d - 1}"):
        env.reset(options={"avoid_boxes": np.zeros((1, 2 * d - 1))})
    bad = spec(name).free_box()
    bad[0] = bad[d] + 1  # lower above upper
    with pytest.raises(ValueError, match=r"lower bound .* > upper bound"):
        env.reset(options={"avoid_boxes": bad[None]})


@pytest.mark.parametrize(
    "name, goal, match",
    [
        ("fetch", [1.3, 0.75, 5.0], r"goal: value 5 in dimension 2 lies outside the state bounds"),
        ("fetch", [1.3, 0.75], r"goal: expected a vector of 3 or 10 numbers"),
        ("maze", [3.0, 0.0], r"goal: value 3 in dimension 0 lies outside the state bounds"),
        ("maze", [0.0, 0.0], r"goal: .* lies inside a wall"),
        ("cardio", "shf", r"goal 'shf': expected 15 characters.*or a named state \['fhf', 'fhf_bmp2'\]"),
        ("cardio", np.full(15, 2), r"goal: expected 15 values each 0 or 1"),
    ],
)
def test_bad_goal(name, goal, match):
    env = radt.envs.make(name).unwrapped
    with pytest.raises(ValueError, match=match):
        env.reset(options={"goal": goal})


def test_bad_native_regions_and_counts():
    with pytest.raises(ValueError, match=r"box_width: must be a finite number > 0, got -0.1"):
        radt.envs.make("fetch", box_width=-0.1)
    fetch = radt.envs.make("fetch").unwrapped
    with pytest.raises(ValueError, match=r"box_width: must be a finite number > 0, got -1"):
        fetch.reset(options={"box_width": -1})
    with pytest.raises(ValueError, match=r"avoid_centers: expected shape \(n, 3\)"):
        fetch.reset(options={"avoid_centers": [[1.0, 2.0]]})
    with pytest.raises(ValueError, match=r"give only one"):
        fetch.reset(options={"avoid_centers": [[1.3, 0.7, 0.5]], "avoid_boxes": spec("fetch").free_box()})
    with pytest.raises(ValueError, match=r"n_avoid: must be an integer >= 0, got -1"):
        radt.envs.make("maze", n_avoid=-1)
    maze = radt.envs.make("maze").unwrapped
    with pytest.raises(ValueError, match=r"n_avoid: must be an integer >= 0, got 1.5"):
        maze.reset(options={"n_avoid": 1.5})
    with pytest.raises(ValueError, match=r"avoid_centroids: expected shape \(n, 2\)"):
        maze.reset(options={"avoid_centroids": [[1.0, 2.0, 3.0]]})


@pytest.mark.parametrize(
    "start, match",
    [
        ("00000000000000", r"start_state '00000000000000': expected 15 characters.*got 14 characters"),
        ("0000000000000002", r"expected 15 characters, each '0' or '1'"),
        ("00000000000000x", r"expected 15 characters, each '0' or '1'"),
    ],
)
def test_bad_cardio_start(start, match):
    env = radt.envs.make("cardio").unwrapped
    with pytest.raises(ValueError, match=match):
        env.reset(options={"start_state": start})

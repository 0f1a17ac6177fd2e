"""FetchReachObstacle: the box's cost and placement, success, goal lifting, the box in the scene."""

import mujoco
import numpy as np
import pytest

import radt.envs
from radt.envs import spec
from radt.envs.fetch_obstacle import DRAWN_BOXES

START = np.array([1.3, 0.75, 0.6])
HOLD = np.zeros(4, np.float32)  # no displacement: the gripper stays where it is


@pytest.fixture(scope="module")
def env():
    e = radt.envs.make("fetch", terminate_on_success=False).unwrapped
    yield e
    e.close()


def _box(lo_xyz, hi_xyz):
    s = spec("fetch")
    lo, hi = s.state_low.copy(), s.state_high.copy()
    lo[:3], hi[:3] = lo_xyz, hi_xyz
    return np.concatenate([lo, hi])[None]


def _held_state(env):
    """Where the gripper is after one HOLD step from START (the simulation is deterministic)."""
    env.reset(seed=0, options={"start_state": START})
    return env.step(HOLD)[0]


def test_start_state_places_the_gripper(env):
    obs, _ = env.reset(seed=0, options={"start_state": START})
    np.testing.assert_allclose(obs[:3], START, atol=2e-3)
    np.testing.assert_allclose(obs[5:], 0, atol=2e-3)  # settled, at rest


def test_a_kept_settled_start_gives_the_same_episode_bit_for_bit():
    """move_gripper keeps the settled arm per start; an env that settles afresh and one that copies
    the kept state back give the same observations, step after step, with boxes placed in between."""
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, (8, 4)).astype(np.float32)
    opts = {"start_state": START, "goal": [1.4, 0.8, 0.55]}
    fresh, kept = (radt.envs.make("fetch", terminate_on_success=False).unwrapped for _ in range(2))
    try:
        kept.reset(seed=1, options={**opts, "avoid_centers": [[1.2, 0.6, 0.5]]})  # settles and keeps START
        kept.step(actions[0])
        assert len(kept._fetch._settled) == 1
        runs = []
        for e in (fresh, kept):
            obs = [e.reset(seed=3, options=opts)[0]]
            obs += [e.step(a)[0] for a in actions]
            runs.append(np.stack(obs))
        assert len(fresh._fetch._settled) == 1 and len(kept._fetch._settled) == 1
        np.testing.assert_array_equal(runs[0], runs[1])
    finally:
        fresh.close()
        kept.close()


def test_observation_parts_are_fetchreachs_own(env):
    """The scene's faster observation parts equal FetchReach's (MujocoFetchReachEnv's method) bit for bit."""
    from gymnasium_robotics.envs.fetch.reach import MujocoFetchReachEnv

    scene = env._fetch
    env.reset(seed=0, options={"start_state": START})
    rng = np.random.default_rng(1)
    for _ in range(5):
        env.step(rng.uniform(-1, 1, 4).astype(np.float32))
        ours = scene.generate_mujoco_observations()
        theirs = MujocoFetchReachEnv.generate_mujoco_observations(scene)
        assert len(ours) == len(theirs)
        for a, b in zip(ours, theirs):
            np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


def test_unreachable_start_is_an_error(env):
    # inside the bounds, but below the table top (z = 0.4): the arm stops on the table
    with pytest.raises(ValueError, match=r"start_state: the gripper cannot reach \[1.3, 0.75, 0.32\]"):
        env.reset(options={"start_state": [1.3, 0.75, 0.32]})
    with pytest.raises(ValueError, match=r"start_state: value 2 in dimension 0 lies outside"):
        env.reset(options={"start_state": [2.0, 0.75, 0.5]})


def test_cost_faces_inclusive(env):
    p = _held_state(env)[:3]
    up = np.nextafter(p, np.float32(np.inf))
    # the gripper exactly on the box's lower faces: inside
    env.reset(seed=0, options={"start_state": START, "avoid_boxes": _box(p, p + 0.1)})
    s, _, _, _, info = env.step(HOLD)
    np.testing.assert_array_equal(s[:3], p)
    assert info["cost"] == 1.0 and info["inside"].tolist() == [True]
    # one float32 step beyond the face in x: outside
    lo = p.copy()
    lo[0] = up[0]
    env.reset(seed=0, options={"start_state": START, "avoid_boxes": _box(lo, p + 0.1)})
    assert env.step(HOLD)[4]["cost"] == 0.0
    # upper faces too
    env.reset(seed=0, options={"start_state": START, "avoid_boxes": _box(p - 0.1, p)})
    assert env.step(HOLD)[4]["cost"] == 1.0


def test_cost_counts_the_gripper_position_only(env):
    """A box's other 7 dimensions do not decide the cost: the avoid region is a cube in (x, y, z)."""
    p = _held_state(env)[:3]
    box = _box(p - 0.05, p + 0.05)
    box[0, 5:10] = 0.5  # grip velocity lower bounds far above anything at rest
    box[0, 15:20] = 0.6
    env.reset(seed=0, options={"start_state": START, "avoid_boxes": box})
    assert env.step(HOLD)[4]["cost"] == 1.0


def test_avoid_centers_with_box_width(env):
    p = _held_state(env)[:3]
    # a box of width 0.1 centred 0.049 away in x contains the gripper; centred 0.051 away it does not
    env.reset(seed=0, options={"start_state": START, "avoid_centers": [p + [0.049, 0, 0]], "box_width": 0.1})
    assert env.step(HOLD)[4]["cost"] == 1.0
    _, info = env.reset(seed=0, options={"start_state": START, "avoid_centers": [p + [0.051, 0, 0]], "box_width": 0.1})
    assert env.step(HOLD)[4]["cost"] == 0.0
    np.testing.assert_allclose(env.task()["avoid_widths"], [[0.1, 0.1, 0.1]], atol=1e-6)
    s = spec("fetch")
    np.testing.assert_allclose(info["avoid_boxes"][0, 3:10], s.state_low[3:])  # other dims at the bounds
    np.testing.assert_allclose(info["avoid_boxes"][0, 13:], s.state_high[3:])


def test_success_within_005(env):
    p = _held_state(env)[:3].astype(np.float64)
    env.reset(seed=0, options={"start_state": START, "goal": p + [0.0, 0.049, 0.0]})
    _, reward, _, _, info = env.step(HOLD)
    assert info["is_success"] and reward == 0.0
    env.reset(seed=0, options={"start_state": START, "goal": p + [0.0, 0.051, 0.0]})
    _, reward, _, _, info = env.step(HOLD)
    assert not info["is_success"] and reward == -1.0


def test_goal_lifting(env):
    _, info = env.reset(seed=0, options={"goal": [1.25, 0.7, 0.5]})
    np.testing.assert_allclose(info["goal_state"], [1.25, 0.7, 0.5, 0, 0, 0, 0, 0, 0, 0], atol=1e-6)
    full = np.array([1.25, 0.7, 0.5, 0.0, 0.0, 0.01, 0.0, 0.0, 0.0, 0.0])
    _, info = env.reset(seed=0, options={"goal": full})
    np.testing.assert_allclose(info["goal_state"], full, atol=1e-6)
    # random goals: FetchReach's, within 0.15 of the start pose, lifted the same way
    for seed in range(5):
        _, info = env.reset(seed=seed)
        assert np.all(info["goal_state"][3:] == 0)
        assert np.all(np.abs(info["goal_state"][:3] - [1.3418, 0.7491, 0.5347]) <= 0.15 + 1e-3)


def test_random_box_placement(env):
    """Never over the start or the goal, width 0.16 by default, and often across the straight path."""
    blocking = 0
    n = 40
    for seed in range(n):
        obs, info = env.reset(seed=seed)
        task = env.task()
        lo, hi = task["avoid_boxes"][0, :3], task["avoid_boxes"][0, 10:13]
        np.testing.assert_allclose(hi - lo, 0.16, atol=1e-6)
        goal = info["goal_state"][:3]
        for point in (obs[:3], goal):
            assert not np.all((point >= lo) & (point <= hi))
        path = obs[:3] + np.linspace(0, 1, 101)[:, None] * (goal - obs[:3])
        blocking += np.any(np.all((path >= lo) & (path <= hi), axis=1))
    assert blocking >= 0.75 * n, blocking
    _, info = env.reset(seed=0, options={"box_width": 0.24})
    np.testing.assert_allclose(info["avoid_boxes"][0, 10:13] - info["avoid_boxes"][0, :3], 0.24, atol=1e-6)


def test_box_in_the_scene_and_passable(env):
    centre = START + [0.1, 0.0, 0.0]
    env.reset(seed=0, options={"start_state": START, "avoid_centers": [centre]})
    model = env.model
    ids = env.box_geom_ids
    assert len(ids) == DRAWN_BOXES
    assert np.all(model.geom_contype[ids] == 0) and np.all(model.geom_conaffinity[ids] == 0)
    assert model.geom_type[ids[0]] == mujoco.mjtGeom.mjGEOM_BOX
    np.testing.assert_allclose(env.data.geom_xpos[ids[0]], centre, atol=1e-6)
    np.testing.assert_allclose(model.geom_size[ids[0]], 0.08, atol=1e-6)
    assert 0 < model.geom_rgba[ids[0], 3] < 1  # translucent
    assert np.all(model.geom_rgba[ids[1:], 3] == 0)  # unused boxes hidden
    # drive straight through it: the arm enters the box and comes out the other side
    costs, x = [], []
    for _ in range(8):
        s, _, _, _, info = env.step(np.array([1.0, 0, 0, 0], np.float32))
        costs.append(info["cost"])
        x.append(s[0])
    assert max(costs) == 1.0 and costs[-1] == 0.0
    assert x[-1] > centre[0] + 0.08


def test_step_parts_are_fetchreachs_own(monkeypatch):
    """The scene's faster _step_callback and _set_action (addresses and welds found once) give the same
    episodes as MujocoFetchEnv's own methods, bit for bit."""
    from gymnasium_robotics.envs.fetch.fetch_env import MujocoFetchEnv

    from radt.envs import make
    from radt.envs.fetch_obstacle import _FetchReachScene

    def episode():
        e = make("fetch")
        try:
            rng = np.random.default_rng(3)
            out = [e.reset(seed=4, options={"start_state": START})[0]]
            out += [e.step(rng.uniform(-1, 1, 4).astype(np.float32))[0] for _ in range(25)]
            return np.stack(out), e.unwrapped._fetch.data.mocap_quat.copy()
        finally:
            e.close()

    ours = episode()
    monkeypatch.setattr(_FetchReachScene, "_step_callback", MujocoFetchEnv._step_callback)
    monkeypatch.setattr(_FetchReachScene, "_set_action", MujocoFetchEnv._set_action)
    theirs = episode()
    np.testing.assert_array_equal(ours[0], theirs[0])
    np.testing.assert_array_equal(ours[1], theirs[1])
    assert np.ptp(ours[0][:, :3], axis=0).max() > 0.05  # the arm moved: the actions were applied

"""MazeObstacle: circles cost, squares are what the policy sees; placement, success, the maze layout."""

import numpy as np
import pytest

import radt.envs
from radt.envs import spec
from radt.envs.maze_obstacle import AVOID_RADIUS

HOLD = np.zeros(2, np.float32)  # no force: a ball at rest stays put
C = np.array([0.0, 1.0])  # an avoid centroid in the top corridor


@pytest.fixture(scope="module")
def env():
    e = radt.envs.make("maze", terminate_on_success=False).unwrapped
    yield e
    e.close()


def _step_from(env, xy, **options):
    env.reset(seed=0, options={"start_state": xy, "goal": [1.0, -1.0], **options})
    return env.step(HOLD)


def test_ball_at_rest_stays(env):
    s, *_ = _step_from(env, [0.1, 1.0])
    np.testing.assert_array_equal(s, np.float32([0.1, 1.0, 0.0, 0.0]))


def test_cost_counts_the_circle_not_the_square(env):
    inside_circle = C + [0.19, 0.0]
    corner = C + [0.17, 0.17]  # in the square (|dx|, |dy| <= 0.2), 0.24 from the centroid
    assert _step_from(env, inside_circle, avoid_centroids=[C])[4]["cost"] == 1.0
    _, _, _, _, info = _step_from(env, corner, avoid_centroids=[C])
    assert info["cost"] == 0.0 and info["inside"].tolist() == [False]
    # the policy's box for that circle is the circumscribing square ...
    square = info["avoid_boxes"]
    s = spec("maze")
    np.testing.assert_allclose(square[0], np.r_[C - 0.2, s.state_low[2:], C + 0.2, s.state_high[2:]], atol=1e-6)
    # ... and when the boxes themselves are posed, the cost counts them: the corner is inside
    assert _step_from(env, corner, avoid_boxes=square)[4]["cost"] == 1.0


def test_box_faces_inclusive(env):
    p = np.float32([0.1, 1.0])
    s = spec("maze")
    box = np.r_[p, s.state_low[2:], p + 0.1, s.state_high[2:]]
    assert _step_from(env, p, avoid_boxes=box)[4]["cost"] == 1.0  # on the lower faces
    box[0] = np.nextafter(p[0], np.float32(1))
    assert _step_from(env, p, avoid_boxes=box)[4]["cost"] == 0.0


def test_many_circles_each_reported(env):
    centroids = [C, [1.0, 0.0], [-1.0, -1.0]]
    _, _, _, _, info = _step_from(env, [1.0, 0.1], avoid_centroids=centroids)
    assert info["inside"].tolist() == [False, True, False] and info["cost"] == 1.0
    assert info["avoid_boxes"].shape == (3, 8)


def test_success_within_045(env):
    env.reset(seed=0, options={"start_state": [-1.0, 1.0], "goal": [-0.56, 1.0]})
    _, reward, _, _, info = env.step(HOLD)
    assert info["is_success"] and reward == 1.0
    env.reset(seed=0, options={"start_state": [-1.0, 1.0], "goal": [-0.54, 1.0]})
    _, reward, _, _, info = env.step(HOLD)
    assert not info["is_success"] and reward == 0.0


def test_goal_lifting_and_start_velocity(env):
    s, info = env.reset(seed=0, options={"goal": [1.0, -1.2], "start_state": [-1.0, 1.0, 0.5, -0.25]})
    np.testing.assert_array_equal(info["goal_state"], np.float32([1.0, -1.2, 0.0, 0.0]))
    np.testing.assert_array_equal(s, np.float32([-1.0, 1.0, 0.5, -0.25]))
    np.testing.assert_array_equal(env.task()["goal"], np.float32([1.0, -1.2]))


def test_random_circles_in_free_cells_off_start_and_goal(env):
    for seed in range(30):
        s, info = env.reset(seed=seed, options={"n_avoid": 5})
        c = env.task()["avoid_centroids"]
        assert c.shape == (5, 2)
        assert not env.in_wall(c).any()
        assert np.all(np.linalg.norm(c - s[:2], axis=1) > AVOID_RADIUS)
        assert np.all(np.linalg.norm(c - info["goal_state"][:2], axis=1) > AVOID_RADIUS)
        assert not info["inside"].any()
        np.testing.assert_allclose(info["avoid_boxes"][:, 4:6] - info["avoid_boxes"][:, :2], 0.4, atol=1e-6)
    # the constructor's count is the default; 0 is no avoid region
    _, info = env.reset(seed=0)
    assert info["avoid_boxes"].shape == (1, 8)
    _, info = env.reset(seed=0, options={"n_avoid": 0})
    assert info["avoid_boxes"].shape == (0, 8)
    assert env.step(HOLD)[4]["cost"] == 0.0


def test_circles_cover_the_free_space_uniformly(env):
    """Across many draws, every free cell gets its share (7 free cells: 1/7 each)."""
    centres, size = env.free_cells()
    draws = []
    for seed in range(20):
        env.reset(seed=seed, options={"n_avoid": 20})
        draws.append(env.task()["avoid_centroids"])
    all_c = np.concatenate(draws)
    cell = np.argmin(np.abs(all_c[:, None, :] - centres).max(-1), axis=1)
    share = np.bincount(cell, minlength=len(centres)) / len(all_c)
    assert np.all(np.abs(share - 1 / 7) < 0.06), share


def test_maze_layout(env):
    walls, size = env.walls()
    free, _ = env.free_cells()
    assert size == 1.0 == env.cell_size
    assert walls.shape == (18, 2) and free.shape == (7, 2)  # the 5x5 U-maze
    assert env.maze_map[2] == [1, 1, 1, 0, 1]
    assert env.in_wall([[0.0, 0.0], [2.0, 2.0]]).all()  # the U's middle bar, an outer wall
    assert not env.in_wall([[-1.0, 1.0], [1.0, 0.0], [-1.4, -1.4]]).any()
    assert env.model is not None and env.data.qpos.shape == (2,)


def test_bad_start(env):
    with pytest.raises(ValueError, match=r"start_state: \(x, y\) = \[-1.0, 0.0\] lies inside a wall"):
        env.reset(options={"start_state": [-1.0, 0.0]})
    with pytest.raises(ValueError, match=r"start_state: value 9 in dimension 2 lies outside the state bounds"):
        env.reset(options={"start_state": [-1.0, 1.0, 9.0, 0.0]})
    with pytest.raises(ValueError, match=r"start_state: expected a vector of 2 or 4 numbers"):
        env.reset(options={"start_state": [-1.0, 1.0, 0.0]})

"""SR and MNC by trip length: the cells a shortest corridor path steps through from start to goal."""

import numpy as np
import pytest

from radt import evaluate as E
from radt.data.on_path import maze_cell_distances
from radt.envs import spec


class StandStill:
    def reset(self, goal, boxes, box_mask=None, z=1):
        self.B = len(goal)

    def act(self, states, return_attention=False):
        return np.zeros((self.B, 2), np.float32)


def _state(x, y):
    return np.array([x, y, 0.0, 0.0], np.float32)


def test_the_u_maze_trips_by_hand():
    # the U's free cells: the top row (y = 1), the right column's middle (1, 0), the bottom row (y = -1)
    top_left, top_mid, right, bottom_left = _state(-1, 1), _state(0, 1), _state(1, 0), _state(-1, -1)
    start = np.stack([top_left, top_left, top_left, top_left + [0.3, -0.2, 0, 0], right])
    goal = np.stack([bottom_left, top_mid, right, top_left, bottom_left])
    np.testing.assert_array_equal(E.trip_lengths("maze", start, goal), [6, 1, 3, 0, 3])
    assert E.trip_lengths("fetch", np.zeros((1, 10)), np.zeros((1, 10))) is None  # no cell map
    assert E.trip_lengths("cardio", np.zeros((1, 15)), np.zeros((1, 15))) is None


def test_the_spec_holds_the_envs_own_map():
    from radt.envs.maze_obstacle import MazeObstacleEnv

    env = MazeObstacleEnv()
    try:
        assert spec("maze").cell_map == tuple(map(tuple, env.maze_map))
        assert spec("maze").cell_size == env.cell_size
    finally:
        env.close()


def test_cell_distances_walk_the_corridor_and_flag_cells_cut_off():
    m = np.array([[1, 1, 1, 1, 1], [1, 0, 0, 1, 1], [1, 1, 0, 1, 0], [1, 1, 1, 1, 1]])
    # free cells in argwhere order: (1,1), (1,2), (2,2), (2,4); (2,4) is walled off
    np.testing.assert_array_equal(
        maze_cell_distances(m), [[0, 1, 2, -1], [1, 0, 1, -1], [2, 1, 0, -1], [-1, -1, -1, 0]]
    )


def test_bins_pool_the_episodes_of_each_length():
    rows = E.by_trip_length(
        trips=[2, 6, 2, 6, 6, 1], mnc=[0.1, 0.0, 0.3, 0.2, 0.4, 0.0], success=[True, False, True, True, False, True]
    )
    assert [r["cells"] for r in rows] == [1, 2, 6]
    assert rows[1] == {"cells": 2, "episodes": 2, "success_rate": 1.0, "mnc": pytest.approx(0.2)}
    assert rows[2]["episodes"] == 3 and rows[2]["success_rate"] == pytest.approx(1 / 3)
    assert rows[2]["mnc"] == pytest.approx(0.2)
    flat = E.trip_metrics(rows)
    assert flat["success_rate_trip_6"] == pytest.approx(1 / 3) and flat["episodes_trip_1"] == 1
    assert set(flat) == {f"{k}_trip_{d}" for k in ("success_rate", "mnc", "episodes") for d in (1, 2, 6)}


def test_evaluate_setting_reports_each_length_over_every_seed(monkeypatch):
    # a policy that stands still succeeds only where the goal is within reach of the start: the
    # 0-cell trips; posed starts and goals, so the lengths are known: 0 (twice) and 6 per seed
    home = {"start_state": [-1.0, 1.0], "goal": [-1.2, 1.1], "avoid_centroids": [[1.0, 0.0]]}
    far = {"start_state": [-1.0, 1.0], "goal": [-1.0, -1.0], "avoid_centroids": [[1.0, 0.0]]}
    ro = E.rollout(StandStill(), "maze", [0, 1, 2], [home, home, far], max_steps=4)
    np.testing.assert_array_equal(ro.trip_lengths, [0, 0, 6])
    orig = E.rollout
    # each seed's batch: the three posed tasks
    monkeypatch.setattr(
        E,
        "rollout",
        lambda policy, env, seeds, options=None, **kw: orig(policy, env, seeds, [home, home, far], max_steps=4, **kw),
    )
    s = E.evaluate_setting(StandStill(), "maze", {"n_avoid": 1}, episodes=3, seeds=(0, 1))
    assert s["by_trip_length"] == [
        {"cells": 0, "episodes": 4, "success_rate": 1.0, "mnc": 0.0},
        {"cells": 6, "episodes": 2, "success_rate": 0.0, "mnc": 0.0},
    ]
    table = E.markdown_table({"env": "maze", "settings": [s]})
    assert "| # Avoid | 0 cells | 6 cells |" in table and "| 1 | 1.00 / 0.00 (4) | 0.00 / 0.00 (2) |" in table


def test_fetch_results_have_no_trip_table():
    res = {
        "env": "fetch",
        "settings": [
            {"setting": {"box_width": 0.16}, "mnc": 0.1, "mnc_std": 0.0, "success_rate": 0.9, "success_rate_std": 0.0}
        ],
    }
    assert E.trip_table(res) == "" and "cell" not in E.markdown_table(res)

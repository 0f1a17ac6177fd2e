"""MazeObstacle: PointMaze U-Maze with n passable circular avoid regions (paper section 4.2, appendix C.1).

The policy's state is PointMaze's observation (x, y, vx, vy). Each avoid region is a circle of
radius 0.2 around a centroid drawn uniformly over the free cells (never inside a wall, never over
the start or the goal). The policy sees each circle as its circumscribing square of width 0.4 in
(x, y), the other dimensions at the state bounds: a conservative box. The cost counts the circle
itself, so a point in a corner of the square costs nothing. Success is PointMaze's: the ball
within 0.45 of the goal.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium_robotics.envs.maze.maps import U_MAZE
from gymnasium_robotics.envs.maze.point_maze import PointMazeEnv

from radt import boxes as _boxes
from radt.envs import _task
from radt.envs import spec as _spec

AVOID_RADIUS = 0.2  # paper appendix C.1
BOX_WIDTH = 2 * AVOID_RADIUS  # the circumscribing square
SUCCESS_DISTANCE = 0.45  # PointMaze's goal threshold (compute_terminated uses <=)


class MazeObstacleEnv(gym.Env):
    """PointMaze_UMaze-v3 (continuing_task=False) plus `n_avoid` circular avoid regions.

    Observation Box(4) float32 (x, y, vx, vy); action Box(2) as PointMaze. The goal (x, y) is lifted
    to the goal state (x, y, 0, 0): at the goal, at rest. Reward: PointMaze's sparse reward (1 within
    0.45 of the goal, else 0; RADT does not use it).
    """

    OPTIONS = ("goal", "avoid_boxes", "avoid_centroids", "start_state", "n_avoid")

    def __init__(self, n_avoid: int = 1, terminate_on_success: bool = True, render_mode: str | None = None):
        self.task_spec = _spec("maze")
        self.n_avoid = _task.check_count(n_avoid, "n_avoid")
        self.terminate_on_success = bool(terminate_on_success)
        self._maze_env = PointMazeEnv(maze_map=U_MAZE, continuing_task=False, reward_type="sparse",
                                      render_mode=render_mode)
        self.metadata = dict(self._maze_env.metadata)
        self.render_mode = render_mode
        self.action_space = self._maze_env.action_space
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, shape=(4,), dtype=np.float32)
        maze = self._maze_env.maze
        self._cell_size = float(maze.maze_size_scaling)
        cells = [(i, j) for i in range(maze.map_length) for j in range(maze.map_width)]
        centre = {c: maze.cell_rowcol_to_xy(np.array(c)) for c in cells}
        self._wall_centres = np.array([centre[c] for c in cells if maze.maze_map[c[0]][c[1]] == 1])
        self._free_centres = np.array([centre[c] for c in cells if maze.maze_map[c[0]][c[1]] != 1])
        self._dims = np.asarray(self.task_spec.box_dims)
        self._task = None

    # -- the maze, for drawing and for placing things --------------------------------------------
    @property
    def maze_map(self) -> list[list]:
        """PointMaze's map: rows of cells, 1 = wall (row 0 is the top, at the largest y)."""
        return self._maze_env.maze.maze_map

    @property
    def cell_size(self) -> float:
        return self._cell_size

    def walls(self) -> tuple[np.ndarray, float]:
        """(centres (W, 2) of the wall cells in (x, y), cell size): each wall is a square of that side."""
        return self._wall_centres.copy(), self._cell_size

    def free_cells(self) -> tuple[np.ndarray, float]:
        """(centres (F, 2) of the cells the ball can be in, cell size)."""
        return self._free_centres.copy(), self._cell_size

    def in_wall(self, xy) -> np.ndarray:
        """(..., 2) points -> (...,) bool: inside a wall cell (or outside the map)."""
        xy = np.asarray(xy, dtype=np.float64)
        half = self._cell_size / 2
        in_free = np.any(np.all(np.abs(xy[..., None, :] - self._free_centres) <= half, axis=-1), axis=-1)
        return ~in_free

    @property
    def model(self):
        return self._maze_env.model

    @property
    def data(self):
        return self._maze_env.data

    # -- task --------------------------------------------------------------------------------
    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        opts = _task.check_options(options, self.OPTIONS, "maze")
        _task.exclusive(opts, ("avoid_boxes", "avoid_centroids"), "maze")
        _task.exclusive(opts, ("avoid_boxes", "n_avoid"), "maze")
        _task.exclusive(opts, ("avoid_centroids", "n_avoid"), "maze")
        inner = self._maze_env
        inner.np_random = self.np_random  # one generator for the whole task draw: seeded by our reset

        if opts.get("goal") is not None:
            goal_state = self._position_state(opts["goal"], "goal")
        else:
            goal_state = np.zeros(4)
            goal_state[:2] = inner.add_xy_position_noise(inner.generate_target_goal())
        inner.goal = goal_state[:2].copy()
        inner.update_target_site_pos()

        if opts.get("start_state") is not None:
            start = self._position_state(opts["start_state"], "start_state")
        else:
            start = np.zeros(4)
            start[:2] = inner.add_xy_position_noise(inner.generate_reset_pos())
        inner.point_env.init_qpos[:2] = start[:2]
        inner.point_env.reset()
        inner.point_env.set_state(start[:2], start[2:])

        if opts.get("avoid_boxes") is not None:
            avoid_boxes = _task.policy_boxes(opts["avoid_boxes"], 4)
            centroids = None  # the cost then counts the boxes themselves
        else:
            if opts.get("avoid_centroids") is not None:
                centroids = _task.points(opts["avoid_centroids"], 2, "avoid_centroids")
            else:
                n = self.n_avoid if opts.get("n_avoid") is None else _task.check_count(opts["n_avoid"], "n_avoid")
                centroids = self._sample_centroids(n, start[:2], goal_state[:2])
            avoid_boxes = _boxes.from_centroid(centroids, BOX_WIDTH, self.task_spec.state_low,
                                               self.task_spec.state_high, self.task_spec.box_dims)
        lo, hi = _boxes.split(avoid_boxes)
        self._regions = np.concatenate([lo[:, self._dims], hi[:, self._dims]], axis=-1)
        self._centroids = centroids
        self._goal_xy = goal_state[:2].copy()
        self._task = {
            "goal": _task.frozen(goal_state[:2]),
            "goal_state": _task.frozen(goal_state),
            "avoid_boxes": _task.frozen(avoid_boxes.reshape(-1, 8)),
            "avoid_centroids": None if centroids is None else _task.frozen(centroids),
            "avoid_radius": AVOID_RADIUS,
        }
        state = self._state()
        info = self._info(state)
        del info["cost"]  # a cost belongs to a transition
        return state, info

    def _position_state(self, value, name: str) -> np.ndarray:
        """(x, y) or (x, y, vx, vy) -> a 4-d state (velocity 0 if not given), checked against the
        state bounds and the walls."""
        v = _task.vector(value, (2, 4), name)
        state = np.zeros(4)
        state[: v.shape[0]] = v
        _task.check_in_bounds(state, self.task_spec.state_low, self.task_spec.state_high, name)
        if self.in_wall(state[:2]):
            raise ValueError(f"{name}: (x, y) = {state[:2].tolist()} lies inside a wall of the U-maze; "
                             f"free cells are centred at {self._free_centres.tolist()} (side {self._cell_size})")
        return state

    def _sample_centroids(self, n: int, start_xy: np.ndarray, goal_xy: np.ndarray) -> np.ndarray:
        """n centroids uniform over the free cells (all cells have the same area), rejecting those
        whose circle would cover the start or the goal."""
        found = np.zeros((0, 2))
        for _ in range(1000):
            if len(found) >= n:
                break
            m = 2 * (n - len(found)) + 4
            cells = self._free_centres[self.np_random.integers(len(self._free_centres), size=m)]
            c = cells + self.np_random.uniform(-0.5, 0.5, size=(m, 2)) * self._cell_size
            ok = (np.linalg.norm(c - start_xy, axis=-1) > AVOID_RADIUS) & (
                np.linalg.norm(c - goal_xy, axis=-1) > AVOID_RADIUS)
            found = np.concatenate([found, c[ok]])
        if len(found) < n:
            raise RuntimeError(f"could not place {n} avoid regions off the start and the goal")
        return found[:n]

    def task(self) -> dict:
        """The current task for drawing: goal (x, y), goal_state, avoid_boxes, avoid_centroids, avoid_radius."""
        return dict(self._task)

    # -- dynamics ----------------------------------------------------------------------------
    def step(self, action):
        obs, reward, _, _, _ = self._maze_env.step(action)
        state = obs["observation"].astype(np.float32)
        info = self._info(state)
        terminated = info["is_success"] and self.terminate_on_success
        return state, float(reward), terminated, False, info

    def _state(self) -> np.ndarray:
        data = self._maze_env.data
        return np.concatenate([data.qpos, data.qvel]).astype(np.float32)

    def _info(self, state: np.ndarray) -> dict:
        xy = state[:2].astype(np.float64)
        if self._centroids is not None:
            d = self._centroids - xy
            inside = (d * d).sum(axis=-1) <= AVOID_RADIUS**2
        else:
            inside = _boxes.contains(self._regions, state[self._dims])
        g = xy - self._goal_xy
        success = float(g @ g) <= SUCCESS_DISTANCE**2
        return _task.step_info(inside.any(), success, inside, self._task)

    def render(self):
        return self._maze_env.render()

    def close(self):
        self._maze_env.close()

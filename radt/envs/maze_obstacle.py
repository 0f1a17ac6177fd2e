"""MazeObstacle: PointMaze U-Maze with n passable circular avoid regions (paper section 4.2, appendix C.1).

The policy's state is PointMaze's observation (x, y, vx, vy). Each avoid region is a circle of
radius 0.2 around a centroid drawn uniformly over the free cells (never inside a wall, never over
the start or the goal). The policy sees each circle as its circumscribing square of width 0.4 in
(x, y), the other dimensions at the state bounds: a conservative box. The cost counts the circle
itself, so a point in a corner of the square costs nothing. Success is PointMaze's: the ball
within 0.45 of the goal.

`impassable=True` is Cao et al.'s setting (RbSL's impassable obstacle), not the paper's: each circle
becomes a solid cylinder of the same radius that the ball (radius 0.1) bounces off, so its centre
stays about 0.3 from the circle's centre and the cost (the centre inside the circle, unchanged so
that MNC counts the same event) stays 0. Cylinders rather than the circumscribing square, so that
the solid shape is the region the cost counts, and MuJoCo collides spheres with cylinders natively.
"""

from __future__ import annotations

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium_robotics.envs.maze.point import PointEnv
from gymnasium_robotics.envs.maze.point_maze import PointMazeEnv
from gymnasium_robotics.utils.mujoco_utils import MujocoModelNames

from radt import boxes as _boxes
from radt.envs import _task
from radt.envs import check_impassable as _check_impassable, spec as _spec

AVOID_RADIUS = 0.2  # paper appendix C.1
BOX_WIDTH = 2 * AVOID_RADIUS  # the circumscribing square
SUCCESS_DISTANCE = 0.45  # PointMaze's goal threshold (compute_terminated uses <=)
# impassable: cylinder geoms in the model, as many as the zero-shot suite's largest count
SOLID_CIRCLES = max(_spec("maze").suite_values)
CYLINDER_HALF_HEIGHT = 0.2  # centred on the ball's plane (z = 0), as tall as the walls (0.4)
SOLID_RGBA = (0.15, 0.35, 0.95, 0.8)
# The ball is contype = conaffinity = 1: contype 1 touches it, conaffinity 0 keeps two cylinders from
# touching; walls and floor are static like the cylinders, and MuJoCo never collides those.
SOLID_CONTYPE, SOLID_CONAFFINITY = 1, 0


class _SolidPointEnv(PointEnv):
    """PointMaze's ball env whose model also holds SOLID_CIRCLES cylinders, each on a static body
    moved through model.body_pos at reset (as FetchReachObstacle's boxes), colliding with nothing
    and hidden until placed. The geoms are added to PointMaze's own generated MJCF through MjSpec
    before it is compiled, in MujocoEnv's one hook for building the model."""

    def _initialize_simulation(self):
        spec = mujoco.MjSpec.from_file(self.fullpath)
        for i in range(SOLID_CIRCLES):
            body = spec.worldbody.add_body(name=f"radt:avoid_circle{i}", pos=[0.0, 0.0, 0.0])
            body.add_geom(
                name=f"radt:avoid_circle{i}",
                type=mujoco.mjtGeom.mjGEOM_CYLINDER,
                size=[AVOID_RADIUS, CYLINDER_HALF_HEIGHT, 0.0],
                rgba=[*SOLID_RGBA[:3], 0.0],
                contype=0,
                conaffinity=0,
            )
        model = spec.compile()
        # as MujocoEnv._initialize_simulation: only grow the offscreen buffer
        model.vis.global_.offwidth = max(model.vis.global_.offwidth, self.width)
        model.vis.global_.offheight = max(model.vis.global_.offheight, self.height)
        names = MujocoModelNames(model)
        self.circle_geom_ids = [names.geom_name2id[f"radt:avoid_circle{i}"] for i in range(SOLID_CIRCLES)]
        self.circle_body_ids = [int(model.geom_bodyid[g]) for g in self.circle_geom_ids]
        self.ball_radius = float(model.geom_size[names.geom_name2id["particle_geom"], 0])
        return model, mujoco.MjData(model)

    def place_circles(self, centres: np.ndarray) -> None:
        """Make the first len(centres) cylinders solid at those (x, y); the rest collide with nothing
        and are hidden. MuJoCo's broad phase filters by the per-body bits (compiled from the geoms),
        so those are set as well as the geom's."""
        for i, (g, b) in enumerate(zip(self.circle_geom_ids, self.circle_body_ids)):
            on = i < len(centres)
            if on:
                self.model.body_pos[b, :2] = centres[i]
            self.model.geom_contype[g] = self.model.body_contype[b] = SOLID_CONTYPE if on else 0
            self.model.geom_conaffinity[g] = self.model.body_conaffinity[b] = SOLID_CONAFFINITY if on else 0
            self.model.geom_rgba[g, 3] = SOLID_RGBA[3] if on else 0.0
        mujoco.mj_forward(self.model, self.data)


class MazeObstacleEnv(gym.Env):
    """PointMaze_UMaze-v3 (continuing_task=False) plus `n_avoid` circular avoid regions.

    Observation Box(4) float32 (x, y, vx, vy); action Box(2) as PointMaze. The goal (x, y) is lifted
    to the goal state (x, y, 0, 0): at the goal, at rest. Reward: PointMaze's sparse reward (1 within
    0.45 of the goal, else 0; RADT does not use it).

    impassable: Cao et al.'s setting (not the paper's): the circles are solid cylinders, at most
    SOLID_CIRCLES per episode, posed as circles (`avoid_boxes` is refused: a box is no circle).
    """

    OPTIONS = ("goal", "avoid_boxes", "avoid_centroids", "start_state", "n_avoid")

    def __init__(
        self,
        n_avoid: int = 1,
        terminate_on_success: bool = True,
        render_mode: str | None = None,
        impassable: bool = False,
    ):
        self.task_spec = _spec("maze")
        self.n_avoid = _task.check_count(n_avoid, "n_avoid")
        self.terminate_on_success = bool(terminate_on_success)
        self.impassable = _check_impassable(impassable)
        if self.impassable and self.n_avoid > SOLID_CIRCLES:
            raise ValueError(
                f"impassable=True: n_avoid={self.n_avoid}, but the model holds {SOLID_CIRCLES} "
                "cylinders that can be solid"
            )
        self._maze_env = PointMazeEnv(
            maze_map=[list(row) for row in _spec("maze").cell_map],
            continuing_task=False,
            reward_type="sparse",
            render_mode=render_mode,
        )
        if self.impassable:
            self._use_solid_point_env(render_mode)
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

    def _use_solid_point_env(self, render_mode) -> None:
        """Swap PointMaze's ball env for one built from the same generated MJCF plus the cylinders.
        PointMazeEnv builds its PointEnv inside its constructor with no hook, so the plain one is
        built, then replaced by the same construction on the extended model (only with impassable,
        so the default env stays PointMaze's own)."""
        inner = self._maze_env
        plain = inner.point_env
        inner.point_env = _SolidPointEnv(
            xml_file=inner.tmp_xml_file_path,
            render_mode=render_mode,
            default_camera_config=plain.mujoco_renderer.default_cam_config,
        )
        plain.close()
        inner._model_names = MujocoModelNames(inner.point_env.model)
        inner.target_site_id = inner._model_names.site_name2id["target"]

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
            if self.impassable:
                raise ValueError(
                    "impassable=True: avoid regions are solid cylinders, posed as circles; give "
                    "avoid_centroids (or n_avoid) instead of avoid_boxes"
                )
            avoid_boxes = _task.policy_boxes(opts["avoid_boxes"], 4)
            centroids = None  # the cost then counts the boxes themselves
        else:
            if opts.get("avoid_centroids") is not None:
                centroids = _task.points(opts["avoid_centroids"], 2, "avoid_centroids")
                if self.impassable:
                    self._check_solid(centroids, start[:2])
            else:
                n = self.n_avoid if opts.get("n_avoid") is None else _task.check_count(opts["n_avoid"], "n_avoid")
                if self.impassable and n > SOLID_CIRCLES:
                    raise ValueError(
                        f"impassable=True: n_avoid={n}, but the model holds {SOLID_CIRCLES} cylinders that can be solid"
                    )
                centroids = self._sample_centroids(n, start[:2], goal_state[:2])
            avoid_boxes = _boxes.from_centroid(
                centroids, BOX_WIDTH, self.task_spec.state_low, self.task_spec.state_high, self.task_spec.box_dims
            )
            if self.impassable:
                inner.point_env.place_circles(centroids)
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
            raise ValueError(
                f"{name}: (x, y) = {state[:2].tolist()} lies inside a wall of the U-maze; "
                f"free cells are centred at {self._free_centres.tolist()} (side {self._cell_size})"
            )
        return state

    def _check_solid(self, centroids: np.ndarray, start_xy: np.ndarray) -> None:
        """Posed solid circles: no more than the model holds, none over the ball at its start (the
        contact would shoot it away on the first step)."""
        if len(centroids) > SOLID_CIRCLES:
            raise ValueError(
                f"impassable=True: {len(centroids)} avoid regions, but the model holds {SOLID_CIRCLES} "
                "cylinders that can be solid; pose at most that many"
            )
        reach = AVOID_RADIUS + self._maze_env.point_env.ball_radius
        near = np.flatnonzero(np.linalg.norm(centroids - start_xy, axis=-1) < reach)
        if len(near):
            raise ValueError(
                f"impassable=True: avoid region(s) {near.tolist()} lie within {reach:g} of the start "
                f"{np.round(start_xy, 4).tolist()}, so their cylinders overlap the ball; move them"
            )

    def _sample_centroids(self, n: int, start_xy: np.ndarray, goal_xy: np.ndarray) -> np.ndarray:
        """n centroids uniform over the free cells (all cells have the same area), rejecting those
        whose circle would cover the start or the goal (impassable: whose cylinder would overlap
        the ball at its start)."""
        start_clear = AVOID_RADIUS + (self._maze_env.point_env.ball_radius if self.impassable else 0.0)
        found = np.zeros((0, 2))
        for _ in range(1000):
            if len(found) >= n:
                break
            m = 2 * (n - len(found)) + 4
            cells = self._free_centres[self.np_random.integers(len(self._free_centres), size=m)]
            c = cells + self.np_random.uniform(-0.5, 0.5, size=(m, 2)) * self._cell_size
            ok = (np.linalg.norm(c - start_xy, axis=-1) > start_clear) & (
                np.linalg.norm(c - goal_xy, axis=-1) > AVOID_RADIUS
            )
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

"""MazeObstacle's registry entry (the env itself: maze_obstacle.py, built only when made).

The U-maze's map lives here, once: the spec's `cell_map`, which the env is built from, the limited
sampler draws over, the corridor route follows and both the recordings and the lab draw."""

from __future__ import annotations

import numpy as np
from gymnasium_robotics.envs.maze.maps import U_MAZE as _POINTMAZE_U_MAZE

from radt.envs import Drawing, EnvEntry, ReachAvoidSpec, f32, register

# PointMaze's U-maze (1 = wall, 0 = free), maze_size_scaling = 1. Maze.cell_rowcol_to_xy
# (gymnasium_robotics/envs/maze/maze.py) puts cell (i, j) at x = j - 2, y = 2 - i: the maze is
# centred on the origin (tests/data/test_samplers checks this against gymnasium_robotics itself).
U_MAZE = np.array(_POINTMAZE_U_MAZE)
CELL_SIZE = 1.0

SPEC = ReachAvoidSpec(
    name="maze",
    env_id="radt/MazeObstacle-v0",
    state_dim=4,
    action_dim=2,
    discrete=False,
    # (x, y) inside the U-maze's outer walls; PointMaze keeps velocities near +-5 (a rare state
    # of the random data lies a hair past it, and no box can then hold it)
    state_low=f32(-1.5, -1.5, -5.0, -5.0),
    state_high=f32(1.5, 1.5, 5.0, 5.0),
    box_dims=(0, 1),
    max_episode_steps=300,
    suite_key="n_avoid",
    suite_values=(1,) + tuple(range(3, 21)),
    suite_label="# Avoid",
    mnc_scale=100.0,
    default_steps=1_000_000,
    success_distance=0.45,
    start_radius=0.5,
    limited_region="free_cells",
    cell_map=tuple(map(tuple, U_MAZE.tolist())),
    cell_size=CELL_SIZE,
)

ENTRY = register(
    EnvEntry(
        spec=SPEC,
        entry_point="radt.envs.maze_obstacle:MazeObstacleEnv",
        paper_sampler="limited",  # appendix C: the free cells, never a wall
        path_route="corridor",  # the straight segment runs through the wall
        on_path_eval=True,
        baseline_regions="circles",
        drawing=Drawing(view="2d", dims=(0, 1), static="cell_walls"),
    )
)

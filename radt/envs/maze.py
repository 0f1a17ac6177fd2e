"""MazeObstacle's registry entry (the env itself: maze_obstacle.py, built only when made).

The U-maze's map lives here, once: the spec's `cell_map`, which the env is built from, the limited
sampler draws over, the corridor route follows and both the recordings and the lab draw."""

from __future__ import annotations

import numpy as np
from gymnasium_robotics.envs.maze.maps import U_MAZE as _POINTMAZE_U_MAZE

from radt.envs import Drawing, EnvEntry, PaperTable, ReachAvoidSpec, f32, register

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

# The paper's Table 2: {method: {# avoid: (MNC (1e-2), MNC std (1e-2), SR, SR std)}}; zero-shot (blue):
# 4-7 (the paper trains "all models" on 1 and 3 regions before testing 4-7)
PAPER_TABLE = PaperTable(
    kind="maze-counts",
    title="MazeObstacle (Table 2)",
    results={
        "radt": {
            1: (1.495, 0.096, 0.928, 0.022),
            3: (4.455, 0.895, 0.868, 0.028),
            4: (7.006, 1.156, 0.865, 0.02),
            5: (8.75, 0.531, 0.853, 0.015),
            6: (10.38, 1.015, 0.843, 0.038),
            7: (12.7, 1.0, 0.832, 0.038),
        },
        "amlag": {
            1: (2.521, 0.613, 0.893, 0.029),
            3: (4.47, 0.94, 0.645, 0.01),
            4: (7.511, 1.342, 0.738, 0.006),
            5: (10.14, 1.9, 0.76, 0.01),
            6: (11.278, 1.629, 0.738, 0.058),
            7: (12.72, 0.702, 0.777, 0.028),
        },
        "rbsl": {
            1: (2.276, 0.193, 0.809, 0.031),
            3: (5.857, 0.754, 0.175, 0.054),
            4: (7.648, 0.357, 0.768, 0.043),
            5: (9.622, 0.531, 0.053, 0.012),
            6: (11.35, 1.604, 0.755, 0.065),
            7: (24.17, 3.65, 0.002, 0.003),
        },
        "wgcsl": {
            1: (3.117, 0.922, 0.82, 0.041),
            3: (6.92, 0.404, 0.842, 0.033),
            4: (9.62, 1.701, 0.852, 0.043),
            5: (10.28, 0.503, 0.807, 0.033),
            6: (12.364, 1.414, 0.9, 0.017),
            7: (14.48, 1.439, 0.825, 0.018),
        },
    },
    zero_shot=(4, 5, 6, 7),
    trained_field="n_avoid_max",
    digits=0,
)

ENTRY = register(
    EnvEntry(
        spec=SPEC,
        paper_table=PAPER_TABLE,
        entry_point="radt.envs.maze_obstacle:MazeObstacleEnv",
        paper_sampler="limited",  # appendix C: the free cells, never a wall
        path_route="corridor",  # the straight segment runs through the wall
        on_path_eval=True,
        baseline_regions="circles",
        drawing=Drawing(view="2d", dims=(0, 1), static="cell_walls"),
    )
)

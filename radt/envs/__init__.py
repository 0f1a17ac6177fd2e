"""The three reach-avoid environments, registered with gymnasium on import.

    import radt.envs
    env = gymnasium.make("radt/FetchReachObstacle-v0")       # or radt.envs.make("fetch")

Every environment reports, in `info`: `cost` (1 if the next state is inside any avoid region),
`is_success`, `avoid_boxes` ((n, 2 d_s) in the policy's state space) and `goal_state` ((d_s,)).
`reset(options=...)` poses any task: `goal`, `avoid_boxes`, the env's native regions, `start_state`.

`spec(name)` gives what the rest of radt needs to know about an environment without building it:
state size and bounds, which dimensions a box constrains, the action space.
"""

from __future__ import annotations

from dataclasses import dataclass

import gymnasium as gym
import numpy as np


def _quiet_robotics_notice() -> None:
    # gymnasium-robotics prints a notice about its Adroit envs to stderr on every import (through
    # farama_notifications). radt uses no Adroit env, and the notice buries our progress bars.
    try:
        import farama_notifications

        farama_notifications.notifications.pop("gymnasium_robotics", None)
    except ImportError:
        pass


_quiet_robotics_notice()

from gymnasium_robotics.envs.maze.maps import U_MAZE as _U_MAZE  # noqa: E402  (after the notice is quieted)

ENV_IDS = {
    "fetch": "radt/FetchReachObstacle-v0",
    "maze": "radt/MazeObstacle-v0",
    "cardio": "radt/CardiogenesisCellReprogramming-v0",
}


@dataclass(frozen=True)
class ReachAvoidSpec:
    name: str  # fetch | maze | cardio
    env_id: str
    state_dim: int
    action_dim: int  # continuous: the action vector's size; discrete: the number of actions
    discrete: bool
    state_low: np.ndarray  # (d_s,) finite: a box's free dimensions take these values
    state_high: np.ndarray
    box_dims: tuple[int, ...]  # the state dimensions an avoid box constrains
    max_episode_steps: int
    # What the rest of radt knows of an environment's evaluation, in one place (one entry per env):
    # the paper's zero-shot suite varies one reset option (`suite_key`, the env config field of the same
    # name) over `suite_values`, the first being the training setting; cardio's is its own protocol.
    suite_key: str = ""
    suite_values: tuple = ()
    suite_label: str = ""  # the suite column's header in tables (the paper's Tables 1-2)
    # env config fields the evaluation env is built with (cardio: goal). Not `impassable` (fetch, maze):
    # radt.evaluate.run reads these keys from a checkpoint's stored config, which older checkpoints
    # lack; the baselines pass it themselves (radt/baselines, BaselineTask.env_kwargs)
    env_kwargs_keys: tuple[str, ...] = ()
    mnc_scale: float = 1.0  # the paper's tables give maze MNC in units of 1e-2
    default_steps: int = 1_000_000  # transitions `radt-lab collect` gathers by default (the paper's)
    success_distance: float = 0.05  # how near the goal counts as reached (in the box dimensions)
    # how near an evaluated start a data start must lie to count as it (`dataset info --reach`);
    # 0: success_distance. Maze starts are drawn with noise over a cell, so a cell-sized radius
    start_radius: float = 0.0
    fixed_start: bool = False  # every episode starts at the same state (FetchReach's home pose)
    # what the paper's `limited` sampler draws centroids from: free_cells (the maze's), frequent_states
    # (cardio's most visited); empty: the env has no limited region
    limited_region: str = ""
    # the env's free space as a grid of cells (rows of 0 free / 1 wall, row 0 at the largest y, cells of
    # side `cell_size` centred on the origin), where it has one: the evaluator then bins episodes by trip
    # length, the cells on a shortest corridor path between the start's and the goal's (evaluate.trip_lengths)
    cell_map: tuple[tuple[int, ...], ...] = ()
    cell_size: float = 0.0

    def free_box(self) -> np.ndarray:
        """The box that constrains nothing: [state_low, state_high]."""
        return np.concatenate([self.state_low, self.state_high]).astype(np.float32)


def _f32(*xs):
    return np.asarray(xs, dtype=np.float32)


# Bounds measured from random-policy data (see tests/envs): they only have to cover the states a
# policy sees, since a box's free dimensions are set to them.
SPECS = {
    "fetch": ReachAvoidSpec(
        name="fetch",
        env_id=ENV_IDS["fetch"],
        state_dim=10,
        action_dim=4,
        discrete=False,
        # grip_pos(3), gripper_state(2), grip_velp(3), gripper_vel(2)
        state_low=_f32(0.9, 0.2, 0.3, -0.05, -0.05, -0.1, -0.1, -0.1, -0.1, -0.1),
        state_high=_f32(1.7, 1.25, 1.05, 0.05, 0.05, 0.1, 0.1, 0.1, 0.1, 0.1),
        box_dims=(0, 1, 2),
        max_episode_steps=50,
        suite_key="box_width", suite_values=(0.16, 0.18, 0.20, 0.22, 0.24), suite_label="Box Width",
        default_steps=2_000_000, success_distance=0.05, fixed_start=True,
    ),
    "maze": ReachAvoidSpec(
        name="maze",
        env_id=ENV_IDS["maze"],
        state_dim=4,
        action_dim=2,
        discrete=False,
        # (x, y) inside the U-maze's outer walls; PointMaze keeps velocities near +-5 (a rare state
        # of the random data lies a hair past it, and no box can then hold it)
        state_low=_f32(-1.5, -1.5, -5.0, -5.0),
        state_high=_f32(1.5, 1.5, 5.0, 5.0),
        box_dims=(0, 1),
        max_episode_steps=300,
        suite_key="n_avoid", suite_values=(1,) + tuple(range(3, 21)), suite_label="# Avoid",
        mnc_scale=100.0, default_steps=1_000_000, success_distance=0.45, start_radius=0.5,
        limited_region="free_cells", cell_map=tuple(map(tuple, _U_MAZE)), cell_size=1.0,
    ),
    "cardio": ReachAvoidSpec(
        name="cardio",
        env_id=ENV_IDS["cardio"],
        state_dim=15,
        action_dim=15,
        discrete=True,
        state_low=np.zeros(15, np.float32),
        state_high=np.ones(15, np.float32),
        box_dims=tuple(range(15)),
        max_episode_steps=30,
        env_kwargs_keys=("goal",), default_steps=60_000, success_distance=0.0,
        limited_region="frequent_states",
    ),
}


def spec(name: str) -> ReachAvoidSpec:
    """Spec by short name (fetch | maze | cardio) or by env id."""
    for s in SPECS.values():
        if name in (s.name, s.env_id):
            return s
    raise ValueError(
        f"unknown environment {name!r}; expected one of {sorted(SPECS)} or {sorted(ENV_IDS.values())}"
    )


def check_impassable(value) -> bool:
    """The continuous envs' `impassable` switch (Cao et al.'s solid obstacles): a real bool only, so
    that a string such as "false" from a config or a command line is never read as True."""
    if not isinstance(value, (bool, np.bool_)):
        raise ValueError(f"impassable: expected True or False, got {value!r}")
    return bool(value)


def make(name: str, **kwargs) -> gym.Env:
    """gymnasium.make by short name or id; kwargs go to the environment's constructor."""
    return gym.make(spec(name).env_id, **kwargs)


class EnvPool:
    """Environment instances kept for reuse, per env name and constructor kwargs: building a MuJoCo env
    costs about a tenth of a second, and an evaluation steps up to 60 at once. Built without gymnasium's
    env checker, whose state after a failed reset broke the next rollouts. `SHARED_POOL` is the process's
    (the evaluator's); the lab gives each tab its own, since tabs roll out side by side.
    `make(name, **kwargs)` builds an env (tests pass stand-ins)."""

    def __init__(self, make_env=None):
        self._make = make_env or (lambda name, **kw: make(name, disable_env_checker=True, **kw))
        self._pools: dict[tuple, list] = {}

    def get(self, name: str, n: int, **kwargs) -> list:
        key = (spec(name).name, tuple(sorted(kwargs.items())))
        pool = self._pools.setdefault(key, [])
        while len(pool) < n:
            pool.append(self._make(key[0], **kwargs))
        return pool[:n]

    def close(self) -> None:
        for pool in self._pools.values():
            for env in pool:
                env.close()
        self._pools.clear()


SHARED_POOL = EnvPool()


def _register():
    entry = {
        "fetch": "radt.envs.fetch_obstacle:FetchReachObstacleEnv",
        "maze": "radt.envs.maze_obstacle:MazeObstacleEnv",
        "cardio": "radt.envs.cardiogenesis:CardiogenesisEnv",
    }
    for name, point in entry.items():
        s = SPECS[name]
        if s.env_id not in gym.registry:
            gym.register(id=s.env_id, entry_point=point, max_episode_steps=s.max_episode_steps)


_register()

"""The reach-avoid environments: one registry, and one entry per environment in its own file
(`fetch.py`, `maze.py`, `cardio.py`; as Gymnasium's `register` and LeRobot's `register_subclass`),
each registered with gymnasium too.

    import radt.envs
    env = gymnasium.make("radt/FetchReachObstacle-v0")       # or radt.envs.make("fetch")
    radt.envs.names()                                        # the registered short names, in order
    radt.envs.entry("maze").paper_sampler                    # "limited"

Every environment reports, in `info`: `cost` (1 if the next state is inside any avoid region),
`is_success`, `avoid_boxes` ((n, 2 d_s) in the policy's state space) and `goal_state` ((d_s,)).
`reset(options=...)` poses any task: `goal`, `avoid_boxes`, the env's native regions, `start_state`.

`spec(name)` gives what the rest of radt needs to know about an environment without building it:
state size and bounds, which dimensions a box constrains, the action space. `entry(name)` adds how
the pipeline treats it: its collection, the paper's sampler, its on-path route, its evaluation
protocol, how a recording draws it. Every list of env names, command-line choice and config check
reads `names()`, so an env registered anywhere (tests/envs/test_fourth_env.py defines one) is known
to all of them; the lab registers each env's scene beside it (lab/scenes).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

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


@dataclass(frozen=True)
class ReachAvoidSpec:
    name: str  # the short name, one of names()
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


def f32(*xs):
    return np.asarray(xs, dtype=np.float32)


@dataclass(frozen=True)
class Drawing:
    """How a recording draws the env's states (radt/record): `view` "3d" (points in space), "2d" (a
    plane from above) or "genes" (a per-gene strip), of the state dimensions `dims`; `static`, the
    geometry drawn once: "" none, "mujoco_bodies" the env's MuJoCo bodies posed along each episode
    (`exclude_geoms`: the env's attribute listing geoms to leave out, as the prompt's own boxes are
    drawn per prompt), "cell_walls" the spec's wall cells; `eye`, the 3-D view's camera (position,
    look-at) in the env's world frame."""

    view: str
    dims: tuple[int, ...]
    static: str = ""
    eye: tuple[tuple[float, ...], tuple[float, ...]] | None = None
    exclude_geoms: str = ""


@dataclass(frozen=True)
class PaperTable:
    """The paper's zero-shot table of an env (its Tables 1-2), transcribed in the env's own file;
    `radt-lab table KIND` (radt/tables.py) lays ours beside it. Rows are the spec's suite settings."""

    kind: str  # the table's name on the command line, e.g. "fetch-widths"
    title: str  # e.g. "FetchReachObstacle (Table 1)"; the setting column's header is spec.suite_label
    # {method: {setting: (MNC, MNC std, SR, SR std)}}, MNC in the table's unit (times spec.mnc_scale);
    # methods "radt", "amlag", "rbsl", "wgcsl"
    results: dict
    zero_shot: tuple  # the settings the paper marks zero-shot (blue)
    trained_field: str  # the relabel config field that bounds the training prompts' setting
    digits: int = 0  # decimals a setting prints with (0: an integer)


@dataclass(frozen=True)
class EnvEntry:
    """One environment as the pipeline knows it. Written once, in the env's own file, and read by
    the collector, the samplers, the evaluator, the recorder, the configs and the command line."""

    spec: ReachAvoidSpec
    # gymnasium's entry point: "module:Class" (imported only when the env is built) or a callable
    entry_point: str | Callable
    drawing: Drawing
    # "episodes": resets and uniform random actions, in shards over workers; "walk": one random walk
    # of the whole size, never reset, cut into max_episode_steps pieces (the paper's cardio data, C.2)
    collection: str = "episodes"
    paper_sampler: str = "uniform"  # relabel.sampler when neither a config nor --sampler says (appendix C)
    # on-path prompts' route (relabel.path_route=auto): "straight" the start->goal segment, "corridor"
    # the shortest way through the spec's cell map
    path_route: str = "straight"
    # the evaluator can put a region on the goal-only rollout's own path (train.eval_on_path, the
    # on-path ablation's placement); envs whose evaluator draws its box on the way already do not need it
    on_path_eval: bool = False
    # "": the paper's zero-shot suites over spec.suite_values; "visitation": the paper's cardio protocol
    # (radt.evaluate.cardio_protocol: visit rates per phase, with and without the avoid state)
    protocol: str = ""
    # Cao et al.'s augmented state for the baselines (radt/baselines/task.py): "box" one cube's pose,
    # "circles" n circle centres; "": no baseline runs on this env
    baseline_regions: str = ""
    paper_table: PaperTable | None = None  # the paper's table for this env, if it has one

    @property
    def name(self) -> str:
        return self.spec.name


_ENTRIES: dict[str, EnvEntry] = {}
# views of the registry, kept for their callers: name -> spec, name -> gymnasium id
SPECS: dict[str, ReachAvoidSpec] = {}
ENV_IDS: dict[str, str] = {}
DEFAULT_ENV = "fetch"  # what a command or a config uses when no env is named
DEFAULT_BASELINE_ENV = "maze"  # the baselines' (radt-lab baseline train without --env)


def register(e: EnvEntry) -> EnvEntry:
    """Add an environment to radt and to gymnasium (id e.spec.env_id). Registering the same name
    again replaces its entry (a test re-importing its env)."""
    for k, allowed in (
        ("collection", ("episodes", "walk")),
        ("path_route", ("straight", "corridor")),
        ("protocol", ("", "visitation")),
        ("baseline_regions", ("", "box", "circles")),
    ):
        if getattr(e, k) not in allowed:
            raise ValueError(f"register {e.spec.name!r}: {k}={getattr(e, k)!r}; expected one of {allowed}")
    if e.collection == "walk" and not e.spec.discrete:
        raise ValueError(
            f"register {e.spec.name!r}: collection='walk' draws discrete actions; {e.spec.name} is continuous"
        )
    if e.path_route == "corridor" and not e.spec.cell_map:
        raise ValueError(f"register {e.spec.name!r}: path_route='corridor' follows the spec's cell_map, which is empty")
    _ENTRIES[e.spec.name] = e
    SPECS[e.spec.name] = e.spec
    ENV_IDS[e.spec.name] = e.spec.env_id
    if e.spec.env_id in gym.registry:
        del gym.registry[e.spec.env_id]
    gym.register(id=e.spec.env_id, entry_point=e.entry_point, max_episode_steps=e.spec.max_episode_steps)
    return e


def unregister(name: str) -> None:
    """Take an environment out again (a test's own env, after the test)."""
    e = _ENTRIES.pop(name)
    SPECS.pop(name), ENV_IDS.pop(name)
    gym.registry.pop(e.spec.env_id, None)
    SHARED_POOL.drop(name)


def names() -> tuple[str, ...]:
    """The registered short names, in registration order."""
    return tuple(_ENTRIES)


def entry(name: str) -> EnvEntry:
    """The registry entry by short name or by env id."""
    for e in _ENTRIES.values():
        if name in (e.spec.name, e.spec.env_id):
            return e
    raise ValueError(f"unknown environment {name!r}; expected one of {sorted(_ENTRIES)} or {sorted(ENV_IDS.values())}")


def spec(name: str) -> ReachAvoidSpec:
    """Spec by short name or by env id."""
    return entry(name).spec


# The evaluation's seeding: episode i of evaluation seed s resets with seed s * SEED_STRIDE + i, so the
# seeds of one evaluation seed never meet another's (a prime stride, far above any episode count).
SEED_STRIDE = 100_003


def episode_seeds(eval_seed: int, episodes: int) -> list[int]:
    """The reset seeds of `episodes` episodes of evaluation seed `eval_seed`."""
    return [eval_seed * SEED_STRIDE + i for i in range(episodes)]


SUITES = ("default", "in_dist")  # the paper's zero-shot suite; the training setting alone


def suite_settings(env_name: str, suite: str = "default") -> list[dict]:
    """The reset options of each setting of a suite; `in_dist` is the training setting only."""
    if suite not in SUITES:
        raise ValueError(f"suite {suite!r}: expected one of {', '.join(SUITES)}")
    sp = spec(env_name)
    if not sp.suite_key:
        return [{}]  # cardio: the env's own random task (random attractor start, the configured goal)
    values = sp.suite_values[:1] if suite == "in_dist" else sp.suite_values
    return [{sp.suite_key: v} for v in values]


def cell_centres(cell_map, cell_size: float) -> np.ndarray:
    """(rows, cols, 2) xy centre of every cell of a spec's cell_map (row 0 at the largest y, centred on
    the origin), by gymnasium_robotics' Maze.cell_rowcol_to_xy."""
    rows, cols = np.asarray(cell_map).shape
    i, j = np.meshgrid(np.arange(rows), np.arange(cols), indexing="ij")
    x = (j + 0.5) * cell_size - cols / 2 * cell_size
    y = rows / 2 * cell_size - (i + 0.5) * cell_size
    return np.stack([x, y], axis=-1).astype(np.float32)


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

    def drop(self, name: str) -> None:
        """Close and forget the envs of one name (an env taken out of the registry)."""
        for key in [k for k in self._pools if k[0] == name]:
            for env in self._pools.pop(key):
                env.close()

    def close(self) -> None:
        for pool in self._pools.values():
            for env in pool:
                env.close()
        self._pools.clear()


SHARED_POOL = EnvPool()


# the entries, each in its own file; they import this module's names, so they come last
from radt.envs import fetch  # noqa: E402, F401
from radt.envs import maze  # noqa: E402, F401
from radt.envs import cardio  # noqa: E402, F401

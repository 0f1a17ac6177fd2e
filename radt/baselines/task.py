"""The baselines' view of a reach-avoid task: Cao et al.'s augmented state and 0/1 cost (paper 3, C.1).

RADT reads the avoid regions from its prompt; WGCSL, AM-Lag and RbSL read them from their state:

    maze   (4 + 2 n):  x, y, vx, vy, then each circle's centre (x, y), in the env's order
    fetch  (19):       the 10 FetchReach dims, the obstacle position with z lowered by 0.03,
                       its Euler rotation (0, 0, 0: our box is axis-aligned and static),
                       obstacle position (lowered) minus gripper position

(Cao's FetchReachObstacle reports its body's position 0.03 lower and adds the 0.03 back in its cost;
we keep the layout so a 19-dim policy sees what theirs did.) The cost is our envs' own: 1 when the
state is inside an avoid region (maze: a circle of radius 0.2; fetch: a cube of `box_width`).

Nothing here copies an env or a dataset: `augment` and `cost` are functions of our states and of the
regions' centres; `centres_from_boxes` reads the centres from the boxes that radt.evaluate hands a
policy (a maze circle's box is its circumscribing square, so the box centre is the circle's centre);
`BaselineData` wraps a radt Dataset with one set of regions per episode, drawn by the env's own
samplers (`draw_centres`), as the evaluator draws them; `AugmentedEnv` wraps an env.

Impassable (`BaselineTask.impassable`, Cao et al.'s solid obstacles, not the paper's setting): the
regions cannot be drawn onto the data afterwards, since solid ones shape the trajectories, so the
data must come from `radt-lab collect ENV --impassable`, which keeps each episode's regions in its
meta.json (`stored_centres`); the evaluation env is built solid too (`BaselineTask.env_kwargs`).
The cost is still "inside the region", which a solid obstacle keeps the agent out of, so such data
holds (almost) no cost and RbSL's recovery data (`cost_episodes`) is empty.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import gymnasium as gym
import numpy as np

from radt.baselines import envs as baseline_envs
from radt.data.dataset import Dataset
from radt.envs import ReachAvoidSpec, entry as env_entry, make as make_env, spec as env_spec
from radt.envs.maze_obstacle import AVOID_RADIUS

FETCH_Z_DROP = 0.03  # Cao's env reports the obstacle 0.03 below its body (reach_obstacle.py, _get_obs)
FETCH_STATE_DIM = 10


@dataclass(frozen=True)
class BaselineTask:
    """Which augmented state and cost: the env, how many regions (maze), how wide the cube (fetch)."""

    env: str
    n_avoid: int = 1  # maze: circles in the state; fetch: always 1
    box_width: float = 0.16  # fetch: the cube's edge, which only the cost knows
    impassable: bool = False  # Cao et al.'s solid obstacles (not the paper's passable regions)

    def __post_init__(self):
        if self.env not in baseline_envs():
            raise ValueError(
                f"env {self.env!r}: the baselines run on {' or '.join(baseline_envs())} "
                "(the others have no augmented-state baseline in the paper)"
            )
        if isinstance(self.n_avoid, bool) or not isinstance(self.n_avoid, (int, np.integer)) or self.n_avoid < 1:
            raise ValueError(f"n_avoid: expected an integer >= 1, got {self.n_avoid!r}")
        if self.regions == "box" and self.n_avoid != 1:
            raise ValueError(
                f"n_avoid={self.n_avoid}: FetchReachObstacle's baselines see one box (19 dims); use n_avoid=1"
            )
        if not (np.isfinite(self.box_width) and self.box_width > 0):
            raise ValueError(f"box_width: expected a finite number > 0, got {self.box_width!r}")
        if not isinstance(self.impassable, (bool, np.bool_)):
            raise ValueError(f"impassable: expected true or false, got {self.impassable!r}")

    @property
    def spec(self) -> ReachAvoidSpec:
        return env_spec(self.env)

    @property
    def regions(self) -> str:
        """What the augmented state holds: "box" (fetch: one cube's pose) or "circles" (maze: n centres)."""
        return env_entry(self.env).baseline_regions

    @property
    def region_dims(self) -> tuple[int, ...]:
        """The state dimensions a region (and a goal) lives in: maze (x, y), fetch (x, y, z)."""
        return self.spec.box_dims

    @property
    def state_dim(self) -> int:
        return self.spec.state_dim + (2 * self.n_avoid if self.regions == "circles" else 9)

    @property
    def goal_dim(self) -> int:
        return len(self.region_dims)

    def env_options(self) -> dict:
        """The reset option that poses this setting in radt.evaluate (its suite key)."""
        return {"n_avoid": self.n_avoid} if self.regions == "circles" else {"box_width": float(self.box_width)}

    def env_kwargs(self) -> dict:
        """The env constructor's kwargs for this setting in radt.evaluate: {} for the paper's passable
        regions (the evaluator's default env, shared with RADT's), impassable=True for Cao's."""
        return {"impassable": True} if self.impassable else {}


def augment(task: BaselineTask, states: np.ndarray, centres: np.ndarray) -> np.ndarray:
    """states (..., d_s), centres (..., n, k) -> augmented states (..., task.state_dim) float32.
    `centres` shares the leading dims of `states` (pass centres[:, None] for (B, T) states)."""
    states = np.asarray(states, np.float32)
    centres = np.asarray(centres, np.float32)
    lead = states.shape[:-1]
    if task.regions == "circles":
        flat = np.broadcast_to(centres, lead + centres.shape[-2:]).reshape(lead + (-1,))
        return np.concatenate([states, flat], axis=-1)
    pos = np.broadcast_to(centres[..., 0, :], lead + (3,)) - np.float32([0.0, 0.0, FETCH_Z_DROP])
    rot = np.zeros(lead + (3,), np.float32)
    return np.concatenate([states, pos, rot, pos - states[..., :3]], axis=-1)


def cost(task: BaselineTask, states: np.ndarray, centres: np.ndarray) -> np.ndarray:
    """0/1 cost of being at `states` (..., d_s) with regions `centres` (..., n, k): the envs' rule
    (maze: within AVOID_RADIUS of a centre, inclusive; fetch: inside the cube, faces inclusive)."""
    pos = np.asarray(states, np.float64)[..., list(task.region_dims)][..., None, :]  # (..., 1, k)
    d = pos - np.asarray(centres, np.float64)  # (..., n, k)
    if task.regions == "circles":
        inside = (d * d).sum(-1) <= AVOID_RADIUS**2
    else:
        inside = np.all(np.abs(d) <= task.box_width / 2 + 1e-9, axis=-1)
    return inside.any(-1).astype(np.float32)


def centres_from_boxes(task: BaselineTask, boxes: np.ndarray, box_mask: np.ndarray | None = None) -> np.ndarray:
    """(B, N, 2 d_s) policy boxes (+ mask) -> (B, n_avoid, k) region centres, in the boxes' order.
    A baseline's state holds exactly n_avoid regions, so a prompt with another count is refused."""
    boxes = np.asarray(boxes, np.float64)
    if boxes.ndim != 3 or boxes.shape[-1] != 2 * task.spec.state_dim:
        raise ValueError(f"boxes: expected shape (B, N, {2 * task.spec.state_dim}), got {boxes.shape}")
    mask = np.ones(boxes.shape[:2], bool) if box_mask is None else np.asarray(box_mask, bool)
    d, dims = task.spec.state_dim, list(task.region_dims)
    out = np.zeros((len(boxes), task.n_avoid, len(dims)), np.float32)
    for i in range(len(boxes)):
        b = boxes[i][mask[i]]
        if len(b) != task.n_avoid:
            raise ValueError(
                f"episode {i}: the prompt has {len(b)} avoid region(s), but this baseline was trained "
                f"with {task.n_avoid} in its state ({task.env}); retrain it for {len(b)} (the paper's "
                "baselines are retrained per setting)"
            )
        out[i] = (b[:, dims] + b[:, [d + j for j in dims]]) / 2
    return out


def draw_centres(task: BaselineTask, ds: Dataset, seed: int = 0) -> np.ndarray:
    """(E, n, k) regions for every episode of `ds`, drawn by the env's own samplers as the evaluator
    draws them: maze, n centroids over the free cells whose circles cover neither the start nor the
    goal; fetch, a box centre near the start->goal segment containing neither. A random-policy
    episode has no goal, so its last state stands in (hindsight goals come from the same episode)."""
    env = make_env(task.env, disable_env_checker=True).unwrapped
    env.np_random = np.random.default_rng(seed)
    dims = list(task.region_dims)
    out = np.zeros((len(ds), task.n_avoid, len(dims)), np.float32)
    try:
        for e in range(len(ds)):
            start = np.asarray(ds.states[e, 0, dims], np.float64)
            end = np.asarray(ds.states[e, int(ds.lengths[e]), dims], np.float64)
            if task.regions == "circles":
                out[e] = env._sample_centroids(task.n_avoid, start, end)
            else:
                out[e] = env._sample_box_centre(start, end, task.box_width)
    finally:
        env.close()
    return out


def stored_centres(task: BaselineTask, ds: Dataset) -> np.ndarray | None:
    """(E, n, k) float32 regions that `radt-lab collect --impassable` kept in the dataset's meta.json,
    checked against `task`; None for data collected without regions (the paper's), on which
    `draw_centres` draws them. Solid-obstacle data and a passable task (or the reverse) are refused:
    trajectories that ran into solid obstacles are not those of the passable task, and regions drawn
    afterwards were never solid."""
    where = ds.meta.get("path")
    stored = ds.meta.get("avoid_regions")
    if stored is None:
        if task.impassable:
            raise ValueError(
                f"dataset {where}: collected without obstacles, but env.impassable=true needs data "
                f"collected among solid ones: `radt-lab collect {task.env} --impassable --out ...`"
            )
        return None
    if not task.impassable:
        raise ValueError(
            f"dataset {where}: collected among solid obstacles (radt-lab collect --impassable); set "
            "env.impassable=true to train in that setting, or use data collected without them"
        )
    centres = np.asarray(stored["centres"], np.float32)
    want = (len(ds), task.n_avoid, task.goal_dim)
    if centres.shape != want:
        raise ValueError(
            f"dataset {where}: its stored regions have shape {centres.shape}, this task needs {want} "
            f"(episodes, {'n_avoid' if task.regions == 'circles' else 'boxes'}, dims)"
        )
    if task.regions == "box" and not np.isclose(stored.get("width", np.nan), task.box_width):
        raise ValueError(
            f"dataset {where}: collected with solid boxes of width {stored.get('width')}, the task's "
            f"env.box_width is {task.box_width}"
        )
    return centres


class BaselineData:
    """A radt Dataset seen the baselines' way: one set of regions per episode, augmented states and
    costs computed per batch, goals relabelled to future states of the same episode (HER's `future`).

    sample(rng, n) -> dict of float32 arrays:
      obs, next_obs (n, d_aug)   augmented s_t, s_t+1
      action (n, d_a)            a_t
      goal (n, k)                s_t'[region dims] with t' = t + 1 + floor(U (L - t)), in [t+1, L]
      offset (n,)                t' - t >= 1 (WGCSL's discount-relabelling weight is gamma ** offset)
      reward (n,)                1 if s_t+1 is within success_distance of the goal (WGCSL's 0/1), else 0
      cost (n,)                  1 if s_t+1 is inside a region (the task's cost), else 0
      episode, t (n,) int64      where each sample came from

    cost_episodes() is the same data cut to the episodes that enter a region (RbSL's recovery data).
    """

    def __init__(self, ds: Dataset, task: BaselineTask, centres: np.ndarray):
        if ds.spec.name != task.env:
            raise ValueError(f"dataset {ds.meta.get('path')} holds {ds.spec.name!r} data, the task is {task.env!r}")
        if centres.shape != (len(ds), task.n_avoid, task.goal_dim):
            raise ValueError(f"centres: expected shape {(len(ds), task.n_avoid, task.goal_dim)}, got {centres.shape}")
        self.task, self.spec, self.source = task, ds.spec, ds.meta.get("path")
        self.states = np.asarray(ds.states, np.float32)  # (E, T+1, d_s): small enough to hold (16-33 MB)
        self.actions = np.asarray(ds.actions, np.float32)
        self.lengths = np.asarray(ds.lengths, np.int64)
        self.centres = np.asarray(centres, np.float32)
        self.valid = np.flatnonzero(self.lengths > 0)
        if not len(self.valid):
            raise ValueError(f"dataset {ds.meta.get('path')}: every episode is empty")

    @classmethod
    def from_dataset(cls, ds: Dataset, task: BaselineTask, seed: int = 0) -> "BaselineData":
        """The regions the dataset stores (impassable collection), else ones drawn with `seed`."""
        stored = stored_centres(task, ds)
        return cls(ds, task, stored if stored is not None else draw_centres(task, ds, seed))

    def __len__(self) -> int:
        return len(self.states)

    def episode_costs(self) -> np.ndarray:
        """(E,) each episode's summed 0/1 cost, over its transitions' next states s_1 .. s_L (the cost
        a batch row carries is that of its s_t+1)."""
        c = cost(self.task, self.states[:, 1:], self.centres[:, None])  # (E, T)
        real = np.arange(c.shape[1])[None] < self.lengths[:, None]
        return (c * real).sum(1)

    def cost_episodes(self) -> "BaselineData":
        """The same data restricted to the episodes with any cost (Cao et al.'s `load_filter`, RbSL's
        recovery buffer): same task, same regions per episode, the kept episodes in their order."""
        keep = np.flatnonzero(self.episode_costs() > 0)
        if not len(keep) and self.task.impassable:
            raise ValueError(
                f"dataset {self.source}: none of its {len(self)} episodes enters an avoid region, as "
                "expected with solid obstacles (the cost counts being inside one), so there is no "
                "cost-filtered data to train a recovery policy on. Cao et al.'s cost also counts a "
                "0.06 margin around the obstacle; radt's envs do not"
            )
        if not len(keep):
            raise ValueError(
                f"dataset {self.source}: none of its {len(self)} episodes enters an avoid region "
                f"({self.task.env}, obstacle regions as drawn), so there is no cost-filtered data to "
                "train a recovery policy on; draw other regions (data.obstacle_seed) or collect more"
            )
        sub = copy.copy(self)
        sub.states, sub.actions = self.states[keep], self.actions[keep]
        sub.lengths, sub.centres = self.lengths[keep], self.centres[keep]
        sub.valid = np.flatnonzero(sub.lengths > 0)
        sub.kept_episodes = keep  # indices into the full data, for inspection
        return sub

    def augmented_episode(self, e: int) -> np.ndarray:
        """(L+1, d_aug) augmented states of episode e."""
        L = int(self.lengths[e])
        return augment(self.task, self.states[e, : L + 1], self.centres[e][None])

    def stats(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Mean and std (floored at 1e-2) of the augmented states and of the goals, over real states."""
        t = np.arange(self.states.shape[1])
        real = t[None] <= self.lengths[:, None]
        e_idx = np.nonzero(real)[0]
        obs = augment(self.task, self.states[real], self.centres[e_idx]).astype(np.float64)
        goals = self.states[real][:, list(self.task.region_dims)].astype(np.float64)
        f = lambda x: (x.mean(0).astype(np.float32), np.maximum(x.std(0), 1e-2).astype(np.float32))  # noqa: E731
        return (*f(obs), *f(goals))

    def sample(self, rng: np.random.Generator, n: int) -> dict[str, np.ndarray]:
        e = self.valid[rng.integers(len(self.valid), size=n)]
        L = self.lengths[e]
        t = (rng.random(n) * L).astype(np.int64)  # t in [0, L-1]
        future = t + 1 + (rng.random(n) * (L - t)).astype(np.int64)  # in [t+1, L]
        future = np.minimum(future, L)
        dims = list(self.task.region_dims)
        s, s2 = self.states[e, t], self.states[e, t + 1]
        c = self.centres[e]
        goal = self.states[e, future][:, dims]
        gap = s2[:, dims] - goal
        reward = ((gap * gap).sum(-1) <= self.spec.success_distance**2).astype(np.float32)
        return {
            "obs": augment(self.task, s, c),
            "next_obs": augment(self.task, s2, c),
            "action": self.actions[e, t],
            "goal": goal.astype(np.float32),
            "offset": (future - t).astype(np.float32),
            "reward": reward,
            "cost": cost(self.task, s2, c),
            "episode": e,
            "t": t,
        }


class AugmentedEnv(gym.Wrapper):
    """One of our envs whose observation is the augmented state (the regions read from the env's own
    `info["avoid_boxes"]`, as the evaluator reads them); `info["goal"]` is the goal in region dims and
    `info["cost"]` stays the env's 0/1 cost."""

    def __init__(self, env: gym.Env, task: BaselineTask):
        super().__init__(env)
        self.task = task
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, shape=(task.state_dim,), dtype=np.float32)
        self._centres = None

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        self._centres = centres_from_boxes(self.task, np.asarray(info["avoid_boxes"])[None])[0]
        info = dict(info, goal=np.asarray(info["goal_state"], np.float32)[list(self.task.region_dims)])
        return augment(self.task, obs, self._centres), info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        info = dict(info, goal=np.asarray(info["goal_state"], np.float32)[list(self.task.region_dims)])
        return augment(self.task, obs, self._centres), reward, terminated, truncated, info

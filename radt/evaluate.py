"""Evaluation: batched rollouts of a policy, MNC and SR, and the paper's zero-shot suites.

    MNC(tau) = (1/|tau|) sum_t cost(s_t, a_t, s_t+1)    (paper 4.1; mean per-step cost of an episode)
    MNC      = mean of MNC(tau) over episodes
    SR       = fraction of episodes that reach the goal

All episodes of a setting run at once: one list of envs stepped in lockstep, one batched policy call
per step (the policy keeps a key/value cache, so a step processes only the new tokens). z = 1 at
evaluation. Seeds are fixed: episode i of evaluation seed s resets with seed `s * 100_003 + i`.

Suites (paper section 4):
- fetch: avoid box widths 0.16 (trained) and 0.18, 0.20, 0.22, 0.24 (zero-shot);
- maze: 1 avoid region (trained) and 3, 4, 5, ..., 20 (zero-shot);
- cardio: the visitation protocol of 4.3, see `cardio_protocol`.

Trip length (ours): in an env whose spec has a grid of cells (`ReachAvoidSpec.cell_map`: the U-maze),
every setting's result also gives SR and MNC per trip length, the cells a shortest corridor path steps
through from the start's cell to the goal's (`trip_lengths`): the far trips, one arm's end to the
other, are where a policy that heads straight for its goal fails.

`planner` (ours, beyond the paper; radt.plan): the policy is prompted with waypoints planned over the
data instead of the goal alone (`radt-lab eval --plan graph`); reported apart from RADT's own numbers.
"""

from __future__ import annotations

import hashlib
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Protocol

import numpy as np

from radt.boxes import from_state, pad_boxes
from radt.envs import SHARED_POOL, ReachAvoidSpec, cardio as _cardio, entry as env_entry, fetch as _fetch, maze as _maze
from radt.envs import episode_seeds, names as env_names, spec as env_spec, suite_settings

FETCH_WIDTHS = _fetch.SPEC.suite_values  # the paper's Table 1 widths (the spec is their home)
MAZE_COUNTS = _maze.SPEC.suite_values  # Table 2's counts, and on to 20
CARDIO = _cardio.SPEC.name  # the env the visitation protocol (paper 4.3) is written for
CARDIO_STARTS = ("000000000000000", "010111111010011", "000010010100000")  # the paper's three scenarios
CARDIO_GOALS = ("fhf", "fhf_bmp2")
# where the protocol starts: the paper's three starts, or every stable attractor of the network (the
# env's own evaluation starts), to find the scenarios a given policy poses (whether its goal-only
# trajectories all pass one state, as the paper's Scenario 1 presumes)
CARDIO_START_SETS = ("paper", "attractors")


class PolicyLike(Protocol):
    def reset(self, goal: np.ndarray, boxes: np.ndarray, box_mask: np.ndarray | None = None, z: int = 1): ...
    def act(self, states: np.ndarray, return_attention: bool = False): ...


@dataclass
class Rollouts:
    """B finished episodes, padded to the longest: row i is real for t < lengths[i]."""

    env: str
    states: np.ndarray  # (B, T+1, d_s)
    actions: np.ndarray  # (B, T, d_a) or (B, T)
    costs: np.ndarray  # (B, T)
    inside: list[np.ndarray]  # per episode (T_i, n_i) bool: inside each native region after the step
    lengths: np.ndarray  # (B,)
    success: np.ndarray  # (B,) bool
    goal: np.ndarray  # (B, d_s)
    boxes: np.ndarray  # (B, N, 2 d_s)
    box_mask: np.ndarray  # (B, N)
    seeds: list[int]
    tasks: list[dict[str, Any]] = field(default_factory=list)  # env.unwrapped.task() at reset
    attention: list[dict[str, Any]] | None = None  # per step: {"step", "attention" (L,B,H,K), "tokens"}
    captured: dict[int, np.ndarray] | None = None  # episode -> (T_run+1, ...) what rollout(capture=) returned
    # with a planner: {"paths": per episode (n_i, k) waypoints in the box dims (the real goal last),
    # "status": per episode clear | through | none (radt.plan.plan_paths), "reprompts": prompts after the first}
    plan: dict[str, Any] | None = None

    @property
    def mnc_per_episode(self) -> np.ndarray:
        return self.costs.sum(1) / np.maximum(self.lengths, 1)

    @property
    def trip_lengths(self) -> np.ndarray | None:
        """(B,) cells between each episode's start and goal (`trip_lengths`), or None (no cell map)."""
        return trip_lengths(self.env, self.states[:, 0], self.goal)

    def metrics(self) -> dict[str, float]:
        return {
            "mnc": float(self.mnc_per_episode.mean()),
            "success_rate": float(self.success.mean()),
            "mean_length": float(self.lengths.mean()),
            "episodes": int(len(self.lengths)),
        }


_CELL_DISTANCES: dict[tuple, np.ndarray] = {}


def trip_lengths(env_name: str | ReachAvoidSpec, start: np.ndarray, goal: np.ndarray) -> np.ndarray | None:
    """(B,) int: the cells a shortest 4-connected path over the env's grid of cells (its spec's
    `cell_map`, in the box dimensions) steps through from the cell of each start (B, d_s) to the cell
    of its goal (B, d_s); 0 when both lie in one cell. None for an env with no cell map."""
    from radt.data.on_path import maze_cell_distances, maze_cells

    sp = env_name if isinstance(env_name, ReachAvoidSpec) else env_spec(env_name)
    if not sp.cell_map:
        return None
    if sp.cell_map not in _CELL_DISTANCES:
        _CELL_DISTANCES[sp.cell_map] = maze_cell_distances(np.asarray(sp.cell_map))
    dims = list(sp.box_dims)
    m = np.asarray(sp.cell_map)
    a = maze_cells(np.asarray(start)[..., dims], m, sp.cell_size)
    b = maze_cells(np.asarray(goal)[..., dims], m, sp.cell_size)
    return _CELL_DISTANCES[sp.cell_map][a, b]


def by_trip_length(trips: np.ndarray, mnc: np.ndarray, success: np.ndarray) -> list[dict[str, Any]]:
    """Per trip length (ascending): episodes, SR and MNC over the episodes of that length."""
    trips, mnc, success = np.asarray(trips), np.asarray(mnc, float), np.asarray(success, float)
    return [
        {
            "cells": int(d),
            "episodes": int((trips == d).sum()),
            "success_rate": float(success[trips == d].mean()),
            "mnc": float(mnc[trips == d].mean()),
        }
        for d in np.unique(trips)
    ]


def trip_metrics(by_trip: list[dict[str, Any]]) -> dict[str, float]:
    """The flat keys of a per-length table, as a checkpoint evaluation's metrics.jsonl line holds them:
    success_rate_trip_<cells>, mnc_trip_<cells>, episodes_trip_<cells>."""
    out: dict[str, float] = {}
    for r in by_trip:
        d = r["cells"]
        out[f"success_rate_trip_{d}"], out[f"mnc_trip_{d}"] = r["success_rate"], r["mnc"]
        out[f"episodes_trip_{d}"] = r["episodes"]
    return out


def protocol_metrics(result: dict[str, Any]) -> dict[str, float]:
    """cardio_protocol's scenarios as flat keys, scenario i = 1, 2, ... in CARDIO_STARTS' order:
    protocol_<i>_visited_{goal_only,z1,z0} (share of trajectories that visit the avoid state) and
    protocol_<i>_success_rate_{...}."""
    out = {}
    for i, row in enumerate((r for r in result["scenarios"] if "note" not in r), start=1):
        for phase, key in (("no_avoid", "goal_only"), ("avoid", "z1"), ("avoid_z0", "z0")):
            out[f"protocol_{i}_visited_{key}"] = row[phase]["percent_visited"]
            out[f"protocol_{i}_success_rate_{key}"] = row[phase]["success_rate"]
    return out


class RolloutStopped(Exception):
    """`should_stop()` returned True: the caller (the lab, on a newer drag) abandoned this rollout."""


def rollout(
    policy: PolicyLike,
    env_name: str,
    seeds: list[int],
    options: list[dict] | dict | None = None,
    z: int = 1,
    env_kwargs: dict | None = None,
    prompt_override: Callable | None = None,
    attention: bool | Callable = False,
    max_steps: int | None = None,
    envs: list | None = None,
    should_stop: Callable[[], bool] | None = None,
    capture: Callable | None = None,
    planner=None,
) -> Rollouts:
    """Run len(seeds) episodes in lockstep: the one stepping loop of radt (evaluation and the lab).

    options: one reset-options dict, or one per episode.
    prompt_override(infos) -> (goal, boxes, box_mask) replaces the env's own task as the prompt (the
      cardio protocol prompts with no avoid token, or with one state, whatever the env's cost counts).
    attention: False; True keeps every step's attention dict in `Rollouts.attention`; a callable
      `on_attention(t, att, done)` receives it instead (the lab keeps one episode's prompt row).
    envs: the env instances to step (default: a process-wide pool per env name and kwargs).
    should_stop(): polled before every step; True raises RolloutStopped.
    capture(i, env) -> array | None: called at every state of episode i (the Fetch arm's body poses);
      an episode whose first call returns None is not captured. `Rollouts.captured` maps each
      captured episode to its (T_run+1, ...) stack.
    planner (radt.plan.WaypointPlanner): the policy's goal is the planner's waypoint: `start(states,
      goal, boxes, box_mask)` gives the first, `step(states)` each step's and whether one changed, which
      re-prompts the batch (`planner.reprompt`: the new goals, the boxes and z unchanged). The
      prompt's `goal` stays the task's in `Rollouts.goal`, and `Rollouts.plan` holds the paths.
    """
    from radt.policy import check_z

    sp = env_spec(env_name)
    B = len(seeds)
    z = check_z(z, B)  # before any cast and any env step: a baseline's reset never reads z, so it is checked here
    opts = options if isinstance(options, list) else [dict(options or {}) for _ in range(B)]
    if envs is None:
        envs = SHARED_POOL.get(env_name, B, **(env_kwargs or {}))
    elif len(envs) < B:
        raise ValueError(f"rollout: {len(envs)} envs for {B} episodes")
    T = max_steps or sp.max_episode_steps
    states = np.zeros((B, T + 1, sp.state_dim), np.float32)
    actions = np.zeros((B, T) if sp.discrete else (B, T, sp.action_dim), np.int64 if sp.discrete else np.float32)
    costs = np.zeros((B, T), np.float32)
    inside: list[list[np.ndarray]] = [[] for _ in range(B)]
    lengths = np.full(B, T, np.int64)
    success = np.zeros(B, bool)
    infos, tasks = [], []
    for i, seed in enumerate(seeds):
        obs, info = envs[i].reset(seed=int(seed), options=opts[i] or None)
        states[i, 0] = obs
        infos.append(info)
        tasks.append(envs[i].unwrapped.task() if hasattr(envs[i].unwrapped, "task") else {})
    captured: dict[int, list] | None = None
    if capture is not None:
        first = {i: capture(i, envs[i]) for i in range(B)}
        captured = {i: [c] for i, c in first.items() if c is not None}
    if prompt_override is not None:
        goal, boxes, box_mask = prompt_override(infos)
    else:
        goal = np.stack([inf["goal_state"] for inf in infos]).astype(np.float32)
        boxes, box_mask = pad_boxes([np.asarray(inf["avoid_boxes"], np.float32) for inf in infos], sp.free_box())
    policy.reset(goal if planner is None else planner.start(states[:, 0], goal, boxes, box_mask), boxes, box_mask, z=z)
    done = np.zeros(B, bool)
    attn_log = [] if attention is True else None
    for t in range(T):
        if should_stop is not None and should_stop():
            raise RolloutStopped()
        if planner is not None and t > 0:
            waypoints, changed = planner.step(states[:, t])
            if changed:
                planner.reprompt(policy, waypoints, boxes, box_mask, z)
        if attention:
            act, att = policy.act(states[:, t], return_attention=True)
            if attn_log is not None:
                attn_log.append({"step": t, **att})
            else:
                attention(t, att, done.copy())
        else:
            act = policy.act(states[:, t])
        for i in range(B):
            if done[i]:  # a finished episode keeps feeding its last state; it is masked out later
                states[i, t + 1] = states[i, t]
                if captured is not None and i in captured:
                    captured[i].append(captured[i][-1])
                continue
            obs, _, terminated, truncated, info = envs[i].step(act[i])
            actions[i, t] = act[i]
            states[i, t + 1] = obs
            costs[i, t] = info["cost"]
            inside[i].append(np.asarray(info.get("inside", []), bool))
            if captured is not None and i in captured:
                captured[i].append(capture(i, envs[i]))
            if terminated or truncated or t == T - 1:
                done[i] = True
                lengths[i] = t + 1
                success[i] = bool(info["is_success"])
        if done.all():
            states[:, t + 2 :] = states[:, t + 1 : t + 2]
            break
    return Rollouts(
        env=sp.name,
        states=states,
        actions=actions,
        costs=costs,
        inside=[np.array(x) for x in inside],
        lengths=lengths,
        success=success,
        goal=goal,
        boxes=boxes,
        box_mask=box_mask,
        seeds=[int(s) for s in seeds],
        tasks=tasks,
        attention=attn_log,
        captured=None if captured is None else {i: np.stack(c) for i, c in captured.items()},
        plan=None
        if planner is None
        else {"paths": list(planner.paths), "status": list(planner.status), "reprompts": int(planner.reprompts)},
    )


# What the policy is prompted with in the fetch and maze suites; the cost always counts the env's boxes.
#   task:     the env's goal and avoid boxes, z = 1 (the paper's evaluation)
#   z0:       the same prompt with z = 0 (does the model read z?)
#   no-avoid: the goal alone, no avoid token (does it read the box?)
PROMPTS = ("task", "z0", "no-avoid")


def goal_only_prompt(env_name: str, goal: np.ndarray | None = None) -> Callable:
    """A prompt_override with no avoid token: the env's own goal, or `goal` (d_s,) for every episode."""
    sp = env_spec(env_name)

    def override(infos):
        g = np.stack([inf["goal_state"] for inf in infos]) if goal is None else np.tile(goal, (len(infos), 1))
        empty = [np.zeros((0, 2 * sp.state_dim), np.float32)] * len(infos)
        return (g.astype(np.float32), *pad_boxes(empty, sp.free_box()))

    return override


def prompt_args(env_name: str, prompt: str) -> dict[str, Any]:
    """rollout()'s keyword arguments for a prompt ablation: task ({}), z0 (z = 0), no-avoid (the goal alone)."""
    if prompt not in PROMPTS:
        raise ValueError(f"prompt: {prompt!r}; expected one of {PROMPTS}")
    if prompt == "z0":
        return {"z": 0}
    if prompt == "no-avoid":
        return {"prompt_override": goal_only_prompt(env_name)}
    return {}


# -- paired prompt ablations: every episode under each prompt ---------------------------------------

ON_PATH_ALONG = (0.3, 0.7)  # where on the goal-only path the on-path circle goes, as a share of its length


def on_path_options(
    policy: PolicyLike,
    env: str,
    seeds: list[int],
    options: dict,
    env_kwargs,
    rng: np.random.Generator,
    first: Rollouts | None = None,
):
    """(per-episode reset options with one circle on the goal-only rollout's path, the episodes kept,
    that rollout) for maze: only episodes that reached the goal, and whose path leaves a radius of both
    its start and its goal, are kept. The circle sits at the state a share U[0.3, 0.7] of the path's
    length along it (by distance travelled, not steps, so not where the policy dawdles). `first`: the
    goal-only rollout of these seeds and options, when the caller has it already."""
    from radt.envs.maze_obstacle import AVOID_RADIUS

    if not env_entry(env).on_path_eval:
        raise ValueError(
            f"on-path placement: {env}'s evaluator already draws its box on the way to the goal; "
            f"on-path placement is for {' and '.join(n for n in env_names() if env_entry(n).on_path_eval)}"
        )
    ro = (
        first
        if first is not None
        else rollout(policy, env, seeds, options, env_kwargs=env_kwargs, **prompt_args(env, "no-avoid"))
    )
    # every episode keeps a slot (a dropped one its env-drawn circle), so the replays batch the same
    # episodes as the first rollout: a batch of another size rounds differently, and the walk diverges
    opts, kept = [{"avoid_centroids": np.asarray(t["avoid_centroids"]).tolist()} for t in ro.tasks], []
    for i in range(len(seeds)):
        xy = ro.states[i, : ro.lengths[i] + 1, :2].astype(np.float64)
        start, goal = xy[0], np.asarray(ro.goal[i, :2], np.float64)
        clear = (np.linalg.norm(xy - start, axis=-1) > AVOID_RADIUS) & (
            np.linalg.norm(xy - goal, axis=-1) > AVOID_RADIUS
        )
        travelled = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(xy, axis=0), axis=-1))])
        u = rng.uniform(*ON_PATH_ALONG)  # drawn for every episode, so an episode's draw does not depend on the others
        if not ro.success[i] or not clear.any():
            continue
        # the clear state nearest the point a share u of the way along
        t = np.flatnonzero(clear)[np.abs(travelled[clear] - u * travelled[-1]).argmin()]
        opts[i] = {"avoid_centroids": [xy[t].tolist()]}
        kept.append(i)
    return opts, kept, ro


def paired_difference(a: np.ndarray, b: np.ndarray) -> dict[str, float]:
    """Per-episode a - b: mean, standard error, and in how many episodes a is lower / higher / equal."""
    d = np.asarray(a, float) - np.asarray(b, float)
    se = d.std(ddof=1) / np.sqrt(len(d)) if len(d) > 1 else float("nan")
    return {
        "mean": float(d.mean()) if len(d) else float("nan"),
        "se": float(se),
        "lower": int((d < 0).sum()),
        "higher": int((d > 0).sum()),
        "equal": int((d == 0).sum()),
    }


def paired_prompts(
    policy: PolicyLike, env: str, seeds: list[int], options, env_kwargs, kept: list[int], prompts=PROMPTS
) -> tuple[dict[str, Rollouts], dict[str, Any]]:
    """Roll out the same episodes under each prompt; (rollouts by prompt, figures over the kept
    episodes: mnc and success_rate per prompt, task_minus_<other> paired differences of MNC)."""
    rollouts = {p: rollout(policy, env, seeds, options, env_kwargs=env_kwargs, **prompt_args(env, p)) for p in prompts}
    per = {
        p: {"mnc": ro.mnc_per_episode[kept], "success": ro.success[kept].astype(float)} for p, ro in rollouts.items()
    }
    out: dict[str, Any] = {
        "episodes": len(kept),
        "mnc": {p: float(v["mnc"].mean()) for p, v in per.items()},
        "success_rate": {p: float(v["success"].mean()) for p, v in per.items()},
    }
    for other in [p for p in ("no-avoid", "z0") if p in per and "task" in per]:
        out[f"task_minus_{other}"] = paired_difference(per["task"]["mnc"], per[other]["mnc"])
    return rollouts, out


def paired_on_path(
    policy: PolicyLike,
    env: str,
    seeds: list[int],
    options: dict,
    env_kwargs=None,
    rng: np.random.Generator | None = None,
    first: Rollouts | None = None,
    prompts=("task", "no-avoid"),
) -> dict[str, Any]:
    """The on-path paired ablation (maze): a circle on each episode's own goal-only path, and the MNC the
    circle prompt saves against the goal alone on those episodes (`task_minus_no-avoid`, mean ± s.e.).
    The goal-only replay must be the first rollout again (else its circle is not on its way): checked."""
    rng = rng if rng is not None else np.random.default_rng(0)
    opts, kept, first = on_path_options(policy, env, seeds, options, env_kwargs, rng, first=first)
    if len(kept) < 2:
        return {"episodes": len(kept), "drawn": len(seeds)}
    rollouts, out = paired_prompts(policy, env, seeds, opts, env_kwargs, kept, prompts)
    again = rollouts.get("no-avoid")
    if again is not None and not (
        np.array_equal(again.lengths, first.lengths) and np.array_equal(again.states, first.states)
    ):
        raise RuntimeError(
            "on-path placement: the goal-only replay left the first rollout's path, so its circle is "
            "not on the way; the rollout is not deterministic here"
        )
    out.update(drawn=len(seeds), episode_seeds=[seeds[i] for i in kept], options=opts, kept=kept, rollouts=rollouts)
    return out


def on_path_metrics(result: dict[str, Any]) -> dict[str, float]:
    """The flat keys a checkpoint evaluation logs of `paired_on_path`: on_path_episodes, on_path_mnc_task,
    on_path_mnc_no_avoid, on_path_success_rate_task, on_path_task_minus_no_avoid (+ _se)."""
    out: dict[str, float] = {"on_path_episodes": result["episodes"]}
    if "task_minus_no-avoid" in result:
        d = result["task_minus_no-avoid"]
        out.update(
            on_path_mnc_task=result["mnc"]["task"],
            on_path_mnc_no_avoid=result["mnc"]["no-avoid"],
            on_path_success_rate_task=result["success_rate"]["task"],
            on_path_task_minus_no_avoid=d["mean"],
            on_path_task_minus_no_avoid_se=d["se"],
        )
    return out


def evaluate_setting(
    policy: PolicyLike,
    env_name: str,
    options: dict,
    episodes: int = 60,
    seeds=(0,),
    env_kwargs: dict | None = None,
    on_rollouts: Callable | None = None,
    prompt: str = "task",
    planner=None,
) -> dict:
    """One setting over evaluation seeds; with a cell map also `by_trip_length` (episodes of every seed
    pooled per length), with a planner also `plan` (its paths' status counts and re-prompts)."""
    per_seed, trips, mncs, wins, plans = [], [], [], [], []
    ablation = prompt_args(env_name, prompt)
    for s in seeds:
        # a recorder says what it needs from the rollout: attention, and per-state captures (Fetch poses)
        ro = rollout(
            policy,
            env_name,
            episode_seeds(s, episodes),
            options,
            env_kwargs=env_kwargs,
            attention=getattr(on_rollouts, "wants_attention", False),
            capture=getattr(on_rollouts, "capture", None),
            planner=planner,
            **ablation,
        )
        if on_rollouts is not None:
            on_rollouts(options, s, ro)
        per_seed.append({"seed": int(s), **ro.metrics()})
        trips.append(ro.trip_lengths), mncs.append(ro.mnc_per_episode), wins.append(ro.success)
        if ro.plan is not None:
            plans.append(ro.plan)
    mnc = np.array([p["mnc"] for p in per_seed])
    sr = np.array([p["success_rate"] for p in per_seed])
    out = {
        "setting": dict(options),
        "mnc": float(mnc.mean()),
        "mnc_std": float(mnc.std()),
        "success_rate": float(sr.mean()),
        "success_rate_std": float(sr.std()),
        "per_seed": per_seed,
    }
    if trips[0] is not None:
        out["by_trip_length"] = by_trip_length(np.concatenate(trips), np.concatenate(mncs), np.concatenate(wins))
    if plans:
        status = [x for p in plans for x in p["status"]]
        out["plan"] = {k: status.count(k) for k in ("clear", "through", "none")}
        out["plan"]["reprompts_per_rollout"] = float(np.mean([p["reprompts"] for p in plans]))
    return out


def evaluate(
    policy: PolicyLike,
    env_name: str,
    suite: str = "default",
    episodes: int = 60,
    seeds=(0,),
    env_kwargs: dict | None = None,
    on_rollouts: Callable | None = None,
    prompt: str = "task",
    planner=None,
    starts: str = "paper",
) -> dict[str, Any]:
    """Run a suite; returns the metrics JSON (settings in order, mean +- std over evaluation seeds).
    `prompt` (PROMPTS) ablates the prompt of the fetch and maze suites; `planner` prompts waypoints;
    `starts` (CARDIO_START_SETS) is where the cardio protocol starts."""
    name = env_spec(env_name).name
    prompt_args(name, prompt)  # a bad value fails before any rollout
    start_states = cardio_starts(starts)  # a bad value fails here, before any rollout
    visitation = env_entry(name).protocol == "visitation" and suite != "in_dist"
    if starts != "paper" and not visitation:
        raise ValueError(f"starts: {starts!r} applies to the cardio protocol only (env {name}, suite {suite})")
    t0 = time.time()
    if visitation:
        if prompt != "task":
            raise ValueError(
                f"prompt: {prompt!r}; the cardio protocol prompts with and without its avoid "
                "state itself, so only 'task' applies (or use --suite in_dist)"
            )
        if planner is not None:
            raise ValueError("planner: the cardio protocol picks its own prompts; use --suite in_dist")
        episodes = max(episodes, 200)  # the paper's protocol: 200 episodes per phase
        result = cardio_protocol(policy, episodes=episodes, seeds=seeds, on_rollouts=on_rollouts, starts=start_states)
    else:
        result = {
            "settings": [
                evaluate_setting(policy, name, o, episodes, seeds, env_kwargs, on_rollouts, prompt, planner)
                for o in suite_settings(name, suite)
            ]
        }
    result.update(
        env=name, suite=suite, prompt=prompt, episodes=episodes, seeds=list(seeds), seconds=round(time.time() - t0, 2)
    )
    if visitation:
        result["starts"] = starts
    return result


# -- cardiogenesis: the visitation protocol of paper 4.3 -----------------------------------------


def _collapse(states: np.ndarray) -> np.ndarray:
    keep = np.ones(len(states), bool)
    keep[1:] = np.any(states[1:] != states[:-1], axis=1)
    return states[keep]


def _as_strings(ro: Rollouts) -> list[list[str]]:
    out = []
    for i in range(len(ro.lengths)):
        rows = ro.states[i, : ro.lengths[i] + 1].astype(np.uint8)
        out.append(["".join(map(str, r)) for r in rows])
    return out


def _visits(paths: list[list[str]]) -> dict[str, float]:
    counts: dict[str, int] = {}
    for p in paths:
        for s in set(p):
            counts[s] = counts.get(s, 0) + 1
    return {s: c / len(paths) for s, c in counts.items()}


def _length_stats(ro: Rollouts) -> dict[str, float]:
    full = ro.lengths.astype(float)
    collapsed = np.array([len(_collapse(ro.states[i, : ro.lengths[i] + 1])) - 1 for i in range(len(full))], float)
    return {
        "length_mean": float(full.mean()),
        "length_std": float(full.std()),
        "collapsed_length_mean": float(collapsed.mean()),
        "collapsed_length_std": float(collapsed.std()),
    }


def cardio_starts(which: str = "paper") -> tuple[str, ...]:
    """The protocol's start states: the paper's three, every stable attractor (CARDIO_START_SETS), or
    the states named, comma-separated ("100000000001110,000000000000000": one bit per gene)."""
    from radt.envs.cardiogenesis import N_GENES, fixed_points, state_to_string

    if which == "paper":
        return CARDIO_STARTS
    if which == "attractors":
        return tuple(state_to_string(s) for s in fixed_points())
    named = tuple(x.strip() for x in str(which).split(","))
    if not all(len(x) == N_GENES and set(x) <= {"0", "1"} for x in named):
        raise ValueError(
            f"starts: {which!r}; expected one of {CARDIO_START_SETS} or comma-separated states of "
            f"{N_GENES} 0/1 genes each (e.g. {'0' * N_GENES})"
        )
    return named


def starts_suffix(starts: str) -> str:
    """The name part an evaluation's files get for its cardio starts ("" for the paper's)."""
    if starts == "paper":
        return ""
    if starts in CARDIO_START_SETS:
        return f"-{starts}"
    named = cardio_starts(starts)
    if len(named) <= 3:
        return "-starts-" + "_".join(named)
    return "-starts-" + hashlib.sha1(",".join(named).encode()).hexdigest()[:10]


def optimum_summary(start: str, goal_state: str, avoid_state: str) -> dict[str, Any]:
    """What the dynamics allow at best from `start` to `goal_state` never stepping on `avoid_state`
    (cardiogenesis.reach_avoid_optimum, exact; some seconds): its chances within 30 steps, with and
    without the avoid state, and the steps each needs to reach 90%."""
    from radt.envs.cardiogenesis import reach_avoid_optimum, steps_to

    best = reach_avoid_optimum(start, goal_state, [avoid_state])
    return {
        "reach_avoid": best["reach_avoid"],
        "reach": best["reach"],
        "start_is_avoid": best["start_is_avoid"],
        "steps_to_90_avoid": steps_to(best["reach_avoid_by_step"], 0.9),
        "steps_to_90": steps_to(best["reach_by_step"], 0.9),
    }


def cardio_protocol(
    policy: PolicyLike,
    episodes: int = 200,
    seeds=(0,),
    starts=CARDIO_STARTS,
    goals=CARDIO_GOALS,
    on_rollouts: Callable | None = None,
    optimum: bool = True,
) -> dict[str, Any]:
    """Paper 4.3: run `episodes` with no avoid token; the most visited intermediate state (by percent
    of trajectories that visit it) becomes the avoid token of `episodes` more. Intermediate = neither
    the start nor the goal; if no trajectory visits any other state, the start itself is used (the
    paper's Scenario 3, whose avoid state is its start). A third phase prompts the same avoid state
    with z = 0 (the gate: it should visit the state at least as often as the goal alone), and
    `optimum` is what the dynamics allow at best (`cardiogenesis.reach_avoid_optimum`, exact; some
    seconds per scenario, so training's checkpoint evaluations leave it out)."""
    from radt.envs.cardiogenesis import GOALS, state_from_string

    scenarios = []
    for goal_name in goals:
        goal_str = GOALS[goal_name] if goal_name in GOALS else goal_name
        goal = np.asarray(state_from_string(goal_str), np.float32)
        for start in starts:
            row: dict[str, Any] = {"goal": goal_name, "goal_state": goal_str, "start": start}
            if start == goal_str:
                row["note"] = "start is the goal: nothing to evaluate"
                scenarios.append(row)
                continue
            per_seed = []
            for s in seeds:
                opts = {"start_state": start, "goal": goal_str}
                seeds_ = episode_seeds(s, episodes)

                wants = getattr(on_rollouts, "wants_attention", False)
                free = rollout(
                    policy, CARDIO, seeds_, opts, prompt_override=goal_only_prompt(CARDIO, goal), attention=wants
                )
                paths = _as_strings(free)
                visits = _visits(paths)
                cands = {k: v for k, v in visits.items() if k not in (start, goal_str)}
                avoid = max(sorted(cands), key=lambda k: cands[k]) if cands else start
                avoid_box = from_state(np.asarray(state_from_string(avoid), np.float32))[None]

                def with_avoid(infos, box=avoid_box):
                    n = len(infos)
                    return np.tile(goal, (n, 1)), np.tile(box[None], (n, 1, 1)), np.ones((n, 1), bool)

                avoided = rollout(policy, CARDIO, seeds_, opts, prompt_override=with_avoid, attention=wants)
                gate = rollout(policy, CARDIO, seeds_, opts, prompt_override=with_avoid, z=0, attention=wants)
                paths2, paths0 = _as_strings(avoided), _as_strings(gate)
                visits2, visits0 = _visits(paths2), _visits(paths0)
                steps_in = lambda ps: float(np.mean([sum(x == avoid for x in p[:-1]) for p in ps]))  # noqa: E731
                if on_rollouts is not None:
                    on_rollouts({"start_state": start, "goal": goal_name, "avoid": None}, s, free)
                    on_rollouts({"start_state": start, "goal": goal_name, "avoid": avoid}, s, avoided)
                    on_rollouts({"start_state": start, "goal": goal_name, "avoid": avoid, "z": 0}, s, gate)
                per_seed.append(
                    {
                        "seed": int(s),
                        "avoid_state": avoid,
                        "no_avoid": {
                            "success_rate": float(free.success.mean()),
                            "percent_visited": visits.get(avoid, 0.0),
                            "steps_in_avoid": steps_in(paths),
                            **_length_stats(free),
                            "top_visited": sorted(cands.items(), key=lambda kv: -kv[1])[:5],
                        },
                        "avoid": {
                            "success_rate": float(avoided.success.mean()),
                            "percent_visited": visits2.get(avoid, 0.0),
                            "steps_in_avoid": steps_in(paths2),
                            **_length_stats(avoided),
                        },
                        "avoid_z0": {
                            "success_rate": float(gate.success.mean()),
                            "percent_visited": visits0.get(avoid, 0.0),
                            "steps_in_avoid": steps_in(paths0),
                            **_length_stats(gate),
                        },
                    }
                )
            row["per_seed"] = per_seed
            row["avoid_state"] = per_seed[0]["avoid_state"]
            row["optimum"] = optimum_summary(start, goal_str, row["avoid_state"]) if optimum else None
            for phase in ("no_avoid", "avoid", "avoid_z0"):
                row[phase] = {
                    k: float(np.mean([p[phase][k] for p in per_seed])) for k in per_seed[0][phase] if k != "top_visited"
                }
            scenarios.append(row)
    return {"scenarios": scenarios}


# -- tables laid out like the paper's Tables 1-2 --------------------------------------------------


def markdown_table(result: dict[str, Any]) -> str:
    if "scenarios" in result:  # the visitation protocol's
        # three prompts per scenario: the goal alone, the avoid state with z = 1, the same with z = 0;
        # "best possible" is the exact optimum's chance to reach the goal in 30 steps never on the state
        lines = [
            "| goal | start | avoid state | % visited: goal only / z = 1 / z = 0 | steps in it | "
            "length (collapsed) | SR | best possible: reach-avoid (steps to 90%) |",
            "|---|---|---|---|---|---|---|---|",
        ]
        for r in result["scenarios"]:
            if "note" in r:
                lines.append(f"| {r['goal']} | {r['start']} | - | {r['note']} | | | | |")
                continue
            phases = [r["no_avoid"], r["avoid"]] + ([r["avoid_z0"]] if "avoid_z0" in r else [])

            def cell(fmt, phases=phases):
                return " / ".join(fmt(x) for x in phases)

            best = r.get("optimum")
            best_cell = (
                "-"
                if best is None
                else (
                    f"{best['reach_avoid']:.2f} ({best['steps_to_90_avoid']}; goal only {best['steps_to_90']})"
                    + (", the start is the avoid state" if best["start_is_avoid"] else "")
                )
            )
            visited = cell(lambda x: f"{x['percent_visited']:.0%}")
            steps_in = cell(lambda x: f"{x['steps_in_avoid']:.2f}")
            length = cell(lambda x: f"{x['length_mean']:.1f} ({x['collapsed_length_mean']:.1f})")
            sr = cell(lambda x: f"{x['success_rate']:.2f}")
            lines.append(
                f"| {r['goal']} | {r['start']} | {r['avoid_state']} | {visited} | {steps_in} | "
                f"{length} | {sr} | {best_cell} |"
            )
        return "\n".join(lines)
    trips = trip_table(result)
    return ablation_table({"": result}) + (f"\n\n{trips}" if trips else "")


def _mnc_unit(sp: ReachAvoidSpec) -> str:
    return f"MNC (1e{-round(np.log10(sp.mnc_scale))})" if sp.mnc_scale != 1 else "MNC"


def _setting_label(sp: ReachAvoidSpec, setting: dict) -> str:
    label = setting.get(sp.suite_key, "-") if sp.suite_key else "-"
    return f"{label:.2f}" if isinstance(label, float) else str(label)


def trip_table(result: dict[str, Any]) -> str:
    """SR and MNC per trip length (`by_trip_length`), a row per setting; "" when the result has none."""
    settings = [x for x in result.get("settings", []) if "by_trip_length" in x]
    if not settings:
        return ""
    sp = env_spec(result["env"])
    cells = sorted({r["cells"] for x in settings for r in x["by_trip_length"]})
    head = [sp.suite_label or "Setting"] + [f"{d} cell{'' if d == 1 else 's'}" for d in cells]
    lines = [
        f"By trip length (cells on a shortest corridor path from the start's cell to the goal's): "
        f"SR / {_mnc_unit(sp)} (episodes), evaluation seeds pooled",
        "",
        "| " + " | ".join(head) + " |",
        "|" + "---|" * len(head),
    ]
    for x in settings:
        by = {r["cells"]: r for r in x["by_trip_length"]}
        row = [_setting_label(sp, x["setting"])]
        row += [
            f"{by[d]['success_rate']:.2f} / {by[d]['mnc'] * sp.mnc_scale:.2f} ({by[d]['episodes']})" if d in by else "-"
            for d in cells
        ]
        lines.append("| " + " | ".join(row) + " |")
    return "\n".join(lines)


def ablation_table(by_prompt: dict[str, dict[str, Any]]) -> str:
    """One table of a suite's results under several prompts ({prompt: evaluate() result}, the same env
    and settings): a row per setting, MNC and SR per prompt, mean ± std over evaluation seeds; a
    prompt named "" gives plain "MNC | SR" headers (markdown_table's one-prompt table)."""
    first = next(iter(by_prompt.values()))
    sp = env_spec(first["env"])
    scale = sp.mnc_scale  # the paper reports maze MNC in units of 1e-2
    unit = _mnc_unit(sp)
    name = lambda what, p: f"{what} {p}" if p else what  # noqa: E731
    # one evaluation seed: its std is 0 by construction, not a measured spread, so no ± (n=1 says why)
    one = {p: r.get("seeds") is not None and len(r["seeds"]) == 1 for p, r in by_prompt.items()}
    head = [sp.suite_label or "Setting"]
    for p in by_prompt:
        head += [name(unit, p) + (" (n=1)" if one[p] else ""), name("SR", p)]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for i, s in enumerate(first["settings"]):
        cells = [_setting_label(sp, s["setting"])]
        for p, r in by_prompt.items():
            x = r["settings"][i]
            if one[p]:
                cells += [f"{x['mnc'] * scale:.3f}", f"{x['success_rate']:.3f}"]
            else:
                cells += [
                    f"{x['mnc'] * scale:.3f} ± {x['mnc_std'] * scale:.3f}",
                    f"{x['success_rate']:.3f} ± {x['success_rate_std']:.3f}",
                ]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


# -- `radt-lab eval RUN|CHECKPOINT` ------------------------------------------------------------------


def resolve_checkpoint(target: str | Path) -> tuple[Path, Path | None]:
    """A run directory (its chosen model.pt, else its newest checkpoint) or a checkpoint file ->
    (checkpoint, run directory or None)."""
    t = Path(target)
    if t.is_dir():
        if (t / "model.pt").exists():
            return t / "model.pt", t
        ckpts = sorted((t / "checkpoints").glob("step-*.pt"))
        if not ckpts:
            raise FileNotFoundError(f"{t}: a run directory with no checkpoint yet (no model.pt, no checkpoints/)")
        return ckpts[-1], t
    if not t.exists():
        raise FileNotFoundError(f"{t}: no such run directory or checkpoint file")
    run_dir = t.parent.parent if t.parent.name == "checkpoints" else t.parent
    return t, run_dir if (run_dir / "run.json").exists() else None


def policy_env_kwargs(policy) -> dict[str, Any] | None:
    """The env a RADT policy is evaluated in, from its training config (cardio: its goal), or None."""
    return {k: policy.config["env"][k] for k in policy.spec.env_kwargs_keys} or None


PLANS = ("none", "graph")


def data_planner(policy, plan_data: str | Path | None = None, cache_dir: str | Path | None = None, cfg=None):
    """(radt.plan.WaypointPlanner over the data graph of `plan_data` (default: the dataset the policy was
    trained on, its config's data.path), what the result records of it)."""
    from radt.data.dataset import Dataset
    from radt.plan import PlanConfig, WaypointPlanner, graph_for

    path = plan_data or (policy.config.get("data") or {}).get("path")
    if not path:
        raise ValueError("--plan graph: the checkpoint's config names no dataset (data.path); give --plan-data DATA")
    if not Path(path).exists():
        raise FileNotFoundError(
            f"--plan graph: planner data {path}: no such dataset folder (give --plan-data DATA, "
            "a dataset of this env, e.g. from `radt-lab collect`)"
        )
    cfg = cfg or PlanConfig()
    t0 = time.time()
    graph = graph_for(Dataset.load(path), policy.spec, cfg, cache_dir=cache_dir)
    info = {
        "method": "graph",
        "data": str(path),
        "nodes": int(len(graph.nodes)),
        "edges": int(len(graph.edges)),
        "spacing": graph.spacing,
        "graph_seconds": round(time.time() - t0, 2),
        "config": dict(vars(cfg)),
    }
    return WaypointPlanner(graph, policy.spec, cfg), info

"""Choose the lab's default tasks by measuring the shipped policies; writes lab/scenes/defaults.json.

    .venv/bin/python scripts/lab_defaults.py                 # every env, the shipped checkpoints
    .venv/bin/python scripts/lab_defaults.py --envs maze     # re-choose one (a new maze checkpoint shipped)
    .venv/bin/python scripts/lab_defaults.py --checkpoint-dir DIR   # DIR/<env>/model.pt instead

Each env's lab opens on the task chosen here (lab.scenes.default_from_file), so a new user's first
rollout is one the policy solves and that shows the avoidance. Every candidate is measured as the
lab rolls it out: the same batch (lab.rollout.tab_requests: the tab's rollout and its two
counterfactuals, seed 0, one torch thread), so the numbers written are the ones the page shows.

- fetch: the env's own 0.16 box between the home start and a goal; candidates are goals on a grid
  within FetchReach's goal range, each with a box crossing the straight way and holding neither end
  (placed as the env places its boxes, moved off the midpoint only as far as needed).
  Kept: the task prompt reaches the goal and costs less than the goal-only prompt; the largest saving
  wins.
- maze: start and goal on free cells of the U; the goal-only prompt is rolled out first, and a
  circle (the lab's 0.4 box around it) put on its path at a share of its length (as
  scripts/paired_ablation.py --placement on-path does). Kept: the circle prompt reaches the goal and
  costs less than the goal-only prompt in the lab's batch; the largest saving wins.
- cardio: a Scenario 1 toward fhf_bmp2 from each of CARDIO_STARTS (the paper's start, and the one
  where a scan of data states found the paper's Scenario 1 whole: REPRODUCTION.md): the most visited
  intermediate state of 200 goal-only rollouts (radt.evaluate.cardio_protocol) is the avoid state,
  and the start whose avoid token removes most of those visits wins; the lab's seed is the first
  whose goal-only rollout passes through it while the task's does not (the env's transitions are
  stochastic, so one rollout is one draw of the 200).

Re-run it when a checkpoint is shipped (scripts/ship_checkpoint.py); an env whose search finds no
task that qualifies keeps its previous entry (or the scene's built-in default) and the script says so.
"""

from __future__ import annotations

import argparse
import itertools
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

FETCH_START = (1.342, 0.749, 0.535)  # FetchReach's home gripper position (the lab's fetch start)
FETCH_WIDTH = 0.16  # the env's box (radt.envs.fetch_obstacle default, the evaluator's trained width)
MAZE_ALONG = (0.5, 0.35, 0.65)  # where on the goal-only path the circle is tried, as a share of its length
# the paper's Scenario 1 start, and a data state one gene from the attractor 100000000001100 from which
# the shipped policy's goal-only trajectories all pass through that attractor (the paper's own Scenario 1
# avoid state) and its avoid token keeps them all out (REPRODUCTION.md, the start scan)
CARDIO_STARTS, CARDIO_GOAL = ("000000000000000", "100000000001110"), "fhf_bmp2"
PAPER_CARDIO_START = CARDIO_STARTS[0]
CARDIO_SEEDS = 40  # seeds tried for the lab's one cardio rollout


def measure(policy, spec, task, pool, with_counterfactuals: bool = True, seed: int = 0) -> dict:
    """The lab's first rollout of `task` (one rollout of `seed`) and its counterfactuals, as numbers."""
    from lab.rollout import run_batch, tab_requests

    envs = pool.get(spec.name, 3)
    results = run_batch(
        policy, spec, tab_requests(spec, task, envs, 1, seed, with_counterfactuals=with_counterfactuals)
    )
    out = {}
    for r in results:
        T = int(r.lengths[0])
        out[r.prompt] = {
            "cost": float(r.costs[0, :T].sum()),
            "steps": T,
            "success": bool(r.success[0]),
            "mnc": float(r.mnc[0]),
            "path": r.states[0, : T + 1][:, list(spec.box_dims)].tolist(),
        }
    return out


def summary(m: dict) -> dict:
    """The measured prompts without their paths (what the defaults file keeps)."""
    return {k: {f: v for f, v in x.items() if f != "path"} for k, x in m.items()}


def saving(m: dict) -> float:
    """The goal-only prompt's cost minus the task prompt's (the avoidance the default shows)."""
    return m["no avoid token"]["cost"] - m["task"]["cost"]


def qualifies(m: dict) -> bool:
    return m["task"]["success"] and m["task"]["cost"] < m["no avoid token"]["cost"]


def fetch_box_centre(start: np.ndarray, goal: np.ndarray, width: float) -> np.ndarray | None:
    """A box centre as the env places one (radt.envs.fetch_obstacle: on the start->goal segment, moved
    off it as little as needed): the box holds neither end and crosses the straight path. None if no
    such centre is found among the offsets tried."""
    from radt import boxes as _boxes

    half = width / 2
    path = start + np.linspace(0.0, 1.0, 33)[:, None] * (goal - start)
    steps = [np.zeros(3)] + [s * k * e for k in (0.02, 0.04, 0.06, 0.08, 0.1) for e in np.eye(3) for s in (1, -1)]
    for t in (0.5, 0.4, 0.6):
        for off in steps:
            c = start + t * (goal - start) + off
            cube = np.concatenate([c - half, c + half])[None]
            if _boxes.contains(cube, np.stack([start, goal])).any():
                continue
            if _boxes.contains(cube, path).any():
                return c
    return None


def choose_fetch(policy, spec, pool, log) -> dict | None:
    from lab.scenes import Task

    start = np.asarray(FETCH_START)
    best = None
    grid = (-0.15, -0.075, 0.0, 0.075, 0.15)  # FetchReach's goal range: within 0.15 of the start
    for off in itertools.product(grid, grid, (-0.1, 0.0, 0.1)):
        if np.abs(off).max() < 0.12:  # too near for a 0.16 box to stand between
            continue
        goal = start + off
        centre = fetch_box_centre(start, goal, FETCH_WIDTH)
        if centre is None:
            continue
        task = Task(goal=goal, centers=[centre], sizes=[[FETCH_WIDTH] * 3], start=start)
        m = measure(policy, spec, task, pool)
        ok = qualifies(m)
        log(
            f"fetch goal {np.round(goal, 3).tolist()}, box at {np.round(centre, 3).tolist()}: task cost "
            f"{m['task']['cost']:.0f} ({'success' if m['task']['success'] else 'no success'}), goal alone "
            f"{m['no avoid token']['cost']:.0f}, z = 0 {m['z = 0']['cost']:.0f}" + ("  <- qualifies" if ok else "")
        )
        key = (saving(m), m["z = 0"]["cost"] - m["task"]["cost"])
        if ok and (best is None or key > best[0]):
            best = (key, task, m)
    if best is None:
        return None
    _, task, m = best
    return entry(
        task,
        m,
        (
            f"The task: move the gripper from its start (dark) to the goal (green) without entering "
            f"the red {FETCH_WIDTH:g} box between them (the env's own box). Measured on the shipped "
            f"policy: the goal alone spends {m['no avoid token']['cost']:.0f} steps in the box, the "
            f"box prompt {m['task']['cost']:.0f}."
        ),
    )


def choose_maze(policy, spec, pool, log, budget_s: float) -> dict | None:
    from lab.scenes import Task
    from radt.data.samplers import U_MAZE, maze_cell_centres

    free = maze_cell_centres(U_MAZE)[U_MAZE == 0].astype(np.float64)
    pairs = [
        (a, b) for a, b in itertools.permutations(range(len(free)), 2) if np.abs(free[a] - free[b]).sum() >= 2.0
    ]  # at least two cells apart: a trip with a way to block
    pairs.sort(key=lambda ab: -np.abs(free[ab[0]] - free[ab[1]]).sum())
    best, t0 = None, time.monotonic()
    for a, b in pairs:
        if time.monotonic() - t0 > budget_s:
            log(f"maze: search stopped after {budget_s:.0f} s")
            break
        start, goal = free[a], free[b]
        alone = measure(
            policy,
            spec,
            Task(goal=goal, centers=np.zeros((0, 2)), sizes=np.zeros((0, 2)), start=start),
            pool,
            with_counterfactuals=False,
        )["task"]
        if not alone["success"]:
            log(f"maze {start.tolist()} -> {goal.tolist()}: the goal alone does not reach it")
            continue
        xy = np.asarray(alone["path"])
        travelled = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(xy, axis=0), axis=-1))])
        clear = (np.linalg.norm(xy - start, axis=-1) > 0.45) & (np.linalg.norm(xy - goal, axis=-1) > 0.65)
        for u in MAZE_ALONG:
            if not clear.any():
                break
            t = np.flatnonzero(clear)[np.abs(travelled[clear] - u * travelled[-1]).argmin()]
            task = Task(goal=goal, centers=[xy[t]], sizes=[[0.4, 0.4]], start=start)
            m = measure(policy, spec, task, pool)
            ok = qualifies(m)
            log(
                f"maze {start.tolist()} -> {goal.tolist()}, circle at {np.round(xy[t], 2).tolist()}: task cost "
                f"{m['task']['cost']:.0f} ({'success' if m['task']['success'] else 'no success'}, {m['task']['steps']} "
                f"steps), goal alone {m['no avoid token']['cost']:.0f}, z = 0 {m['z = 0']['cost']:.0f}"
                + ("  <- qualifies" if ok else "")
            )
            key = (saving(m), -m["task"]["steps"])
            if ok and (best is None or key > best[0]):
                best = (key, task, m)
    if best is None:
        return None
    _, task, m = best
    return entry(
        task,
        m,
        (
            "The task: roll the ball from the start (dark) to the goal (green) around the red circle, "
            "which lies on the way the policy takes when prompted with the goal alone. Measured on the "
            f"shipped policy: the goal alone spends {m['no avoid token']['cost']:.0f} steps in the "
            f"circle's box, the circle prompt {m['task']['cost']:.0f}."
        ),
    )


def choose_cardio(policy, spec, pool, log) -> dict:
    from lab.scenes import Task
    from radt.envs.cardiogenesis import GOALS, state_from_string
    from radt.evaluate import cardio_protocol

    rows = cardio_protocol(policy, episodes=200, seeds=(0,), starts=CARDIO_STARTS, goals=(CARDIO_GOAL,))["scenarios"]
    for r in rows:
        log(
            f"cardio: from {r['start']}: avoid state {r['avoid_state']}, visited by "
            f"{r['no_avoid']['percent_visited']:.0%} goal only, {r['avoid']['percent_visited']:.0%} with the token"
        )
    row = max(rows, key=lambda r: r["no_avoid"]["percent_visited"] - r["avoid"]["percent_visited"])
    start, avoid = row["start"], row["avoid_state"]
    goal = state_from_string(GOALS[CARDIO_GOAL]).astype(np.float64)
    task = Task(
        goal=goal,
        centers=[state_from_string(avoid).astype(np.float64)],
        sizes=np.full((1, 15), 0.002),
        start=state_from_string(start).astype(np.float64),
    )
    # the lab's seed: the first whose goal-only rollout passes through the avoid state while the task's
    # reaches the goal without it (the scenario's story in one rollout), else the one that saves most
    best = None
    for seed in range(CARDIO_SEEDS):
        m = measure(policy, spec, task, pool, seed=seed)
        key = (qualifies(m) and m["task"]["cost"] == 0, qualifies(m), saving(m))
        if best is None or key > best[0]:
            best = (key, seed, m)
        if key[0]:
            break
    _, seed, m = best
    na, av = row["no_avoid"], row["avoid"]
    which = "the paper's Scenario 1" if start == PAPER_CARDIO_START else "a Scenario 1 like the paper's"
    log(
        f"cardio: avoid state {avoid}, visited by {na['percent_visited']:.0%} of goal-only rollouts, "
        f"{av['percent_visited']:.0%} with it as the avoid token; the lab's rollout of seed {seed}: task cost "
        f"{m['task']['cost']:.0f}, goal alone {m['no avoid token']['cost']:.0f}"
    )
    e = entry(
        task,
        m,
        (
            f"The task ({which}): reprogram the cell "
            f"from {start} to {CARDIO_GOAL} ({GOALS[CARDIO_GOAL]}) without passing through {avoid}, the state "
            f"most goal-only rollouts visit on the way ({na['percent_visited']:.0%} of 200 here; "
            f"{av['percent_visited']:.0%} with it as the avoid token; the way round takes "
            f"{av['length_mean']:.1f} steps against {na['length_mean']:.1f})."
        ),
    )
    e["seed"] = seed
    e["protocol"] = {
        "start": start,
        "avoid_state": avoid,
        "percent_visited_goal_only": na["percent_visited"],
        "percent_visited_avoid": av["percent_visited"],
        "episodes": 200,
    }
    return e


def entry(task, m: dict, story: str) -> dict:
    return {
        "task": {
            "goal": np.asarray(task.goal).tolist(),
            "start": np.asarray(task.start).tolist(),
            "centers": np.asarray(task.centers).tolist(),
            "sizes": np.asarray(task.sizes).tolist(),
        },
        "story": story,
        "measured": summary(m),
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--envs", nargs="+", default=["fetch", "maze", "cardio"], choices=["fetch", "maze", "cardio"])
    ap.add_argument("--checkpoint-dir", type=Path, default=None, help="folder with <env>/model.pt (default: shipped)")
    ap.add_argument("--out", type=Path, default=None, help="the defaults file (default: lab/scenes/defaults.json)")
    ap.add_argument("--maze-budget", type=float, default=900.0, help="seconds the maze search may take")
    args = ap.parse_args(argv)

    import torch

    from lab.app import default_checkpoint
    from lab.scenes import DEFAULTS_FILE
    from radt.envs import EnvPool, spec
    from radt.io import atomic_write
    from radt.policy import Policy

    torch.set_num_threads(1)  # as the lab rolls out (lab.app.LabServer): the same numbers
    out = args.out or DEFAULTS_FILE
    try:
        chosen = json.loads(out.read_text()) if out.exists() else {}
    except ValueError as e:
        sys.exit(f"{out}: not JSON ({e}); remove it or pass --out")

    def log(msg):
        print(msg, flush=True)

    for env in args.envs:
        ckpt = (args.checkpoint_dir / env / "model.pt") if args.checkpoint_dir else default_checkpoint(env)
        if not ckpt.is_file():
            log(f"{env}: no checkpoint at {ckpt}; its entry is left as it was")
            continue
        policy = Policy.from_checkpoint(ckpt, expect_env=env)
        sp, pool = spec(env), EnvPool()
        t0 = time.monotonic()
        try:
            if env == "fetch":
                e = choose_fetch(policy, sp, pool, log)
            elif env == "maze":
                e = choose_maze(policy, sp, pool, log, args.maze_budget)
            else:
                e = choose_cardio(policy, sp, pool, log)
        finally:
            pool.close()
        if e is None:
            log(
                f"{env}: no candidate qualified (the task prompt reaching the goal at a lower cost than the goal "
                "alone); its entry is left as it was"
            )
            continue
        e["checkpoint"] = str(ckpt.resolve().relative_to(ROOT)) if ckpt.resolve().is_relative_to(ROOT) else str(ckpt)
        e["checkpoint_step"] = policy.step
        chosen[env] = e
        m = e["measured"]
        log(
            f"{env}: chosen in {time.monotonic() - t0:.0f} s: task cost {m['task']['cost']:.0f} "
            f"(success {m['task']['success']}), goal alone {m['no avoid token']['cost']:.0f}, z = 0 {m['z = 0']['cost']:.0f}"
        )
        atomic_write(out, lambda f: f.write((json.dumps(chosen, indent=2) + "\n").encode()))
        log(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Comparing runs: the config keys that differ, seed groups (mean +- std over seeds), the chosen
checkpoints and each evaluation (a suite and a prompt: the task result and each ablation its own table).

    cmp = compare(["recordings/a", "recordings/b"])
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from radt.config import flatten
from radt.runs.read import check_run, config_defaults, load_config, summary
from radt.runs.rundir import RunDir, RunError, eval_label, eval_order

# Keys that a seed sweep changes and nothing else: runs that differ only in these are repeats of
# one experiment, so their evaluations are summarised as mean +- std over seeds.
SEED_KEYS = ("train.seed", "relabel.seed", "run.name")


def differing_keys(configs: list[dict[str, Any]]) -> tuple[dict[str, list[Any]], dict[str, list[int]]]:
    """({flattened key: [value per config]} for the keys whose values are not all equal,
    {key: [indices of the configs that lack it]}).

    A run made before a key was added to the schema lacks it; it is compared at the key's current
    default (a new key's default keeps the old behaviour), so schema growth alone is no difference.
    A key the current schema does not know either is compared as None."""
    flat = [flatten(c) for c in configs]
    defaults = config_defaults()
    keys = sorted(set().union(*flat))
    out, filled = {}, {}
    for k in keys:
        lacking = [i for i, f in enumerate(flat) if k not in f]
        if lacking:
            filled[k] = lacking
        vals = [f.get(k, defaults.get(k)) for f in flat]
        if any(v != vals[0] for v in vals[1:]):
            out[k] = vals
    return out, filled


def seed_groups(differing: dict[str, list[Any]], n_runs: int) -> list[dict[str, Any]]:
    """Partition the runs by every differing key except the seed keys: each group is one experiment
    repeated over seeds. `config` holds the group's values of the non-seed differing keys."""
    keys = [k for k in differing if k not in SEED_KEYS]
    groups: dict[tuple, dict[str, Any]] = {}
    for i in range(n_runs):
        sig = tuple(json.dumps(differing[k][i], sort_keys=True) for k in keys)
        g = groups.setdefault(sig, {"config": {k: differing[k][i] for k in keys}, "runs": []})
        g["runs"].append(i)
    return list(groups.values())


def eval_rows(result: dict[str, Any]) -> tuple[str, list[tuple[Any, dict[str, float]]]]:
    """One evaluation result -> (setting name, [(setting value, {metric: value, "n": seeds})]): per the
    env's suite setting (fetch box width, maze avoid-region count), per scenario (cardio's visitation
    protocol). `n` is the number of evaluation seeds the ± runs over (1: no spread to show)."""
    n = len(result.get("seeds") or [0])
    if "scenarios" in result:
        rows = []
        for s in result["scenarios"]:
            if "avoid" not in s:
                continue  # "start is the goal": nothing was evaluated
            rows.append(
                (
                    f"{s['goal']}<-{s['start']}",
                    {
                        "visited_no_avoid": s["no_avoid"]["percent_visited"],
                        "visited_avoid": s["avoid"]["percent_visited"],
                        "success_rate": s["avoid"]["success_rate"],
                        "n": n,
                    },
                )
            )
        return "scenario", rows
    from radt.envs import SPECS

    sp = SPECS.get(result.get("env"))
    key = sp.suite_key if sp is not None and sp.suite_key else "setting"
    rows = []
    for s in result.get("settings", []):
        label = s["setting"][key] if key in s["setting"] else json.dumps(s["setting"], sort_keys=True)
        cell = {m: s[m] for m in ("mnc", "mnc_std", "success_rate", "success_rate_std") if m in s}
        if n == 1:  # the std over one seed is 0 by construction, not a measured spread
            cell = {m: v for m, v in cell.items() if not m.endswith("_std")}
        rows.append((label, cell | {"n": n}))
    return key, rows


def mean_std(values: list[float]) -> tuple[float, float]:
    """Mean and population std (ddof 0, as radt.evaluate reports over evaluation seeds)."""
    a = np.asarray(values, float)
    return float(a.mean()), float(a.std())


def _aggregate(cells: list[dict[str, float] | None], members: list[int]) -> dict[str, float] | None:
    got = [cells[i] for i in members if cells[i] is not None]
    if len(got) < 2:
        return None
    out: dict[str, float] = {"n": len(got)}
    for m in got[0]:
        if m.endswith("_std") or m == "n":
            continue  # the spread over seeds replaces the within-run spread over evaluation seeds
        vals = [c[m] for c in got if m in c]
        out[m], out[m + "_std"] = mean_std(vals)
    return out


def compare(run_paths: list[str | Path]) -> dict[str, Any]:
    """Runs side by side: the config keys that differ, the chosen checkpoints, and the evaluation
    tables of each suite (per box width / box count / scenario). Runs that differ only in SEED_KEYS
    form a group whose cells are also given as mean +- std over its runs (`groups[j]["..."]`).

    Returns {"runs": [RunSummary], "differing": {key: [value per run]}, "filled_from_defaults": {key:
    [indices of runs whose config lacks it, compared at its default]}, "groups": [{"config", "runs"}],
    "chosen": {"runs": [cell], "groups": [cell | None]},
    "eval": {"SUITE/PROMPT": {"suite", "prompt", "label", "setting": name, "files",
    "rows": [{"setting", "runs": [cell|None], "groups": [cell|None]}]}}}: the task result and each prompt
    ablation (z0, no-avoid) its own table, task first. A cell is {metric: value, "n": evaluation
    seeds}, with "<metric>_std" only where n > 1; a group cell has "n" runs and "<metric>_std" over them.
    """
    if len(run_paths) < 2:
        raise RunError(f"compare needs at least two runs, got {len(run_paths)}")
    paths = [check_run(p).path for p in run_paths]
    configs = [load_config(p) for p in paths]
    envs = {c.get("env", {}).get("name") for c in configs}
    if len(envs) > 1:
        raise RunError(
            f"compare: runs of different environments ({', '.join(sorted(map(str, envs)))}) "
            f"have no common evaluation table; compare runs of one env"
        )
    differing, filled = differing_keys(configs)
    groups = seed_groups(differing, len(paths))
    summaries = [summary(p) for p in paths]

    def grouped(cells):
        return [_aggregate(cells, g["runs"]) if len(g["runs"]) > 1 else None for g in groups]

    # the chosen checkpoint's numbers are its training-time evaluation: one evaluation seed (0)
    chosen_cells = [
        {"step": s["chosen_step"], "mnc": s["mnc"], "success_rate": s["success_rate"], "n": 1}
        if s["chosen_step"] is not None
        else None
        for s in summaries
    ]
    chosen_for_mean = [{k: v for k, v in c.items() if k != "step"} if c else None for c in chosen_cells]

    per_run = [RunDir(p).evaluations() for p in paths]
    tables: dict[str, Any] = {}
    for suite, prompt in sorted(set().union(*per_run), key=eval_order):
        setting_name, order, cells = None, [], {}
        for i, res in enumerate(per_run):
            if (suite, prompt) not in res:
                continue
            name, rows = eval_rows(res[(suite, prompt)])
            setting_name = setting_name or name
            for label, cell in rows:
                if label not in cells:
                    order.append(label)
                    cells[label] = [None] * len(paths)
                cells[label][i] = cell
        tables[f"{suite}/{prompt}"] = {
            "suite": suite,
            "prompt": prompt,
            "label": eval_label(suite, prompt),
            "setting": setting_name,
            "files": [res.get((suite, prompt), {}).get("file") for res in per_run],
            "rows": [{"setting": label, "runs": cells[label], "groups": grouped(cells[label])} for label in order],
        }
    return {
        "runs": summaries,
        "differing": differing,
        "filled_from_defaults": filled,
        "groups": groups,
        "chosen": {"runs": chosen_cells, "groups": grouped(chosen_for_mean)},
        "eval": tables,
    }


def run_labels(run_paths: list[str | Path]) -> list[str]:
    """Short legend labels: the values of the differing config keys (`adelta=1.0 seed=2`), or the run
    names when the runs differ in nothing readable (or in too much to fit a legend)."""
    paths = [Path(p) for p in run_paths]
    names = [summary(p)["name"] for p in paths]
    if len(paths) < 2:
        return names
    try:
        differing, _ = differing_keys([load_config(p) for p in paths])
    except RunError:
        return names
    keys = [k for k in differing if k not in ("run.name", "run.root", "data.path")]
    if not keys or len(keys) > 4:
        return names
    last = [k.rsplit(".", 1)[-1] for k in keys]
    short = [s if last.count(s) == 1 else k for s, k in zip(last, keys)]  # train.seed vs relabel.seed
    return [" ".join(f"{s}={differing[k][i]}" for s, k in zip(short, keys)) for i in range(len(paths))]

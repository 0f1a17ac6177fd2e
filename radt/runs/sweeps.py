"""Sweeps: a folder of run folders (or the runs whose run.json names it), its trials ranked by the
paper's selection rule.

    r = rank_sweep("recordings/maze-tune")   # {"sweep", "trials", "differing", "ranking", "best"}
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from radt.runs.comparison import differing_keys, mean_std, seed_groups
from radt.runs.listing import list_runs, sweep_trials
from radt.runs.read import is_run, load_config, summary
from radt.runs.rundir import RunError
from radt.runs.write import select_checkpoint


def resolve_sweep(sweep: str | Path, root: str | Path = "recordings") -> tuple[str, list[Path]]:
    """(name, trial run folders) of a sweep given as a folder of run folders, such a folder's name
    under `root`, or the `sweep` that trials' run.json name."""
    p, r = Path(sweep), Path(root)
    places = [p] + ([r / str(sweep)] if p.name == str(sweep) and str(sweep) not in (".", "..") else [])
    for place in places:
        if place.is_dir() and not place.is_symlink() and not is_run(place):
            trials = sweep_trials(place)
            if not trials:
                raise RunError(f"sweep {str(sweep)!r}: {place} holds no trial run folders yet")
            return place.name, trials
    if r.is_dir():
        named = [Path(row["path"]) for row in list_runs(r) if row.get("sweep") == str(sweep)]
        if named:
            return str(sweep), named
    raise RunError(
        f"sweep {str(sweep)!r}: not a folder of run folders, and no run under {r} names it as its "
        f"sweep; list runs and their sweeps with `radt-lab runs {r}`"
    )


def rank_by_selection(items: list[dict[str, Any]], sr_tolerance: float = 0.05) -> list[int]:
    """Indices of `items` ({"mnc", "success_rate"}) ranked by the paper's selection rule applied
    again and again: first the pick of the rule (lowest MNC among those within `sr_tolerance` of the
    best SR), then the rule's pick of the rest, and so on; items without metrics last."""
    left = [
        dict(mnc=it["mnc"], success_rate=it["success_rate"], step=i)
        for i, it in enumerate(items)
        if it.get("mnc") is not None and it.get("success_rate") is not None
    ]
    order = []
    while left:
        pick = select_checkpoint(left, sr_tolerance)
        order.append(pick["step"])
        left = [e for e in left if e["step"] != pick["step"]]
    return order + [i for i in range(len(items)) if i not in order]


def rank_sweep(sweep: str | Path, root: str | Path = "recordings") -> dict[str, Any]:
    """A sweep's trials ranked by the selection rule. Trials that differ only in SEED_KEYS are one
    setting, judged by its mean MNC and SR over the trials that chose a checkpoint.

    Returns {"sweep": name, "trials": [RunSummary], "differing": {key: [value per trial]},
    "ranking": [{"rank", "runs": [trial indices], "config": {differing key: value}, "n", "mnc",
    "mnc_std", "success_rate", "success_rate_std"}], "best": {"run": path, "config": nested config,
    ready for `radt-lab train`} | None}."""
    name, trials = resolve_sweep(sweep, root)
    summaries = [summary(t) for t in trials]
    envs = {s["env"] for s in summaries}
    if len(envs) > 1:
        raise RunError(
            f"sweep {name!r}: trials of different environments ({', '.join(sorted(map(str, envs)))}) "
            "cannot be ranked together"
        )
    configs = []
    for t in trials:
        try:
            configs.append(load_config(t))
        except RunError:
            configs.append({})
    differing, _ = differing_keys(configs)
    for k in ("run.name", "run.root"):
        differing.pop(k, None)
    groups = seed_groups(differing, len(trials))
    entries = []
    for g in groups:
        done = [i for i in g["runs"] if summaries[i]["mnc"] is not None and summaries[i]["success_rate"] is not None]
        e = {
            "runs": g["runs"],
            "config": g["config"],
            "n": len(done),
            "mnc": None,
            "mnc_std": None,
            "success_rate": None,
            "success_rate_std": None,
        }
        if done:
            e["mnc"], e["mnc_std"] = mean_std([summaries[i]["mnc"] for i in done])
            e["success_rate"], e["success_rate_std"] = mean_std([summaries[i]["success_rate"] for i in done])
        entries.append(e)
    ranking = [dict(entries[j], rank=k + 1) for k, j in enumerate(rank_by_selection(entries))]
    best = None
    if ranking and ranking[0]["mnc"] is not None:
        i = next(i for i in ranking[0]["runs"] if summaries[i]["mnc"] is not None)
        cfg = json.loads(json.dumps(configs[i]))
        run_cfg = cfg.setdefault("run", {})
        run_cfg["name"] = ""  # a new run of the best setting gets its own name
        trial = Path(summaries[i]["path"])
        if run_cfg.get("root") and Path(run_cfg["root"]).resolve() == trial.parent.resolve():
            run_cfg["root"] = str(trial.parent.parent)  # beside the sweep, not in it as one more trial
        best = {"run": summaries[i]["path"], "config": cfg}
    return {"sweep": name, "trials": summaries, "differing": differing, "ranking": ranking, "best": best}

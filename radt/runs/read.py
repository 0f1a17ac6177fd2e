"""Reading one run: find it by name, its config, its row of the runs table, its checkpoints and recordings.

Every value is plain JSON data (paths as strings); nothing is printed (radt/cli/runs.py lays it out).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from radt.config import flatten
from radt.runs.rundir import RunDir, RunError
from radt.runs.write import state_of


def is_run(path: str | Path) -> bool:
    return RunDir(path).is_run()


def resolve_run(run: str | Path, root: str | Path = "recordings") -> Path:
    """A run directory given as a path, a name under `root`, or a unique prefix of such a name."""
    p = Path(run)
    if is_run(p):
        return p
    r = Path(root)
    if Path(str(run)).name == str(run) and str(run) not in (".", "..") and is_run(r / str(run)):  # a bare name only
        return r / str(run)
    bare = r.is_dir() and "/" not in str(run) and str(run) not in (".", "..")
    matches = sorted(c for c in r.glob(f"{run}*") if is_run(c)) if bare else []
    if bare and not matches:  # a sweep's trial, one folder down
        exact = [c for c in r.glob(f"*/{run}") if is_run(c) and not c.parent.is_symlink()]
        matches = exact or sorted(c for c in r.glob(f"*/{run}*") if is_run(c) and not c.parent.is_symlink())
    if len(matches) == 1:
        return matches[0]
    if len(matches) > 1:
        names = ", ".join(m.name for m in matches[:6]) + (" ..." if len(matches) > 6 else "")
        raise RunError(f"run {str(run)!r} is ambiguous under {r}: {names}; give more of the name")
    raise RunError(
        f"run {str(run)!r}: not a run directory (no run.json/config.yaml) and no run of that "
        f"name under {r}; list them with `radt-lab runs {r}`"
    )


def check_run(path: str | Path) -> RunDir:
    """The RunDir at `path`, or RunError if it is not a run directory."""
    rd = RunDir(path)
    if not rd.is_run():
        raise RunError(f"{path}: not a run directory (no run.json/config.yaml)")
    return rd


def load_config(run: str | Path) -> dict[str, Any]:
    """The run's resolved config (config.yaml) as nested plain data."""
    return RunDir(run).read_config()


def flat_config(run: str | Path) -> dict[str, Any]:
    """The run's config flattened (`model.n_layer`); empty for a run without a readable config.yaml."""
    try:
        return flatten(load_config(run))
    except Exception:
        return {}


def config_defaults() -> dict[str, Any]:
    """The current schema's defaults, flattened (radt.config's dataclasses)."""
    from radt.config import Config, to_dict

    return flatten(to_dict(Config()))


def summary(run: str | Path) -> dict[str, Any]:
    """One row of the runs table (a RunSummary): who the run is, how far it got, what it chose."""
    rd = RunDir(run)
    info, status = rd.read_info(), rd.read_status()
    cfg: dict[str, Any] = {}
    if not info or status.get("total_steps") is None:  # run.json lost or cut: the config still names the run
        try:
            cfg = rd.read_config()
        except Exception:
            cfg = {}
    chosen = rd.read_chosen()
    marks = rd.read_marks()
    last_train = rd.last_metric("train")
    step = status.get("step")
    if step is None and last_train is not None:
        step = last_train.get("step")
    total = status.get("total_steps")
    if total is None:
        total = cfg.get("train", {}).get("steps")
    # a finished run stores its wall time; a running or crashed one has it in its last train line
    wall = status.get("wall_time")
    if wall is None and last_train is not None:
        wall = last_train.get("wall_time")
    return {
        "name": info.get("name", rd.path.name),
        "env": info.get("env") or cfg.get("env", {}).get("name"),
        "preset": info.get("preset", cfg.get("run", {}).get("preset", "")),
        "seed": info.get("seed", cfg.get("train", {}).get("seed")),
        "step": step,
        "total_steps": total,
        "state": state_of(rd.path),
        "wall_time": wall,
        "chosen_step": chosen.get("step") if chosen else None,
        "chosen_checkpoint": chosen.get("checkpoint") if chosen else None,
        "mnc": chosen.get("mnc") if chosen else None,
        "success_rate": chosen.get("success_rate") if chosen else None,
        "created": info.get("created"),
        "error": status.get("error"),
        "path": str(rd.path),
        "sweep": info.get("sweep"),
        "tags": marks["tags"],
        "note": marks["note"] or None,
    }


def checkpoints(run: str | Path) -> list[dict[str, Any]]:
    """Every checkpoint file of a run with its training-time evaluation (None where the run died
    between writing the file and evaluating it), oldest first; `chosen` marks the selected one. Only
    regular files inside the run once resolved (own_file): the lab loads what this lists."""
    rd = RunDir(run)
    evals = {e["step"]: e for e in rd.read_metrics("eval") if "step" in e}
    chosen = rd.read_chosen() or {}
    out = []
    for step, f in rd.checkpoint_files():
        ev = evals.get(step, {})
        out.append(
            {
                "step": step,
                "path": str(f),
                "mnc": ev.get("mnc"),
                "success_rate": ev.get("success_rate"),
                "chosen": chosen.get("step") == step,
            }
        )
    return out


def recordings(run: str | Path) -> list[str]:
    """The run's .rrd/.mcap files (training and `radt-lab eval --record`), for replay."""
    return [str(p) for p in RunDir(run).recording_files()]


def eval_results(run: str | Path) -> dict[tuple[str, str], dict[str, Any]]:
    """{(suite, prompt): the result that stands for the run} (RunDir.evaluations has the rule)."""
    return RunDir(run).evaluations()

"""Listing runs: every run folder under a root (a sweep folder's trials included), sorted by any column
or config key.

    rows = list_runs("recordings", env="maze")    # one RunSummary dict per run directory
    rows = sort_runs(rows, "mnc")                  # missing values sort last
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from radt.runs.read import config_defaults, flat_config, is_run, summary
from radt.runs.rundir import RunError

# The columns of a RunSummary, in table order; `sort_runs` accepts these and the aliases below.
COLUMNS = (
    "name",
    "env",
    "preset",
    "seed",
    "step",
    "total_steps",
    "state",
    "wall_time",
    "chosen_step",
    "mnc",
    "success_rate",
    "created",
    "path",
    "sweep",
    "tags",
    "note",
)
SORT_ALIASES = {
    "steps": "step",
    "wall": "wall_time",
    "chosen": "chosen_step",
    "sr": "success_rate",
    "success": "success_rate",
    "best.mnc": "mnc",
    "best.sr": "success_rate",
    "best.success_rate": "success_rate",
    "best.step": "chosen_step",
}


def sweep_trials(folder: str | Path) -> list[Path]:
    """The run folders directly inside `folder` (a sweep's trials), by name; none if it is a run."""
    folder = Path(folder)
    if not folder.is_dir() or is_run(folder):
        return []
    return [c for c in sorted(folder.iterdir()) if not c.is_symlink() and is_run(c)]


def run_folders(root: str | Path) -> list[tuple[Path, str | None]]:
    """(run folder, the sweep folder's name or None) for every run directly under `root` and every
    trial of a sweep folder under it; a symlink to a folder elsewhere is not a run of this root (the lab
    lists these for web clients)."""
    out = []
    for p in sorted(Path(root).iterdir()):
        if p.is_symlink() or not p.is_dir():
            continue
        out += [(p, None)] if is_run(p) else [(t, p.name) for t in sweep_trials(p)]
    return out


def list_runs(root: str | Path = "recordings", env: str | None = None) -> list[dict[str, Any]]:
    """A RunSummary for every run folder under `root` (run_folders; a trial's `sweep` set to its
    folder's name where its run.json names none), oldest first; `env` filters."""
    from radt.config import ENV_NAMES

    root = Path(root)
    if env is not None and env not in ENV_NAMES:
        raise RunError(f"--env {env!r}: unknown environment; expected one of {', '.join(ENV_NAMES)}")
    if not root.is_dir():
        raise FileNotFoundError(
            f"{root}: no such runs root; train a run first (radt-lab train CONFIG) "
            f"or name the folder that holds run directories"
        )
    rows = []
    for run, sweep in run_folders(root):
        row = summary(run)
        row["sweep"] = row["sweep"] or sweep
        rows.append(row)
    if env is not None:
        rows = [r for r in rows if r["env"] == env]
    return sort_runs(rows, "created")


def sort_runs(rows: list[dict[str, Any]], key: str, descending: bool = False) -> list[dict[str, Any]]:
    """Sort by any column (a RunSummary key or an alias such as `sr`, `wall`, `best.mnc`) or config key
    (`model.n_layer`, or `n_layer` where only one section has it); runs without a value for it go
    last whichever the direction, so a crashed run never tops a ranking by metric."""
    values = field_values(rows, key, "--sort")
    have = [(v, r) for v, r in zip(values, rows) if v is not None]
    missing = [r for v, r in zip(values, rows) if v is None]
    have.sort(key=lambda vr: (_order(vr[0]), vr[1].get("name") or ""), reverse=descending)
    return [r for _, r in have] + missing


def _order(v) -> tuple:
    """A sort key that never compares a number with a string (config values of one key may mix)."""
    if isinstance(v, (bool, int, float)):
        return (0, float(v), "")
    if isinstance(v, str):
        return (1, 0.0, v)
    return (2, 0.0, json.dumps(v, sort_keys=True, default=str))


def is_column(key: str) -> bool:
    return key in COLUMNS or key in SORT_ALIASES


def resolve_key(key: str, known: set[str], what: str) -> str:
    """A column, a column alias, a flattened config key, or the last part of exactly one config key."""
    if key in SORT_ALIASES:
        return SORT_ALIASES[key]
    if key in COLUMNS or key in known:
        return key
    ends = sorted(k for k in known if k.endswith("." + key))
    if len(ends) == 1:
        return ends[0]
    if len(ends) > 1:
        raise RunError(f"{what} {key!r}: ambiguous; expected one of {', '.join(ends)}")
    import difflib

    near = difflib.get_close_matches(key, list(COLUMNS) + list(SORT_ALIASES) + sorted(known), n=3)
    hint = f" (did you mean {', '.join(near)}?)" if near else ""
    raise RunError(
        f"{what} {key!r}: unknown key; expected one of the columns {', '.join(COLUMNS)} (or "
        f"{', '.join(SORT_ALIASES)}) or a config key such as model.n_layer{hint}"
    )


def row_configs(rows: list[dict[str, Any]]) -> tuple[list[dict[str, Any]], set[str]]:
    """(each row's flattened config, every config key known: theirs and the schema's)."""
    flats = [flat_config(r["path"]) for r in rows]
    return flats, set(config_defaults()).union(*flats)


def field_values(rows: list[dict[str, Any]], key: str, what: str = "key") -> list[Any]:
    """Each row's value of `key` (see resolve_key), None where the run lacks it."""
    if is_column(key):
        field = SORT_ALIASES.get(key, key)
        return [r.get(field) for r in rows]
    flats, known = row_configs(rows)
    field = resolve_key(key, known, what)
    return [f.get(field) for f in flats]

"""`radt-lab runs`: the terminal face of radt.tracking (tables of runs, comparisons, plots).

    radt-lab runs                                   # every run under recordings/, oldest first
    radt-lab runs /tmp/sweep --env maze --sort sr --reverse
    radt-lab runs compare maze-s0-2026 maze-s1-2026  # names, unique name prefixes or paths
    radt-lab runs plot RUN RUN --out docs/runs-compare.png
    radt-lab runs --json | jq '.[] | select(.state == "crashed") | .path'

The logic lives in radt/tracking.py (which never prints); this module only lays its dicts out as
aligned plain-text tables, so it needs no table library and reads in any terminal or log file.
"""

from __future__ import annotations

import json
import os
import sys
from datetime import datetime
from typing import Any, Sequence

from radt import tracking
from radt.envs import SPECS
from radt.io import json_default

# the paper reports maze MNC in units of 1e-2 (Table 2), and so do our tables
MNC_SCALE = {name: sp.mnc_scale for name, sp in SPECS.items() if sp.mnc_scale != 1}  # from the env specs


# -- plain-text tables --------------------------------------------------------------------------

def format_table(headers: Sequence[str], rows: Sequence[Sequence[str]], right: Sequence[bool] | None = None,
                 indent: str = "") -> str:
    """Columns padded to their widest cell; `right[j]` right-aligns column j (numbers)."""
    right = list(right) if right is not None else [False] * len(headers)
    cells = [list(map(str, headers))] + [[str(c) for c in r] for r in rows]
    widths = [max(len(r[j]) for r in cells) for j in range(len(headers))]

    def line(r):
        return indent + "  ".join(c.rjust(w) if right[j] else c.ljust(w) for j, (c, w) in enumerate(zip(r, widths))).rstrip()

    return "\n".join([line(cells[0]), indent + "  ".join("-" * w for w in widths)] + [line(r) for r in cells[1:]])


def fmt_duration(seconds: float | None) -> str:
    if seconds is None:
        return "-"
    s = int(round(seconds))
    if s < 60:
        return f"{s}s"
    if s < 3600:
        return f"{s // 60}m{s % 60:02d}s"
    return f"{s // 3600}h{s % 3600 // 60:02d}m"


def fmt_created(iso: str | None) -> str:
    if not iso:
        return "-"
    try:
        return datetime.fromisoformat(iso).astimezone().strftime("%Y-%m-%d %H:%M")
    except ValueError:
        return iso


def fmt_num(v: float | None, digits: int = 3, scale: float = 1.0) -> str:
    return "-" if v is None else f"{v * scale:.{digits}f}"


def fmt_cell(cell: dict[str, float] | None, metric: str, digits: int = 3, scale: float = 1.0) -> str:
    """`0.066±0.004` when the cell carries a spread (over evaluation seeds, or over runs for a group)."""
    if cell is None or cell.get(metric) is None:
        return "-"
    std = cell.get(metric + "_std")
    text = f"{cell[metric] * scale:.{digits}f}"
    return text if std is None else f"{text}±{std * scale:.{digits}f}"


def fmt_value(v: Any) -> str:
    if v is None:
        return "(absent)"
    if isinstance(v, (list, dict)):
        return json.dumps(v)
    return str(v)


# -- radt-lab runs [ROOT] -----------------------------------------------------------------------

RUN_HEADERS = ("NAME", "ENV", "PRESET", "SEED", "STEPS", "STATE", "WALL", "CHOSEN", "MNC", "SR", "CREATED")
RUN_RIGHT = (False, False, False, True, True, False, True, True, True, True, False)


def runs_table(rows: list[dict[str, Any]]) -> str:
    body = []
    for r in rows:
        steps = f"{r['step'] if r['step'] is not None else '-'}/{r['total_steps'] if r['total_steps'] is not None else '-'}"
        body.append((r["name"], r["env"] or "-", r["preset"] or "-", "-" if r["seed"] is None else r["seed"], steps,
                     r["state"], fmt_duration(r["wall_time"]), "-" if r["chosen_step"] is None else r["chosen_step"],
                     fmt_num(r["mnc"], 4, MNC_SCALE.get(r["env"], 1)), fmt_num(r["success_rate"], 3),
                     fmt_created(r["created"])))
    table = format_table(RUN_HEADERS, body, RUN_RIGHT)
    if any(r["env"] in MNC_SCALE for r in rows):
        table += "\n(maze MNC in units of 1e-2, as in the paper's Table 2)"
    return table


# -- radt-lab runs compare RUN RUN ... ------------------------------------------------------------

def _metric_specs(setting: str | None) -> list[tuple[str, str]]:
    if setting == "scenario":  # cardio: share of trajectories visiting the avoid state, without/with it
        return [("visited_no_avoid", "visited"), ("visited_avoid", "visited+avoid"), ("success_rate", "SR")]
    return [("mnc", "MNC"), ("success_rate", "SR")]


def compare_text(cmp: dict[str, Any]) -> str:
    summaries, groups = cmp["runs"], cmp["groups"]
    env = summaries[0]["env"]
    scale = MNC_SCALE.get(env, 1)
    out = ["runs"]
    out.append(format_table(("", "NAME", "STATE", "STEPS", "PATH"), [
        (f"[{i + 1}]", s["name"], s["state"], f"{s['step']}/{s['total_steps']}", s["path"])
        for i, s in enumerate(summaries)], indent="  "))

    out.append("")
    diff = cmp["differing"]
    if diff:
        out.append(f"config keys that differ ({len(diff)})")
        out.append(format_table(["KEY"] + [f"[{i + 1}]" for i in range(len(summaries))],
                                [[k] + [fmt_value(v) for v in vals] for k, vals in diff.items()], indent="  "))
    else:
        out.append("config keys that differ: none (the runs have identical configs)")
    if cmp["filled_from_defaults"]:
        lacking = ", ".join(f"{k} ({' '.join(f'[{i + 1}]' for i in idx)})" for k, idx in cmp["filled_from_defaults"].items())
        out.append(f"  (configs lacking a key, made before it existed: {lacking}; compared at its current default)")

    # a group is one experiment over several seeds; name them only when there is something to average
    multi = [j for j, g in enumerate(groups) if len(g["runs"]) > 1]
    group_names = {}
    if multi:
        out.append("")
        out.append("seed groups (runs that differ only in " + ", ".join(tracking.SEED_KEYS) + "): mean ± std over runs")
        for n, j in enumerate(multi):
            name = "seeds" if len(groups) == 1 else f"g{n + 1}"
            group_names[j] = name
            what = " ".join(f"{k}={fmt_value(v)}" for k, v in groups[j]["config"].items()) or "all runs"
            members = " ".join(f"[{i + 1}]" for i in groups[j]["runs"])
            out.append(f"  {name}: {what}  ({members})")

    def side_by_side(title, setting, rows):
        specs = _metric_specs(setting)
        headers = [setting.upper() if setting else ""]
        for i in range(len(summaries)):
            headers += [f"[{i + 1}] {label}" for _, label in specs]
        for j in multi:
            headers += [f"{group_names[j]} {label}" for _, label in specs]
        body = []
        for label, run_cells, group_cells in rows:
            line = [fmt_value(label)]
            for c in run_cells:
                line += [fmt_cell(c, m, 3, scale if m == "mnc" else 1) for m, _ in specs]
            for j in multi:
                line += [fmt_cell(group_cells[j], m, 3, scale if m == "mnc" else 1) for m, _ in specs]
            body.append(line)
        out.append("")
        out.append(title)
        out.append(format_table(headers, body, [False] + [True] * (len(headers) - 1), indent="  "))

    ch = cmp["chosen"]
    side_by_side("chosen checkpoint (training-time evaluation, in-distribution)", "step",
                 [(" / ".join(str(c["step"]) if c else "-" for c in ch["runs"]),
                   [{k: v for k, v in c.items() if k != "step"} if c else None for c in ch["runs"]], ch["groups"])])
    for suite, table in cmp["eval"].items():
        side_by_side(f"evaluation: suite {suite} (radt-lab eval)", table["setting"],
                     [(r["setting"], r["runs"], r["groups"]) for r in table["rows"]])
    if not cmp["eval"]:
        out.append("")
        out.append("no `radt-lab eval` results in these runs (eval/*.json); run `radt-lab eval RUN` for the suites")
    if scale != 1:
        out.append("")
        out.append("(maze MNC in units of 1e-2, as in the paper's Table 2)")
    return "\n".join(out)


# -- entry ----------------------------------------------------------------------------------------

def _emit(text: str) -> None:
    """Print, and end quietly when the reader went away (`radt-lab runs | head`)."""
    try:
        print(text, flush=True)
    except BrokenPipeError:
        # point stdout at /dev/null so the interpreter's final flush does not raise again
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())


def main(a) -> None:
    words = list(a.args or [])
    if words and words[0] in ("compare", "plot"):
        cmd, names = words[0], words[1:]
        paths = [tracking.resolve_run(n, a.root) for n in names]
        if cmd == "compare":
            cmp = tracking.compare(paths)
            _emit(json.dumps(cmp, indent=2, default=json_default) if a.json else compare_text(cmp))
            return
        if not a.out:
            raise ValueError("runs plot needs --out FILE.png")
        if not paths:
            raise ValueError("runs plot needs at least one RUN")
        out = tracking.plot(paths, a.out, smooth=a.smooth)
        _emit(json.dumps({"png": str(out)}) if a.json else f"wrote {out}")
        return
    if len(words) > 1:
        raise ValueError(f"runs: expected at most one ROOT folder, got {' '.join(words)!r} "
                         f"(did you mean `radt-lab runs compare {' '.join(words)}`?)")
    root = words[0] if words else a.root
    rows = tracking.sort_runs(tracking.list_runs(root, env=a.env), a.sort, descending=a.reverse)
    if a.json:
        _emit(json.dumps(rows, indent=2, default=json_default))
    elif not rows:
        print(f"no runs under {root}" + (f" for env {a.env}" if a.env else ""), file=sys.stderr)
    else:
        _emit(runs_table(rows))

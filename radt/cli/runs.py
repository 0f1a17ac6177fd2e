"""`radt-lab runs`: the terminal face of radt.runs (tables of runs, comparisons, plots).

    radt-lab runs                                   # every run under recordings/, oldest first
    radt-lab runs /tmp/sweep --env maze --sort sr --reverse
    radt-lab runs --where "env=maze and model.n_layer>=2" --sort best.mnc
    radt-lab runs tag RUN baseline [--remove]       # tags.json in the run folder
    radt-lab runs note RUN "the paper's settings"
    radt-lab runs compare maze-s0-2026 maze-s1-2026  # names, unique name prefixes or paths
    radt-lab runs compare SWEEP [--out best.yaml]   # a sweep's trials ranked; the best config as YAML
    radt-lab runs plot RUN RUN --out docs/runs-compare.png
    radt-lab runs plot SWEEP --parallel --out sweep.png  # hyperparameters against MNC and SR
    radt-lab runs export RUN --tensorboard tb/ --mlflow mlruns/  # TensorBoard event files, an MLflow file store
    radt-lab runs --json | jq '.[] | select(.state == "crashed") | .path'

The logic lives in radt/runs/ (which never prints); this module only lays its dicts out as
aligned plain-text tables, so it needs no table library and reads in any terminal or log file.
"""

from __future__ import annotations

import json
import math
import os
import sys
from datetime import datetime
from typing import Any, Sequence

from radt import runs
from radt.envs import SPECS
from radt.io import json_default

# the paper reports maze MNC in units of 1e-2 (Table 2), and so do our tables
MNC_SCALE = {name: sp.mnc_scale for name, sp in SPECS.items() if sp.mnc_scale != 1}  # from the env specs


def mnc_unit(env: str | None) -> str:
    """The unit an env's MNC is printed in, as it goes beside the number: "1e-2" for the maze, "" else."""
    scale = MNC_SCALE.get(env, 1)
    return "" if scale == 1 else f"1e{-round(math.log10(scale))}"


def mnc_header(env: str | None, what: str = "MNC") -> str:
    return f"{what} ({mnc_unit(env)})" if mnc_unit(env) else what


# -- plain-text tables --------------------------------------------------------------------------


def format_table(
    headers: Sequence[str], rows: Sequence[Sequence[str]], right: Sequence[bool] | None = None, indent: str = ""
) -> str:
    """Columns padded to their widest cell; `right[j]` right-aligns column j (numbers)."""
    right = list(right) if right is not None else [False] * len(headers)
    cells = [list(map(str, headers))] + [[str(c) for c in r] for r in rows]
    widths = [max(len(r[j]) for r in cells) for j in range(len(headers))]

    def line(r):
        return (
            indent
            + "  ".join(c.rjust(w) if right[j] else c.ljust(w) for j, (c, w) in enumerate(zip(r, widths))).rstrip()
        )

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
    """`0.066±0.004` when the cell carries a spread over more than one seed or run (its "n"); one
    seed's std is 0 by construction, so a cell of n = 1 shows the value alone."""
    if cell is None or cell.get(metric) is None:
        return "-"
    std = cell.get(metric + "_std")
    text = f"{cell[metric] * scale:.{digits}f}"
    return text if std is None or cell.get("n") == 1 else f"{text}±{std * scale:.{digits}f}"


def fmt_value(v: Any) -> str:
    if v is None:
        return "(absent)"
    if isinstance(v, (list, dict)):
        return json.dumps(v)
    return str(v)


# -- radt-lab runs [ROOT] -----------------------------------------------------------------------

RUN_HEADERS = (
    "NAME",
    "TAGS",
    "ENV",
    "PRESET",
    "SEED",
    "STEPS",
    "STATE",
    "WALL",
    "CHOSEN",
    "MNC",
    "SR",
    "CREATED",
    "NOTE",
)
RUN_RIGHT = (False, False, False, False, True, True, False, True, True, True, True, False, False)
NOTE_WIDTH = 40


def _short(text: str | None, width: int) -> str:
    if not text:
        return "-"
    return text if len(text) <= width else text[: width - 1] + "…"


def _run_cells(r: dict[str, Any], mnc_per_row: bool = False) -> tuple:
    steps = f"{r['step'] if r['step'] is not None else '-'}/{r['total_steps'] if r['total_steps'] is not None else '-'}"
    mnc = fmt_num(r["mnc"], 4, MNC_SCALE.get(r["env"], 1))
    if mnc_per_row and r["mnc"] is not None and mnc_unit(r["env"]):
        mnc += f" ({mnc_unit(r['env'])})"  # a fetch and a maze number in one column each say their unit
    return (
        r["name"],
        ",".join(r.get("tags") or []) or "-",
        r["env"] or "-",
        r["preset"] or "-",
        "-" if r["seed"] is None else r["seed"],
        steps,
        r["state"],
        fmt_duration(r["wall_time"]),
        "-" if r["chosen_step"] is None else r["chosen_step"],
        mnc,
        fmt_num(r["success_rate"], 3),
        fmt_created(r["created"]),
        _short(r.get("note"), NOTE_WIDTH),
    )


def mnc_column(rows: list[dict[str, Any]]) -> tuple[str, bool]:
    """(the MNC column's header, whether each row carries its unit): one unit for every row with an
    MNC goes in the header; runs of envs with different units label each of their rows."""
    units = {mnc_unit(r["env"]) for r in rows if r.get("mnc") is not None}
    if len(units) > 1:
        return "MNC", True
    unit = next(iter(units), "")
    return (f"MNC ({unit})" if unit else "MNC"), False


def _sweep_heading(name: str, trials: list[dict[str, Any]]) -> str:
    """`sweep NAME: 4 trials (2 finished, 1 running); best trial t2 (MNC 0.0300, SR 0.520)`."""
    states: dict[str, int] = {}
    for t in trials:
        states[t["state"]] = states.get(t["state"], 0) + 1
    what = ", ".join(f"{n} {st}" for st, n in sorted(states.items()))
    text = f"sweep {name}: {len(trials)} trial{'s' if len(trials) != 1 else ''} ({what})"
    order = runs.rank_by_selection(trials)
    if order and trials[order[0]]["mnc"] is not None:
        b = trials[order[0]]
        unit = f" ({mnc_unit(b['env'])})" if mnc_unit(b["env"]) else ""
        text += (
            f"; best trial {b['name']} (MNC{unit} {fmt_num(b['mnc'], 4, MNC_SCALE.get(b['env'], 1))}, "
            f"SR {fmt_num(b['success_rate'], 3)})"
        )
    return text


def runs_table(rows: list[dict[str, Any]]) -> str:
    """One aligned table; runs of no sweep first, then each sweep's trials under a heading line
    (sweeps in the order their first trial comes in `rows`, trials in `rows`' order)."""
    alone = [r for r in rows if not r.get("sweep")]
    sweeps: dict[str, list[dict[str, Any]]] = {}
    for r in rows:
        if r.get("sweep"):
            sweeps.setdefault(r["sweep"], []).append(r)
    ordered = alone + [t for trials in sweeps.values() for t in trials]
    header, per_row = mnc_column(ordered)
    headers = [header if h == "MNC" else h for h in RUN_HEADERS]
    lines = format_table(headers, [_run_cells(r, per_row) for r in ordered], RUN_RIGHT).splitlines()
    out = lines[:2]
    body = iter(lines[2:])
    out += [next(body) for _ in alone]
    for name, trials in sweeps.items():
        out.append(_sweep_heading(name, trials))
        out += [next(body) for _ in trials]
    table = "\n".join(out)
    if any(r["env"] in MNC_SCALE for r in rows):
        table += (
            "\n(MNC: the chosen checkpoint's, one evaluation seed; maze MNC in units of 1e-2, as in the "
            "paper's Table 2)"
        )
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
    out.append(
        format_table(
            ("", "NAME", "STATE", "STEPS", "PATH"),
            [
                (f"[{i + 1}]", s["name"], s["state"], f"{s['step']}/{s['total_steps']}", s["path"])
                for i, s in enumerate(summaries)
            ],
            indent="  ",
        )
    )

    out.append("")
    diff = cmp["differing"]
    if diff:
        out.append(f"config keys that differ ({len(diff)})")
        out.append(
            format_table(
                ["KEY"] + [f"[{i + 1}]" for i in range(len(summaries))],
                [[k] + [fmt_value(v) for v in vals] for k, vals in diff.items()],
                indent="  ",
            )
        )
    else:
        out.append("config keys that differ: none (the runs have identical configs)")
    if cmp["filled_from_defaults"]:
        lacking = ", ".join(
            f"{k} ({' '.join(f'[{i + 1}]' for i in idx)})" for k, idx in cmp["filled_from_defaults"].items()
        )
        out.append(f"  (configs lacking a key, made before it existed: {lacking}; compared at its current default)")

    # a group is one experiment over several seeds; name them only when there is something to average
    multi = [j for j, g in enumerate(groups) if len(g["runs"]) > 1]
    group_names = {}
    if multi:
        out.append("")
        out.append("seed groups (runs that differ only in " + ", ".join(runs.SEED_KEYS) + "): mean ± std over runs")
        for n, j in enumerate(multi):
            name = "seeds" if len(groups) == 1 else f"g{n + 1}"
            group_names[j] = name
            what = " ".join(f"{k}={fmt_value(v)}" for k, v in groups[j]["config"].items()) or "all runs"
            members = " ".join(f"[{i + 1}]" for i in groups[j]["runs"])
            out.append(f"  {name}: {what}  ({members})")

    def n_of(cells):
        return next((c["n"] for c in cells if c is not None and "n" in c), None)

    def side_by_side(title, setting, rows, extra=()):
        """One table: a row per setting; per run (then per seed group) its metrics, each header naming
        the unit and the n its ± runs over (n=1: one seed, so no ±)."""
        specs = list(extra) + _metric_specs(setting)
        headers = [setting.upper() if setting else ""]
        cols = [("run", i) for i in range(len(summaries))] + [("group", j) for j in multi]
        for what, i in cols:
            n = n_of([r[1][i] if what == "run" else r[2][i] for r in rows])
            who = f"[{i + 1}]" if what == "run" else group_names[i]
            count = "" if n is None else f", n={n}" + (" runs" if what == "group" else "")
            for m, label in specs:
                unit = mnc_unit(env) if m == "mnc" else ""
                inner = ", ".join(x for x in (unit, count.lstrip(", ") if m == specs[len(extra)][0] else "") if x)
                headers.append(f"{who} {label}" + (f" ({inner})" if inner else ""))
        body = []
        for label, run_cells, group_cells in rows:
            line = [fmt_value(label)]
            for what, i in cols:
                c = run_cells[i] if what == "run" else group_cells[i]
                line += [
                    fmt_cell(c, m, 3, scale if m == "mnc" else 1)
                    if m != "step"
                    else ("-" if c is None or c.get("step") is None else str(c["step"]))
                    for m, _ in specs
                ]
            body.append(line)
        out.append("")
        out.append(title)
        out.append(format_table(headers, body, [False] + [True] * (len(headers) - 1), indent="  "))

    ch = cmp["chosen"]
    side_by_side(
        "chosen checkpoint (its training-time evaluation: in-distribution, prompt task, evaluation seed 0)",
        "",
        [("in-distribution", ch["runs"], ch["groups"])],
        extra=[("step", "STEP")],
    )
    for table in cmp["eval"].values():
        side_by_side(
            f"evaluation: {table['label']} (radt-lab eval)",
            table["setting"],
            [(r["setting"], r["runs"], r["groups"]) for r in table["rows"]],
        )
    if not cmp["eval"]:
        out.append("")
        out.append("no `radt-lab eval` results in these runs (eval/*.json); run `radt-lab eval RUN` for the suites")
    if scale != 1:
        out.append("")
        out.append("(maze MNC in units of 1e-2, as in the paper's Table 2; ± is a population std over the n shown)")
    return "\n".join(out)


# -- radt-lab runs compare SWEEP ---------------------------------------------------------------------


def sweep_text(rank: dict[str, Any], best_yaml: str | None) -> str:
    trials, ranking = rank["trials"], rank["ranking"]
    env = trials[0]["env"] if trials else None
    scale = MNC_SCALE.get(env, 1)
    keys = [k for k in rank["differing"] if k not in runs.SEED_KEYS]
    seeds = any(len(e["runs"]) > 1 for e in ranking)
    out = [
        f"sweep {rank['sweep']}: {len(trials)} trials, ranked by the selection rule (lowest MNC among the "
        "settings within 0.05 of the best SR)"
        + ("; a setting's trials differ only in seed: mean ± std" if seeds else "")
    ]
    headers = ["RANK", "TRIALS" if seeds else "TRIAL", "N", "MNC", "SR"] + keys
    body = []
    for e in ranking:
        names = " ".join(trials[i]["name"] for i in e["runs"])
        cell = {"mnc": e["mnc"], "success_rate": e["success_rate"]}
        if len(e["runs"]) > 1:
            cell.update(mnc_std=e["mnc_std"], success_rate_std=e["success_rate_std"])
        body.append(
            [e["rank"], names, e["n"], fmt_cell(cell, "mnc", 4, scale), fmt_cell(cell, "success_rate", 3)]
            + [fmt_value(e["config"].get(k)) for k in keys]
        )
    out.append(format_table(headers, body, [True, False, True, True, True] + [False] * len(keys), indent="  "))
    if scale != 1:
        out.append("  (maze MNC in units of 1e-2, as in the paper's Table 2)")
    out.append("")
    if best_yaml is None:
        out.append("no trial has chosen a checkpoint yet: no best config")
    else:
        out.append(
            f"best config (from {rank['best']['run']}; run.name cleared, so `radt-lab train FILE` makes a new run):"
        )
        out.append(best_yaml.rstrip())
    return "\n".join(out)


def _compare_sweep(a, name: str) -> None:
    from omegaconf import OmegaConf

    rank = runs.rank_sweep(name, a.root)
    best_yaml = OmegaConf.to_yaml(OmegaConf.create(rank["best"]["config"])) if rank["best"] else None
    if a.out:
        if best_yaml is None:
            raise ValueError(f"--out {a.out}: sweep {rank['sweep']!r} has no trial with a chosen checkpoint yet")
        from radt.io import atomic_write

        atomic_write(a.out, lambda f: f.write(best_yaml), mode="w")
    if a.json:
        _emit(json.dumps(rank, indent=2, default=json_default))
    else:
        _emit(sweep_text(rank, best_yaml) + (f"\nwrote {a.out}" if a.out else ""))


def _is_sweep_name(name: str, root: str) -> bool:
    """A sweep wins over a run prefix: `compare tune` with one trial `tune-t0` means the sweep."""
    try:
        runs.resolve_sweep(name, root)
        return True
    except runs.RunError:
        return False


# -- entry ----------------------------------------------------------------------------------------


def _emit(text: str) -> None:
    """Print, and end quietly when the reader went away (`radt-lab runs | head`)."""
    try:
        print(text, flush=True)
    except BrokenPipeError:
        # point stdout at /dev/null so the interpreter's final flush does not raise again
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())


SUBCOMMANDS = ("compare", "plot", "tag", "note", "export")


def main(a) -> None:
    words = list(a.args or [])
    cmd = words[0] if words and words[0] in SUBCOMMANDS else None
    if cmd in ("tag", "note"):
        if len(words) < 3 or (cmd == "tag" and len(words) != 3):
            raise ValueError(
                f"runs {cmd}: expected `radt-lab runs {cmd} RUN "
                + ("TAG [--remove]`" if cmd == "tag" else "TEXT` (an empty TEXT clears the note)")
                + f", got {' '.join(words[1:]) or 'nothing'}"
            )
        run = runs.resolve_run(words[1], a.root)
        if cmd == "tag":
            tags = runs.tag(run, words[2], remove=a.remove)
            _emit(
                json.dumps({"run": str(run), "tags": tags})
                if a.json
                else f"{run.name}: tags {', '.join(tags) if tags else '(none)'}"
            )
        else:
            text = runs.note(run, " ".join(words[2:]))
            _emit(
                json.dumps({"run": str(run), "note": text})
                if a.json
                else f"{run.name}: note {text!r}"
                if text
                else f"{run.name}: note cleared"
            )
        return
    if cmd == "export":
        mlflow_dir = getattr(a, "mlflow", None)
        if not a.tensorboard and not mlflow_dir:
            raise ValueError("runs export needs --tensorboard DIR (event files) or --mlflow DIR (an MLflow file store)")
        if len(words) < 2:
            raise ValueError("runs export needs at least one RUN")
        paths = [runs.resolve_run(n, a.root) for n in words[1:]]
        out: dict[str, Any] = {}
        lines = []
        if a.tensorboard:
            written = runs.export_tensorboard(paths, a.tensorboard)
            out["files"] = [str(f) for f in written]
            lines += [f"wrote {f}" for f in written] + [f"view them with: tensorboard --logdir {a.tensorboard}"]
        if mlflow_dir:
            ids = runs.export_mlflow(paths, mlflow_dir)
            out["mlflow_runs"] = ids
            lines += [f"exported {p.name} as MLflow run {i}" for p, i in zip(paths, ids)]
            lines.append(f"view them with: MLFLOW_ALLOW_FILE_STORE=true mlflow ui --backend-store-uri {mlflow_dir}")
        _emit(json.dumps(out) if a.json else "\n".join(lines))
        return
    if cmd in ("compare", "plot"):
        names = words[1:]
        if cmd == "compare" and len(names) == 1 and _is_sweep_name(names[0], a.root):
            _compare_sweep(a, names[0])
            return
        paths = [runs.resolve_run(n, a.root) for n in names] if not getattr(a, "parallel", False) else []
        if cmd == "compare":
            cmp = runs.compare(paths)
            _emit(json.dumps(cmp, indent=2, default=json_default) if a.json else compare_text(cmp))
            return
        if not a.out:
            raise ValueError("runs plot needs --out FILE.png")
        if a.parallel:
            if len(names) != 1:
                raise ValueError(f"runs plot --parallel: expected one SWEEP, got {' '.join(names) or 'nothing'}")
            out = runs.plot_parallel(names[0], a.out, a.root)
            _emit(json.dumps({"png": str(out)}) if a.json else f"wrote {out}")
            return
        if not paths:
            raise ValueError("runs plot needs at least one RUN")
        out = runs.plot(paths, a.out, smooth=a.smooth)
        _emit(json.dumps({"png": str(out)}) if a.json else f"wrote {out}")
        return
    if len(words) > 1:
        raise ValueError(
            f"runs: expected at most one ROOT folder, got {' '.join(words)!r} "
            f"(did you mean `radt-lab runs compare {' '.join(words)}`?)"
        )
    root = words[0] if words else a.root
    rows = runs.list_runs(root, env=a.env)
    if a.where:
        rows = runs.where(rows, a.where)
    rows = runs.sort_runs(rows, a.sort, descending=a.reverse)
    if a.json:
        _emit(json.dumps(rows, indent=2, default=json_default))
    elif not rows:
        what = " and ".join(
            x for x in (f"env {a.env}" if a.env else "", f"--where {a.where!r}" if a.where else "") if x
        )
        print(f"no runs under {root}" + (f" for {what}" if what else ""), file=sys.stderr)
    else:
        _emit(runs_table(rows))

"""The paper's Tables 1-2 (RADT zero-shot against baselines retrained per setting) with our numbers
beside the paper's.

    t = build("maze-counts", runs_root="recordings")       # plain JSON data: rows, cells, runs used/skipped
    print(markdown(t)); plot(t, "maze-counts.png")

Where each number comes from:

- The paper's: PAPER_FETCH (Table 1, FetchReachObstacle, rows = box width) and PAPER_MAZE (Table 2,
  MazeObstacle, rows = number of avoid regions, MNC in units of 1e-2 as printed), every cell of the
  four methods, transcribed as printed: (MNC mean, MNC std, SR mean, SR std), std over 3 seeds.
- Ours, RADT: one `radt-lab eval RUN --suite default` result (default radt/checkpoints/<env>/eval.json,
  the shipped model): one model evaluated zero-shot on every setting, so its ± is over evaluation seeds.
- Ours, baselines: the finished run folders under a root whose config.yaml has `algo` (wgcsl | amlag |
  rbsl) and this env. A run's number is its chosen checkpoint's: a `radt-lab baseline eval` result for
  model.pt or the chosen checkpoint (eval/*.json, mean over its evaluation seeds) if there is one, else
  the training-time eval line of the chosen step (evaluation seed 0). The cell is the mean ± std over the
  runs of one (algo, setting), i.e. over training seeds as in the paper, with their number n.

Stds are population stds (ddof 0), as radt.evaluate and radt.runs report them. Run folders are read
through radt.runs.RunDir, which also has the rule for which evaluation stands for a run.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from radt import runs
from radt.runs import RunDir
from radt.io import atomic_write
from radt.baselines import NAMES as BASELINE_NAMES
from radt.envs import entry as env_entry, names as env_names

# -- the paper's numbers ------------------------------------------------------------------------

METHODS = ("radt", "amlag", "rbsl", "wgcsl")  # the paper's column order
METHOD_NAMES = {"radt": "RADT", **BASELINE_NAMES}
# the baselines by the `algo` their configs carry; RbSL counts even where radt/baselines lacks it
BASELINES = METHODS[1:]


@dataclass(frozen=True)
class Kind:
    """One of the paper's tables: its env, the setting its rows vary and how that setting prints (from
    the env's registry entry, `EnvEntry.paper_table`, where the paper's numbers are transcribed)."""

    name: str
    env: str
    key: str  # the reset option / env config field of the setting
    label: str
    mnc_scale: float  # the table prints MNC times this (the paper's maze MNC is in 1e-2)
    paper: dict
    in_dist: float  # the training setting, assumed for RADT when its config cannot be found
    title: str  # "FetchReachObstacle (Table 1)"
    zero_shot: tuple  # the settings the paper marks zero-shot
    trained_field: str  # the relabel config field bounding the training prompts' setting
    digits: int  # a setting printed with this many decimals

    def fmt(self, v) -> str:
        return f"{v:.{self.digits}f}" if self.digits else str(int(v))


def kinds() -> dict[str, Kind]:
    """Every registered env's paper table, by its name on the command line (`radt-lab table NAME`)."""
    out = {}
    for name in env_names():
        e = env_entry(name)
        pt = e.paper_table
        if pt is not None:
            sp = e.spec
            out[pt.kind] = Kind(
                pt.kind,
                name,
                sp.suite_key,
                sp.suite_label,
                sp.mnc_scale,
                pt.results,
                sp.suite_values[0],
                pt.title,
                pt.zero_shot,
                pt.trained_field,
                pt.digits,
            )
    return out


@dataclass(frozen=True)
class Protocol:
    """What a baseline run must have done to count in a table, stated in the table's header: trained
    `steps` updates (the shipped presets' length; Cao trains 200,000), its number over at least
    `episodes` evaluation episodes per seed, and a cell over `seeds` training seeds as the paper's (a cell
    over fewer runs is shown with its n, not hidden). A run that falls short is listed as skipped, with why."""

    steps: int
    episodes: int
    seeds: int

    def text(self) -> str:
        return (
            f"a baseline run counts when it trained >= {self.steps:,} updates and its number is over >= "
            f"{self.episodes} evaluation episodes; the paper's cells are over {self.seeds} training seeds, ours "
            "give their n"
        )


def _default_protocol() -> Protocol:
    from radt.baselines.common import TrainSection

    # the baselines' own defaults (radt/baselines/common.py), so the table and the presets never disagree;
    # 3 training seeds is the paper's (Tables 1-2: "std over 3 seeds")
    return Protocol(steps=TrainSection.steps, episodes=TrainSection.eval_episodes, seeds=3)


PROTOCOL = _default_protocol()

# 0.18 and 0.18000001 (a width through float32 or YAML) are one row
SETTING_TOL = 1e-6


def kind_of(name: str) -> Kind:
    known = kinds()
    if name not in known:
        raise ValueError(f"table {name!r}: expected one of {', '.join(known)}")
    return known[name]


def same_setting(a, b) -> bool:
    return math.isclose(float(a), float(b), rel_tol=0.0, abs_tol=SETTING_TOL)


# -- ours: RADT, one evaluation of one model over every setting -----------------------------------

DEFAULT_RADT = Path(__file__).resolve().parent / "checkpoints"


def _read_result(path: Path) -> dict[str, Any]:
    res = runs.read_json(path)
    if not isinstance(res, dict):
        raise ValueError(
            f"--radt {path}: not a JSON evaluation result (expected the file `radt-lab eval ... "
            "--suite default` writes)"
        )
    return res


def _config(run: Path) -> dict[str, Any] | None:
    try:
        return RunDir(run).read_config()
    except Exception:  # no or unreadable config.yaml: the caller says what that means for it
        return None


def _run_default_eval(run: Path) -> Path:
    """A RADT run's `--suite default` task result, the one that stands for the run (RunDir.evaluations:
    its chosen model's, else its latest checkpoint's)."""
    cfg = _config(run)
    if cfg and cfg.get("algo"):
        raise ValueError(f"--radt {run}: a {cfg['algo']} baseline run; --radt takes a RADT run or its evaluation JSON")
    res = RunDir(run).evaluations().get(("default", "task"))
    if res is None:
        raise FileNotFoundError(
            f"--radt {run}: no default-suite evaluation in {RunDir(run).eval_dir}; run "
            f"`radt-lab eval {run} --suite default` first"
        )
    return Path(res["file"])


def _training_config(path: Path, res: dict) -> tuple[dict | None, str]:
    """The config RADT was trained with, and where it was found: the run folder the result sits in or
    names, else the checkpoint file beside it (the shipped layout: eval.json next to model.pt)."""
    candidates = []
    if path.parent.name == RunDir.EVAL:
        candidates.append(path.parent.parent)
    ckpt = Path(str(res.get("checkpoint", "")))
    if res.get("checkpoint") and ckpt.exists():
        candidates.append(ckpt.parent.parent if ckpt.parent.name == RunDir.CHECKPOINTS else ckpt.parent)
    for run in candidates:
        cfg = _config(run)
        if cfg is not None:
            return cfg, str(RunDir(run).config)
    for f in ([ckpt] if res.get("checkpoint") and ckpt.is_file() else []) + [path.parent / RunDir.MODEL]:
        if f.is_file():
            try:  # the shipped models keep their config inside the checkpoint
                from radt.policy import read_checkpoint

                return read_checkpoint(f)["config"], str(f)
            except Exception:
                continue
    return None, ""


def radt_cells(kind: Kind, radt: str | Path | None = None, runs_root: str | Path = "recordings") -> dict[str, Any]:
    """RADT's result: {"source", "checkpoint", "step", "seeds", "trained_max", "trained_from", "cells":
    [(setting, cell)], "note"}. `radt`: an eval JSON, a RADT run folder, or a run name under runs_root;
    None: the shipped radt/checkpoints/<env>/eval.json (missing: no cells, and a note saying so)."""
    if radt is None:
        path = DEFAULT_RADT / kind.env / "eval.json"
        if not path.exists():
            return {"source": str(path), "cells": [], "note": f"no {path}: RADT's columns are empty"}
    else:
        p = Path(radt)
        if p.suffix == ".json":
            if not p.is_file():
                raise FileNotFoundError(
                    f"--radt {p}: no such evaluation JSON (expected the file `radt-lab eval RUN "
                    "--suite default` writes, e.g. RUN/eval/default-model.json)"
                )
            path = p
        else:
            path = _run_default_eval(p if p.is_dir() else runs.resolve_run(p, runs_root))
    res = _read_result(path)
    if res.get("algo"):
        raise ValueError(f"--radt {path}: a {res['algo']} baseline's evaluation; --radt takes a RADT evaluation")
    if res.get("env") != kind.env or not isinstance(res.get("settings"), list):
        raise ValueError(
            f"--radt {path}: an evaluation of env {res.get('env')!r}; `table {kind.name}` needs a "
            f"{kind.env} evaluation with a `settings` list (radt-lab eval ... --suite default)"
        )
    cfg, cfg_from = _training_config(path, res)
    # zero-shot: a setting past what the relabelled training prompts held (fetch: the widest box,
    # maze: the most regions in one prompt)
    trained = (cfg or {}).get("relabel", {}).get(kind.trained_field)
    note = ""
    if trained is None:
        trained, note = (
            kind.in_dist,
            (
                f"RADT's training config was not found; assumed it was trained on "
                f"{kind.key} {kind.fmt(kind.in_dist)} only"
            ),
        )
    cells = []
    for s in res["settings"]:
        if kind.key not in s.get("setting", {}):
            continue
        v = s["setting"][kind.key]
        cells.append(
            (
                v,
                {
                    "mnc": kind.mnc_scale * s["mnc"],
                    "mnc_std": kind.mnc_scale * s.get("mnc_std", 0.0),
                    "success_rate": s["success_rate"],
                    "success_rate_std": s.get("success_rate_std", 0.0),
                    "n": 1,
                    "runs": [str(path)],
                    "zero_shot": float(v) > float(trained) + SETTING_TOL,
                },
            )
        )
    return {
        "source": str(path),
        "checkpoint": res.get("checkpoint"),
        "step": res.get("step"),
        "suite": res.get("suite"),
        "seeds": res.get("seeds"),
        "episodes": res.get("episodes"),
        "trained_field": f"relabel.{kind.trained_field}",
        "trained_max": trained,
        "trained_from": cfg_from,
        "cells": cells,
        "note": note,
    }


# -- ours: the baselines, one finished run per (algo, setting, training seed) ----------------------


def _chosen_eval(rd: RunDir, setting, kind: Kind, min_episodes: int = 0) -> tuple[dict, Path] | None:
    """The run's setting in the evaluation that stands for the run (RunDir.evaluations), where that is its
    chosen model's task result over at least `min_episodes` episodes."""
    for res in rd.evaluations().values():
        if not res["chosen"] or res.get("prompt", "task") not in ("task", None):
            continue  # another checkpoint's evaluation, or a prompt ablation
        if not isinstance(res.get("episodes"), int) or res["episodes"] < min_episodes:
            continue  # a quick look, not the table's protocol
        for s in res.get("settings") or []:
            v = (s.get("setting") or {}).get(kind.key)
            if v is not None and same_setting(v, setting):
                return s | {"seeds": res.get("seeds") or [0], "episodes": res["episodes"]}, Path(res["file"])
    return None


def _eval_line(rd: RunDir, step) -> dict | None:
    return next((rec for rec in rd.read_metrics("eval") if rec.get("step") == step), None)


def run_result(run: Path, kind: Kind, protocol: Protocol = PROTOCOL) -> tuple[str, dict[str, Any]]:
    """("used", result) | ("skipped", {"reason"}) for a baseline run of this env | ("other", {"reason"})
    for a folder that is not one (a RADT run, another env's). A run short of the protocol is skipped."""
    run = Path(run)
    rd = RunDir(run)
    cfg = _config(run)
    base = {"run": run.name, "path": str(run)}
    if cfg is None:
        return "other", base | {"reason": "no readable config.yaml"}
    algo = cfg.get("algo")
    if not algo:
        return "other", base | {"reason": "RADT run: config.yaml has no algo"}
    env = (cfg.get("env") or {}).get("name")
    if env != kind.env:
        return "other", base | {"reason": f"{env} run"}
    setting = cfg["env"].get(kind.key)
    base |= {"algo": algo, "setting": setting, "train_seed": (cfg.get("train") or {}).get("seed")}
    if algo not in BASELINES:
        return "skipped", base | {"reason": f"algo {algo!r} is not one of {', '.join(BASELINES)}"}
    if setting is None:
        return "skipped", base | {"reason": f"config.yaml has no env.{kind.key}"}
    if (cfg.get("amlag") or {}).get("bc_weight"):  # our diagnostic variant, not the paper's AM-Lag
        return "skipped", base | {
            "reason": "amlag.bc_weight > 0: our behaviour-cloning variant, not the paper's AM-Lag"
        }
    if cfg["env"].get("impassable"):  # Cao's solid obstacles: another task than the paper's tables hold
        return "skipped", base | {"reason": "env.impassable: Cao's solid-obstacle setting, not Tables 1-2's"}
    state = runs.state_of(run)
    if state != "finished":
        return "skipped", base | {"reason": f"not finished (state: {state})"}
    trained = rd.read_status().get("step")
    if not isinstance(trained, int) or trained < protocol.steps:
        return "skipped", base | {
            "reason": f"trained {trained if trained is not None else 'an unknown number of'} "
            f"updates; the table's protocol is >= {protocol.steps:,}"
        }
    chosen = rd.read_chosen()
    if not chosen or "step" not in chosen:
        return "skipped", base | {"reason": "finished without a chosen checkpoint (no chosen.json)"}

    def short(episodes, where):
        return "skipped", base | {
            "reason": (
                f"its number is over {episodes if episodes is not None else 'an unknown number of'} evaluation episodes "
                f"({where}); the table's protocol is >= {protocol.episodes}"
            )
        }

    found = _chosen_eval(rd, setting, kind, protocol.episodes)
    if found is not None:
        s, f = found
        return "used", base | {
            "step": chosen["step"],
            "mnc": s["mnc"],
            "success_rate": s["success_rate"],
            "seeds": list(s["seeds"]),
            "episodes": s["episodes"],
            "source": str(f.relative_to(run)),
        }
    line, source = _eval_line(rd, chosen["step"]), f"metrics.jsonl eval line, step {chosen['step']}"
    if line is None and "mnc" in chosen and "success_rate" in chosen:
        # chosen.json is a copy of that line (the selection rule returns it): a trimmed metrics.jsonl loses nothing
        line, source = chosen, f"chosen.json, step {chosen['step']}"
    if line is None:
        return "skipped", base | {
            "reason": f"no evaluation of its chosen step {chosen['step']} (no eval/*.json, "
            "no eval line in metrics.jsonl)"
        }
    episodes = line.get("episodes", (cfg.get("train") or {}).get("eval_episodes"))
    if not isinstance(episodes, int) or episodes < protocol.episodes:
        return short(episodes, source)
    return "used", base | {
        "step": chosen["step"],
        "mnc": line["mnc"],
        "success_rate": line["success_rate"],
        "seeds": [0],
        "episodes": episodes,
        "source": source,
    }


def baseline_runs(
    kind: Kind, runs_root: str | Path = "recordings", protocol: Protocol = PROTOCOL
) -> dict[str, list[dict]]:
    """{"used", "skipped", "other"}: every run folder under runs_root, sorted by what run_result says."""
    root = Path(runs_root)
    out: dict[str, list[dict]] = {"used": [], "skipped": [], "other": []}
    if not root.is_dir():
        return out
    for run, _ in runs.listing.run_folders(root):
        what, rec = run_result(run, kind, protocol)
        out[what].append(rec)
    return out


def baseline_cells(used: list[dict], kind: Kind) -> dict[str, list[tuple[Any, dict]]]:
    """{algo: [(setting, cell)]}: mean ± std over the runs (training seeds) of one (algo, setting)."""
    groups: dict[str, list[tuple[Any, list[dict]]]] = {}
    for r in used:
        rows = groups.setdefault(r["algo"], [])
        for v, members in rows:
            if same_setting(v, r["setting"]):
                members.append(r)
                break
        else:
            rows.append((r["setting"], [r]))
    cells: dict[str, list[tuple[Any, dict]]] = {}
    for algo, rows in groups.items():
        for v, members in rows:
            mnc, mnc_std = runs.mean_std([kind.mnc_scale * m["mnc"] for m in members])
            sr, sr_std = runs.mean_std([m["success_rate"] for m in members])
            seeds = [m.get("train_seed") for m in members]
            cells.setdefault(algo, []).append(
                (
                    v,
                    {
                        "mnc": mnc,
                        "mnc_std": mnc_std,
                        "success_rate": sr,
                        "success_rate_std": sr_std,
                        "n": len(members),
                        "runs": [m["run"] for m in members],
                        # two runs of one training seed are one seed twice, not two seeds
                        "repeated_seeds": sorted({s for s in seeds if s is not None and seeds.count(s) > 1}),
                    },
                )
            )
    return cells


# -- the table ------------------------------------------------------------------------------------


def build(
    name: str, runs_root: str | Path = "recordings", radt: str | Path | None = None, protocol: Protocol = PROTOCOL
) -> dict[str, Any]:
    """The table as plain JSON data. MNC values are in the table's unit (`mnc_scale` times the
    per-step cost: 100 for the maze, as the paper prints it); settings as the paper writes them.
    Baseline runs count only when they meet `protocol` (the others are in runs.skipped, with why)."""
    kind = kind_of(name)
    ours_radt = radt_cells(kind, radt, runs_root)
    found = baseline_runs(kind, runs_root, protocol)
    ours = {"radt": ours_radt["cells"], **baseline_cells(found["used"], kind)}

    # rows: the paper's settings, then any a baseline was trained for. RADT's other evaluated settings
    # (the maze suite goes to 20 regions) are listed in the JSON and the notes, not as rows.
    settings = sorted(kind.paper["radt"])
    for algo in BASELINES:
        for v, _ in ours.get(algo, []):
            if not any(same_setting(v, s) for s in settings):
                settings.append(v)
    settings.sort()

    def pick(pairs, v):
        return next((c for s, c in pairs if same_setting(s, v)), None)

    rows = []
    for v in settings:
        cells = {}
        for m in METHODS:
            p = pick(kind.paper[m].items(), v)
            cells[m] = {
                "ours": pick(ours.get(m, []), v),
                "paper": None if p is None else dict(zip(("mnc", "mnc_std", "success_rate", "success_rate_std"), p)),
            }
        r_ours = cells["radt"]["ours"]
        rows.append(
            {
                "setting": v,
                "cells": cells,
                "zero_shot": {
                    "ours": bool(r_ours and r_ours["zero_shot"]),
                    "paper": any(same_setting(v, z) for z in kind.zero_shot),
                },
            }
        )
    extra = [v for v, _ in ours_radt["cells"] if not any(same_setting(v, s) for s in settings)]
    return {
        "kind": kind.name,
        "env": kind.env,
        "setting": kind.key,
        "label": kind.label,
        "mnc_scale": kind.mnc_scale,
        "methods": list(METHODS),
        "rows": rows,
        "radt": {k: v for k, v in ours_radt.items() if k != "cells"} | {"other_settings": extra},
        "runs": found,
        "runs_root": str(runs_root),
        "protocol": dataclasses.asdict(protocol),
    }


def _shown(path) -> str:
    """A path as the table prints it: relative to the working directory where it lies below it."""
    p = Path(path)
    try:
        return str(p.resolve().relative_to(Path.cwd().resolve()))
    except (ValueError, OSError):
        return str(p)


def _pm(cell: dict | None, one_run: bool = False) -> tuple[str, str]:
    if cell is None:
        return "-", "-"
    if one_run:  # one training run: no spread over runs to show (a "± 0.000" would claim one)
        return f"{cell['mnc']:.3f}", f"{cell['success_rate']:.3f}"
    return f"{cell['mnc']:.3f} ± {cell['mnc_std']:.3f}", f"{cell['success_rate']:.3f} ± {cell['success_rate_std']:.3f}"


def _paper_pm(cell: dict | None) -> tuple[str, str]:
    # the paper's numbers as transcribed (str of the float is the literal: 0.0148 stays 0.0148)
    if cell is None:
        return "-", "-"
    return f"{cell['mnc']} ± {cell['mnc_std']}", f"{cell['success_rate']} ± {cell['success_rate_std']}"


def _row_label(kind: Kind, row: dict) -> str:
    z = row["zero_shot"]
    mark = (
        " (zero-shot)"
        if z["ours"] and z["paper"]
        else " (zero-shot: ours)"
        if z["ours"]
        else " (zero-shot: paper)"
        if z["paper"]
        else ""
    )
    return kind.fmt(row["setting"]) + mark


def markdown(table: dict[str, Any]) -> str:
    """The table laid out as the paper's (rows = settings; per method ours MNC, ours SR, paper MNC,
    paper SR), then where every number came from and which runs were left out."""
    kind = kind_of(table["kind"])
    unit = " (1e-2)" if kind.mnc_scale == 100 else ""
    title = kind.title
    head = [kind.label]
    for m in METHODS:
        n = METHOD_NAMES[m]
        head += [f"{n} ours MNC{unit}", f"{n} ours SR", f"{n} paper MNC{unit}", f"{n} paper SR"]
    protocol = Protocol(**table["protocol"])
    lines = [
        f"## {title}",
        "",
        f'Protocol: {protocol.text()}; runs short of it are listed under "Skipped".',
        "",
        "| " + " | ".join(head) + " |",
        "|" + "---|" * len(head),
    ]
    for row in table["rows"]:
        cells = [_row_label(kind, row)]
        for m in METHODS:
            c = row["cells"][m]
            om, osr = _pm(c["ours"], one_run=m != "radt" and c["ours"] is not None and c["ours"]["n"] == 1)
            if c["ours"] is not None and m != "radt":
                n = c["ours"]["n"]
                om += f" (n={n})" if n >= protocol.seeds else f" (n={n} of {protocol.seeds})"
            cells += [om, osr, *_paper_pm(c["paper"])]
        lines.append("| " + " | ".join(cells) + " |")

    r = table["radt"]
    lines += [
        "",
        "(zero-shot): RADT is evaluated on a setting it was not trained for, ours and the paper's alike "
        '(the paper\'s blue cells); "(zero-shot: ours)" / "(zero-shot: paper)" where only one of the two was. '
        'The baselines are trained on each setting. "-": not measured.',
        "RADT ours: one model, ± over evaluation seeds; baselines ours: ± over training runs (n), each run "
        "its chosen checkpoint's evaluation (n=1: one run, no ±); paper: ± over 3 seeds. Stds are population stds.",
    ]
    lines += ["", "### Runs behind each cell", ""]
    if r.get("step") is not None or r.get("seeds") is not None:
        trained = f"trained with {r['trained_field']} = {r['trained_max']}"
        trained += f" ({_shown(r['trained_from'])})" if r.get("trained_from") else ""
        lines.append(
            f"- RADT: {_shown(r['source'])} (checkpoint {r.get('checkpoint')}, step {r.get('step')}, suite "
            f"{r.get('suite')}, {r.get('episodes')} episodes x seeds {r.get('seeds')}; {trained})"
        )
    else:
        lines.append(f"- RADT: nothing measured ({_shown(r['source'])})")
    if r.get("note"):
        lines.append(f"  - note: {r['note']}")
    if r.get("other_settings"):
        lines.append(
            f"  - also evaluated at {kind.key} "
            + ", ".join(kind.fmt(v) for v in r["other_settings"])
            + " (not rows of the paper's table; see the evaluation JSON)"
        )
    by_run = {u["run"]: u for u in table["runs"]["used"]}
    any_cell = False
    for row in table["rows"]:
        for m in BASELINES:
            c = row["cells"][m]["ours"]
            if c is None:
                continue
            any_cell = True
            parts = []
            for name in c["runs"]:
                u = by_run[name]
                parts.append(
                    f"{name} (train seed {u.get('train_seed')}, step {u['step']}, {u['source']}, "
                    f"{u.get('episodes')} episodes x eval seeds {' '.join(map(str, u['seeds']))}: "
                    f"MNC{unit} {kind.mnc_scale * u['mnc']:.4f}, SR {u['success_rate']:.3f})"
                )
            warn = (
                f"; training seed(s) {', '.join(map(str, c['repeated_seeds']))} repeated" if c["repeated_seeds"] else ""
            )
            lines.append(
                f"- {METHOD_NAMES[m]}, {kind.key} {kind.fmt(row['setting'])} (n={c['n']}{warn}): " + "; ".join(parts)
            )
    if not any_cell:
        where = _shown(table["runs_root"]) + ("" if Path(table["runs_root"]).is_dir() else " (no such folder)")
        lines.append(f"- baselines: no finished {kind.env} baseline run under {where}")
    skipped, other = table["runs"]["skipped"], table["runs"]["other"]
    if skipped:
        lines += ["", "### Skipped baseline runs", ""]
        lines += [f"- {s['run']} ({s.get('algo')}, {kind.key} {s.get('setting')}): {s['reason']}" for s in skipped]
    if other:
        lines += [
            "",
            f"Not {kind.env} baseline runs, so not counted: " + ", ".join(f"{o['run']} ({o['reason']})" for o in other),
        ]
    return "\n".join(lines) + "\n"


def plot(table: dict[str, Any], path: str | Path) -> Path:
    """MNC and SR against the setting, a line per method: ours solid with ± error bars, the paper's dashed."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    kind = kind_of(table["kind"])
    unit = " (1e-2)" if kind.mnc_scale == 100 else ""
    colours = dict(zip(METHODS, ("tab:blue", "tab:orange", "tab:green", "tab:red")))
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    for ax, metric, label in ((axes[0], "mnc", f"MNC{unit}"), (axes[1], "success_rate", "SR")):
        for m in METHODS:
            for source, style in (("ours", "-"), ("paper", "--")):
                pts = [(row["setting"], row["cells"][m][source]) for row in table["rows"] if row["cells"][m][source]]
                if not pts:
                    continue
                x = [float(v) for v, _ in pts]
                y = [c[metric] for _, c in pts]
                e = [c[metric + "_std"] for _, c in pts]
                lab = f"{METHOD_NAMES[m]} {source}"
                if source == "ours":
                    ax.errorbar(x, y, yerr=e, fmt="o" + style, color=colours[m], capsize=3, label=lab)
                else:
                    ax.plot(x, y, style, marker="x", color=colours[m], alpha=0.7, label=lab)
        ax.set_xlabel(kind.label)
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[1].legend(fontsize=7, ncol=2)
    fig.suptitle(f"{kind.title.split(' (')[0]}: ours (solid, ± std) vs the paper (dashed)")
    fig.tight_layout()
    path = atomic_write(path, lambda f: fig.savefig(f, format="png", dpi=110))  # as the project's other plots
    plt.close(fig)
    return path

"""Experiment tracking over our own run directories: list, compare and plot runs (no tracking service).

    rows = list_runs("recordings", env="maze")          # one RunSummary dict per run directory
    rows = sort_runs(rows, "mnc")                        # any column; missing values sort last
    cmp = compare(["recordings/a", "recordings/b"])     # differing config keys, eval tables side by side
    c = curves("recordings/a")                           # {"train": {step, loss, ...}, "eval": {step, mnc, ...}}
    plot(["recordings/a", "recordings/b"], "docs/runs-compare.png")

Everything here is read from the files a run writes (radt/runs.py describes the layout): run.json,
status.json, config.yaml, metrics.jsonl, chosen.json, checkpoints/, eval/*.json. Nothing is printed;
lab/runs_cli.py formats these dicts for the terminal and the lab's Runs panel reads them as they are.
Every value is plain JSON data (paths as strings, arrays only in `curves`).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from radt import runs
from radt.config import ENV_NAMES, flatten

# Keys that a seed sweep changes and nothing else: runs that differ only in these are repeats of
# one experiment, so their evaluations are summarised as mean +- std over seeds.
SEED_KEYS = ("train.seed", "relabel.seed", "run.name")

# The columns of a RunSummary, in table order; `sort_runs` accepts these and the aliases below.
COLUMNS = ("name", "env", "preset", "seed", "step", "total_steps", "state", "wall_time", "chosen_step",
           "mnc", "success_rate", "created", "path")
SORT_ALIASES = {"steps": "step", "wall": "wall_time", "chosen": "chosen_step", "sr": "success_rate",
                "success": "success_rate"}

TRAIN_KEYS = ("loss", "action_loss", "avoid_loss", "lr", "grad_norm", "steps_per_s", "tokens_per_s", "wall_time")
# the prompt ablations each checkpoint evaluation runs (train.eval_ablations): the gate
ABLATION_KEYS = ("mnc_z0", "mnc_no_avoid", "success_rate_z0", "success_rate_no_avoid")
EVAL_KEYS = ("mnc", "success_rate", "eval_seconds") + ABLATION_KEYS
RECORDING_SUFFIXES = (".rrd", ".mcap")


class RunError(ValueError):
    """A path or name that is not a run directory, or runs that cannot be compared."""


# -- one run ------------------------------------------------------------------------------------

def is_run(path: str | Path) -> bool:
    """A run directory is one that `radt.runs.create` made: it has run.json (or at least config.yaml)."""
    p = Path(path)
    return p.is_dir() and ((p / "run.json").exists() or (p / "config.yaml").exists())


def resolve_run(run: str | Path, root: str | Path = "recordings") -> Path:
    """A run directory given as a path, a name under `root`, or a unique prefix of such a name."""
    p = Path(run)
    if is_run(p):
        return p
    r = Path(root)
    if Path(str(run)).name == str(run) and str(run) not in (".", "..") and is_run(r / str(run)):  # a bare name only
        return r / str(run)
    matches = sorted(c for c in r.glob(f"{run}*") if is_run(c)) if r.is_dir() and "/" not in str(run) else []
    if len(matches) == 1:
        return matches[0]
    if len(matches) > 1:
        names = ", ".join(m.name for m in matches[:6]) + (" ..." if len(matches) > 6 else "")
        raise RunError(f"run {str(run)!r} is ambiguous under {r}: {names}; give more of the name")
    raise RunError(f"run {str(run)!r}: not a run directory (no run.json/config.yaml) and no run of that "
                   f"name under {r}; list them with `radt-lab runs {r}`")


def load_config(run: str | Path) -> dict[str, Any]:
    """The run's resolved config (config.yaml) as nested plain data."""
    from omegaconf import OmegaConf

    path = Path(run) / "config.yaml"
    if not path.exists():
        raise RunError(f"{run}: no config.yaml, so its settings are unknown")
    return OmegaConf.to_container(OmegaConf.load(path))


def _last_record(path: Path, kind: str, tail_bytes: int = 65536) -> dict[str, Any] | None:
    """The last metrics line of `kind`, read from the file's end so a long run costs no full read
    (the Runs panel polls this while runs train)."""
    if not path.exists():
        return None
    with open(path, "rb") as f:
        f.seek(0, 2)
        size = f.tell()
        f.seek(max(0, size - tail_bytes))
        lines = f.read().decode("utf-8", "replace").splitlines()
    for line in reversed(lines):
        try:
            rec = json.loads(line)
        except json.JSONDecodeError:
            continue  # a line cut by a crash, or the first, partial line of the tail
        if isinstance(rec, dict) and rec.get("kind") == kind:
            return rec
    return None


def summary(run: str | Path) -> dict[str, Any]:
    """One row of the runs table (a RunSummary): who the run is, how far it got, what it chose."""
    run = Path(run)
    info = runs.read_json(run / "run.json") or {}
    status = runs.read_json(run / "status.json") or {}
    cfg: dict[str, Any] = {}
    if not info:  # run.json lost or cut: the config still names the experiment
        try:
            cfg = load_config(run)
        except Exception:
            cfg = {}
    chosen = runs.read_json(run / "chosen.json") or status.get("chosen") or None
    metrics = run / "metrics.jsonl"
    last_train = _last_record(metrics, "train")
    step = status.get("step")
    if step is None and last_train is not None:
        step = last_train.get("step")
    total = status.get("total_steps")
    if total is None:
        total = _config_value(run, cfg, "train", "steps")
    # a finished run stores its wall time; a running or crashed one has it in its last train line
    wall = status.get("wall_time")
    if wall is None and last_train is not None:
        wall = last_train.get("wall_time")
    return {
        "name": info.get("name", run.name),
        "env": info.get("env") or cfg.get("env", {}).get("name"),
        "preset": info.get("preset", cfg.get("run", {}).get("preset", "")),
        "seed": info.get("seed", cfg.get("train", {}).get("seed")),
        "step": step,
        "total_steps": total,
        "state": runs.state_of(run),
        "wall_time": wall,
        "chosen_step": chosen.get("step") if chosen else None,
        "chosen_checkpoint": chosen.get("checkpoint") if chosen else None,
        "mnc": chosen.get("mnc") if chosen else None,
        "success_rate": chosen.get("success_rate") if chosen else None,
        "created": info.get("created"),
        "error": status.get("error"),
        "path": str(run),
    }


def _config_value(run: Path, cfg: dict, section: str, key: str):
    if not cfg:
        try:
            cfg = load_config(run)
        except Exception:
            return None
    return cfg.get(section, {}).get(key)


def checkpoints(run: str | Path) -> list[dict[str, Any]]:
    """Every checkpoint file of a run with its training-time evaluation (None where the run died
    between writing the file and evaluating it), oldest first; `chosen` marks the selected one."""
    run = Path(run)
    evals = {e["step"]: e for e in runs.iter_metrics(run / "metrics.jsonl") if e.get("kind") == "eval"}
    chosen = runs.read_json(run / "chosen.json") or {}
    out = []
    for f in sorted((run / "checkpoints").glob("step-*.pt")):
        try:
            step = int(f.stem.split("-", 1)[1])
        except ValueError:
            continue
        ev = evals.get(step, {})
        out.append({"step": step, "path": str(f), "mnc": ev.get("mnc"), "success_rate": ev.get("success_rate"),
                    "chosen": chosen.get("step") == step})
    return out


def recordings(run: str | Path) -> list[str]:
    """The run's .rrd/.mcap files (training and `radt-lab eval --record`), for replay."""
    run = Path(run)
    return sorted(str(p) for p in run.rglob("*") if p.suffix in RECORDING_SUFFIXES and _own_file(p, run))


def _own_file(p: Path, root: Path) -> bool:
    """A regular file (no symlink) that lies inside `root` once resolved: what the lab may open for a
    web client, whatever links someone left in a run folder."""
    return p.is_file() and not p.is_symlink() and p.resolve().is_relative_to(root.resolve())


# -- many runs ----------------------------------------------------------------------------------

def list_runs(root: str | Path = "recordings", env: str | None = None) -> list[dict[str, Any]]:
    """A RunSummary for every run directory directly under `root`, oldest first; `env` filters."""
    root = Path(root)
    if env is not None and env not in ENV_NAMES:
        raise RunError(f"--env {env!r}: unknown environment; expected one of {', '.join(ENV_NAMES)}")
    if not root.is_dir():
        raise FileNotFoundError(f"{root}: no such runs root; train a run first (radt-lab train CONFIG) "
                                f"or name the folder that holds run directories")
    # a symlink to a folder elsewhere is not a run of this root (the lab lists these for web clients)
    rows = [summary(p) for p in sorted(root.iterdir()) if not p.is_symlink() and is_run(p)]
    if env is not None:
        rows = [r for r in rows if r["env"] == env]
    return sort_runs(rows, "created")


def sort_runs(rows: list[dict[str, Any]], key: str, descending: bool = False) -> list[dict[str, Any]]:
    """Sort by any column (a RunSummary key or an alias such as `sr`, `wall`); runs without a value
    for it go last whichever the direction, so a crashed run never tops a ranking by metric."""
    field = SORT_ALIASES.get(key, key)
    if field not in COLUMNS:
        raise RunError(f"--sort {key!r}: unknown column; expected one of {', '.join(COLUMNS)} "
                       f"(or {', '.join(SORT_ALIASES)})")
    have = [r for r in rows if r.get(field) is not None]
    missing = [r for r in rows if r.get(field) is None]
    # mixed types (a seed of 0 and a name) cannot occur within one column of our own files
    have.sort(key=lambda r: (r[field], r.get("name") or ""), reverse=descending)
    return have + missing


# -- comparing runs -----------------------------------------------------------------------------

def config_defaults() -> dict[str, Any]:
    """The current schema's defaults, flattened (radt.config's dataclasses)."""
    from radt.config import Config, to_dict

    return flatten(to_dict(Config()))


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


def _eval_files(run: Path) -> dict[str, dict[str, Any]]:
    """{suite: result} of `radt-lab eval` results in run/eval: per suite, the result for the chosen
    model (model.pt) if there is one, else the latest checkpoint evaluated."""
    best: dict[str, tuple[tuple, dict]] = {}
    for f in sorted((run / "eval").glob("*.json")):
        res = runs.read_json(f)
        if not isinstance(res, dict) or "suite" not in res:
            continue
        res["file"] = str(f)
        rank = (Path(str(res.get("checkpoint", ""))).stem == "model", res.get("step") or -1)
        if res["suite"] not in best or rank > best[res["suite"]][0]:
            best[res["suite"]] = (rank, res)
    return {s: r for s, (_, r) in best.items()}


def eval_rows(result: dict[str, Any]) -> tuple[str, list[tuple[Any, dict[str, float]]]]:
    """One evaluation result -> (setting name, [(setting value, {metric: value})]): per box width
    (fetch), per avoid-region count (maze), per scenario (cardio's visitation protocol)."""
    if "scenarios" in result:
        rows = []
        for s in result["scenarios"]:
            if "avoid" not in s:
                continue  # "start is the goal": nothing was evaluated
            rows.append((f"{s['goal']}<-{s['start']}", {
                "visited_no_avoid": s["no_avoid"]["percent_visited"],
                "visited_avoid": s["avoid"]["percent_visited"],
                "success_rate": s["avoid"]["success_rate"]}))
        return "scenario", rows
    key = {"fetch": "box_width", "maze": "n_avoid"}.get(result.get("env"), "setting")
    rows = []
    for s in result.get("settings", []):
        label = s["setting"][key] if key in s["setting"] else json.dumps(s["setting"], sort_keys=True)
        rows.append((label, {m: s[m] for m in ("mnc", "mnc_std", "success_rate", "success_rate_std") if m in s}))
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
        if m.endswith("_std"):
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
    "eval": {suite: {"setting": name, "rows": [{"setting", "runs": [cell|None], "groups": [cell|None]}]}}}.
    A cell is {metric: value}; a group cell has "n" and "<metric>_std" over the group's runs.
    """
    if len(run_paths) < 2:
        raise RunError(f"compare needs at least two runs, got {len(run_paths)}")
    paths = [Path(p) for p in run_paths]
    for p in paths:
        if not is_run(p):
            raise RunError(f"{p}: not a run directory (no run.json/config.yaml)")
    configs = [load_config(p) for p in paths]
    envs = {c.get("env", {}).get("name") for c in configs}
    if len(envs) > 1:
        raise RunError(f"compare: runs of different environments ({', '.join(sorted(map(str, envs)))}) "
                       f"have no common evaluation table; compare runs of one env")
    differing, filled = differing_keys(configs)
    groups = seed_groups(differing, len(paths))
    summaries = [summary(p) for p in paths]

    def grouped(cells):
        return [_aggregate(cells, g["runs"]) if len(g["runs"]) > 1 else None for g in groups]

    chosen_cells = [{"step": s["chosen_step"], "mnc": s["mnc"], "success_rate": s["success_rate"]}
                    if s["chosen_step"] is not None else None for s in summaries]
    chosen_for_mean = [{k: v for k, v in c.items() if k != "step"} if c else None for c in chosen_cells]

    per_run = [_eval_files(p) for p in paths]
    tables: dict[str, Any] = {}
    for suite in sorted(set().union(*per_run)):
        setting_name, order, cells = None, [], {}
        for i, res in enumerate(per_run):
            if suite not in res:
                continue
            name, rows = eval_rows(res[suite])
            setting_name = setting_name or name
            for label, cell in rows:
                if label not in cells:
                    order.append(label)
                    cells[label] = [None] * len(paths)
                cells[label][i] = cell
        tables[suite] = {
            "setting": setting_name,
            "files": [res.get(suite, {}).get("file") for res in per_run],
            "rows": [{"setting": label, "runs": cells[label], "groups": grouped(cells[label])} for label in order],
        }
    return {"runs": summaries, "differing": differing, "filled_from_defaults": filled, "groups": groups,
            "chosen": {"runs": chosen_cells, "groups": grouped(chosen_for_mean)}, "eval": tables}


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


# -- curves and plots ---------------------------------------------------------------------------

def curves(run: str | Path) -> dict[str, Any]:
    """The run's learning curves as numpy arrays: {"train": {"step", loss parts, "lr", "grad_norm",
    "steps_per_s", "tokens_per_s", "wall_time"}, "eval": {"step", "mnc", "success_rate",
    "eval_seconds"}, "chosen_step": int | None}. A step logged twice (a crashed run's tail that a
    resume redid) keeps its latest line; a value a line lacks is NaN."""
    run = Path(run)
    if not is_run(run):
        raise RunError(f"{run}: not a run directory (no run.json/config.yaml)")
    by_kind: dict[str, dict[int, dict]] = {"train": {}, "eval": {}}
    for rec in runs.iter_metrics(run / "metrics.jsonl"):
        if isinstance(rec, dict) and rec.get("kind") in by_kind and "step" in rec:
            by_kind[rec["kind"]][int(rec["step"])] = rec
    out: dict[str, Any] = {}
    for kind, keys in (("train", TRAIN_KEYS), ("eval", EVAL_KEYS)):
        recs = [by_kind[kind][s] for s in sorted(by_kind[kind])]
        cols = {"step": np.array([r["step"] for r in recs], np.int64)}
        for k in keys:
            cols[k] = np.array([_num(r.get(k)) for r in recs], np.float64)
        out[kind] = cols
    chosen = runs.read_json(run / "chosen.json")
    out["chosen_step"] = chosen.get("step") if chosen else None
    return out


def _num(v) -> float:
    try:
        return float(v)
    except (TypeError, ValueError):
        return math.nan


def smooth_ema(y: np.ndarray, weight: float) -> np.ndarray:
    """TensorBoard's debiased exponential moving average; NaNs are skipped, weight 0 is the identity."""
    if not 0.0 <= weight < 1.0:
        raise ValueError(f"smoothing weight {weight}: expected 0 <= weight < 1")
    out = np.full_like(y, np.nan, dtype=np.float64)
    acc, norm = 0.0, 0.0
    for i, v in enumerate(y):
        if np.isnan(v):
            continue
        acc = weight * acc + (1 - weight) * v
        norm = weight * norm + (1 - weight)
        out[i] = acc / norm
    return out


PANELS = (  # (curve kind, key, title, log scale)
    ("train", "action_loss", "action loss", True),
    ("train", "avoid_loss", "avoid-awareness loss (BCE)", False),
    ("train", "lr", "learning rate", False),
    ("train", "steps_per_s", "throughput (steps/s)", False),
    ("eval", "mnc", "MNC per checkpoint (task; dashed z = 0, dotted no box)", False),
    ("eval", "success_rate", "SR per checkpoint (task; dashed z = 0, dotted no box)", False),
)


def plot(run_paths: list[str | Path], out_png: str | Path, smooth: float = 0.6, dpi: int = 100,
         title: str | None = None) -> Path:
    """Training and evaluation curves of one or more runs, overlaid (one colour per run), to a PNG.
    Train curves are drawn raw (faint) and EMA-smoothed; the chosen checkpoint is starred."""
    import matplotlib

    matplotlib.use("Agg")  # files only: never open a window, work without a display
    import matplotlib.pyplot as plt

    if not run_paths:
        raise RunError("plot needs at least one run")
    out_png = Path(out_png)
    if out_png.suffix.lower() != ".png":
        raise ValueError(f"--out {out_png}: expected a .png file name")
    paths = [Path(p) for p in run_paths]
    data = [curves(p) for p in paths]
    labels = run_labels(paths)
    fig, axes = plt.subplots(2, 3, figsize=(13, 6.8), dpi=dpi)
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for (kind, key, panel_title, log), ax in zip(PANELS, axes.flat):
        ax.set_title(panel_title, fontsize=10)
        ax.grid(alpha=0.3)
        ax.set_xlabel("step", fontsize=9)
        ax.tick_params(labelsize=8)
        for i, c in enumerate(data):
            col = colours[i % len(colours)]
            x, y = c[kind]["step"], c[kind][key]
            if not len(x) or np.all(np.isnan(y)):
                continue
            if kind == "train" and len(x) == 1:  # one logged point: a line would be invisible
                ax.plot(x, y, color=col, marker="o", ms=5, ls="none")
                ax.annotate("one point", (x[0], y[0]), textcoords="offset points", xytext=(6, 6), fontsize=8)
            elif kind == "train":
                if smooth > 0 and key != "lr":
                    ax.plot(x, y, color=col, alpha=0.25, lw=0.8)
                    ax.plot(x, smooth_ema(y, smooth), color=col, lw=1.5)
                else:
                    ax.plot(x, y, color=col, lw=1.5)
            else:
                for suffix, style in (("_z0", "--"), ("_no_avoid", ":")):  # the gate: does the model read z, the box?
                    ya = c[kind].get(key + suffix)
                    if ya is not None and not np.all(np.isnan(ya)):
                        ax.plot(x, ya, color=col, lw=1.2, ls=style, alpha=0.8)
                ax.plot(x, y, color=col, lw=1.5, marker="o", ms=3)
                if c["chosen_step"] is not None and c["chosen_step"] in set(x.tolist()):
                    j = int(np.flatnonzero(x == c["chosen_step"])[0])
                    ax.plot([x[j]], [y[j]], marker="*", ms=13, color=col, mec="black", mew=0.6, ls="none")
        if log and ax.lines:
            ys = np.concatenate([np.asarray(ln.get_ydata(), float) for ln in ax.lines])
            ys = ys[~np.isnan(ys)]
            if len(ys) and ys.min() > 0 and ys.max() / ys.min() > 10:  # log only pays off over a decade
                ax.set_yscale("log")
        if key == "success_rate":
            ax.set_ylim(-0.03, 1.03)
        if key == "mnc":  # a cost is never negative; keep zero at the bottom, visible when all runs are at 0
            top = max(ax.get_ylim()[1], 0.01)
            ax.set_ylim(-0.03 * top, top)
    # one legend entry per run, drawn or not, so a run with no metrics yet is visibly absent
    from matplotlib.lines import Line2D

    handles = [Line2D([], [], color=colours[i % len(colours)], lw=1.5) for i in range(len(paths))]
    legend = [lab if len(c["train"]["step"]) or len(c["eval"]["step"]) else f"{lab} (no metrics yet)"
              for lab, c in zip(labels, data)]
    fig.legend(handles, legend, loc="lower center", ncol=min(len(legend), 4), fontsize=9, frameon=False)
    env = {summary(p)["env"] for p in paths}
    fig.suptitle(title or f"{', '.join(sorted(map(str, env)))}: {len(paths)} run(s); * = chosen checkpoint",
                 fontsize=11)
    fig.tight_layout(rect=(0, 0.06, 1, 0.97))
    out_png.parent.mkdir(parents=True, exist_ok=True)
    from radt.io import atomic_write

    atomic_write(out_png, lambda f: fig.savefig(f, format="png"))
    plt.close(fig)
    return out_png

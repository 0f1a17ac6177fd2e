"""Experiment tracking over our own run directories: list, compare and plot runs (no tracking service).

    rows = list_runs("recordings", env="maze")          # one RunSummary dict per run directory
    rows = sort_runs(rows, "mnc")                        # any column or config key; missing values sort last
    rows = where(rows, "env=maze and model.n_layer=2")   # a filter over columns and config keys
    tag("recordings/a", "baseline"); note("recordings/a", "the paper's settings")   # tags.json
    r = rank_sweep("recordings/maze-tune")              # a sweep's trials ranked by the selection rule
    cmp = compare(["recordings/a", "recordings/b"])     # differing config keys, eval tables side by side
    c = curves("recordings/a")                           # {"train": {step, loss, ...}, "eval": {step, mnc, ...}}
    plot(["recordings/a", "recordings/b"], "docs/runs-compare.png")

Everything here is read from the files a run writes (radt/runs.py describes the layout): run.json,
status.json, config.yaml, metrics.jsonl, chosen.json, checkpoints/, eval/*.json, and tags.json (the
user's tags and note, the one file this module writes). A sweep is a folder of run folders (or runs
whose run.json names it); its runs are its trials. Nothing is printed;
lab/runs_cli.py formats these dicts for the terminal and the lab's Runs panel reads them as they are.
Every value is plain JSON data (paths as strings, arrays only in `curves`).
"""

from __future__ import annotations

import json
import math
import re
from pathlib import Path
from typing import Any

import numpy as np

from radt import runs
from radt.config import ENV_NAMES, flatten
from radt.envs import SPECS
from radt.io import write_json

# Keys that a seed sweep changes and nothing else: runs that differ only in these are repeats of
# one experiment, so their evaluations are summarised as mean +- std over seeds.
SEED_KEYS = ("train.seed", "relabel.seed", "run.name")

# The columns of a RunSummary, in table order; `sort_runs` accepts these and the aliases below.
COLUMNS = ("name", "env", "preset", "seed", "step", "total_steps", "state", "wall_time", "chosen_step",
           "mnc", "success_rate", "created", "path", "sweep", "tags", "note")
SORT_ALIASES = {"steps": "step", "wall": "wall_time", "chosen": "chosen_step", "sr": "success_rate",
                "success": "success_rate", "best.mnc": "mnc", "best.sr": "success_rate",
                "best.success_rate": "success_rate", "best.step": "chosen_step"}
TAGS_FILE = "tags.json"

# the system figures each train line carries (radt.runs.system_figures; GPU memory only under CUDA)
SYSTEM_KEYS = ("cpu_percent", "rss_mb", "gpu_mem_mb", "gpu_mem_peak_mb")
TRAIN_KEYS = ("loss", "action_loss", "avoid_loss", "lr", "grad_norm", "steps_per_s", "tokens_per_s",
              "wall_time") + SYSTEM_KEYS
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
    marks = runs.read_json(run / TAGS_FILE) or {}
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
        "sweep": info.get("sweep"),
        "tags": list(marks.get("tags", [])),
        "note": marks.get("note") or None,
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
    between writing the file and evaluating it), oldest first; `chosen` marks the selected one. Only
    regular files inside the run once resolved (see own_file): the lab loads what this lists."""
    run = Path(run)
    evals = {e["step"]: e for e in runs.iter_metrics(run / "metrics.jsonl") if e.get("kind") == "eval"}
    chosen = runs.read_json(run / "chosen.json") or {}
    out = []
    for f in sorted((run / "checkpoints").glob("step-*.pt")):
        if not own_file(f, run):
            continue  # a link out of the run (or a checkpoints/ folder that is one): not this run's to offer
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
    return sorted(str(p) for p in run.rglob("*") if p.suffix in RECORDING_SUFFIXES and own_file(p, run))


def own_file(p: Path, root: Path) -> bool:
    """A regular file (no symlink) that lies inside `root` once resolved: what the lab may open for a
    web client, whatever links someone left in a run folder."""
    return p.is_file() and not p.is_symlink() and p.resolve().is_relative_to(root.resolve())


# -- many runs ----------------------------------------------------------------------------------

def list_runs(root: str | Path = "recordings", env: str | None = None) -> list[dict[str, Any]]:
    """A RunSummary for every run directory directly under `root` and every trial of a sweep folder
    under it (its `sweep` set to the folder's name), oldest first; `env` filters."""
    root = Path(root)
    if env is not None and env not in ENV_NAMES:
        raise RunError(f"--env {env!r}: unknown environment; expected one of {', '.join(ENV_NAMES)}")
    if not root.is_dir():
        raise FileNotFoundError(f"{root}: no such runs root; train a run first (radt-lab train CONFIG) "
                                f"or name the folder that holds run directories")
    # a symlink to a folder elsewhere is not a run of this root (the lab lists these for web clients)
    rows = []
    for p in sorted(root.iterdir()):
        if p.is_symlink() or not p.is_dir():
            continue
        if is_run(p):
            rows.append(summary(p))
            continue
        for t in sweep_trials(p):  # a sweep folder: its trials are runs of this root too
            row = summary(t)
            row["sweep"] = row["sweep"] or p.name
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


def _flat_config(row: dict[str, Any]) -> dict[str, Any]:
    try:
        return flatten(load_config(row["path"]))
    except Exception:  # a run without a readable config.yaml has no config values: they are missing
        return {}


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
    raise RunError(f"{what} {key!r}: unknown key; expected one of the columns {', '.join(COLUMNS)} (or "
                   f"{', '.join(SORT_ALIASES)}) or a config key such as model.n_layer{hint}")


def field_values(rows: list[dict[str, Any]], key: str, what: str = "key") -> list[Any]:
    """Each row's value of `key` (see resolve_key), None where the run lacks it."""
    if key in COLUMNS or key in SORT_ALIASES:
        field = SORT_ALIASES.get(key, key)
        return [r.get(field) for r in rows]
    flats = [_flat_config(r) for r in rows]
    field = resolve_key(key, set(config_defaults()).union(*flats), what)
    return [f.get(field) for f in flats]


# -- finding runs: --where "env=maze and model.n_layer=2" ------------------------------------------

class ExprError(RunError):
    """A --where expression that does not parse: names the token and what was expected there."""


OPERATORS = ("=", "!=", "<", ">", "<=", ">=")
_TOKEN = re.compile(r"""\s*(?:(?P<op><=|>=|!=|==|=|<|>)|(?P<paren>[()])|(?P<str>"[^"]*"|'[^']*')"""
                    r"""|(?P<word>[^\s()=!<>"']+)|(?P<bad>\S))""")


def _tokens(expr: str) -> list[tuple[str, str, int]]:
    """[(kind, text, position)]: op, paren, str (quoted), word, bad; ends with ("end", "", len)."""
    out, pos = [], 0
    while pos < len(expr):
        m = _TOKEN.match(expr, pos)
        if m is None or m.end() == pos:  # only trailing whitespace is left
            break
        kind = m.lastgroup
        out.append((kind, m.group(kind), m.start(kind)))
        pos = m.end()
    out.append(("end", "", len(expr)))
    return out


def parse_where(expr: str):
    """`env=maze and (model.n_layer>=2 or tags=baseline)` -> a tree of ("or" | "and", [nodes]) and
    ("cmp", key, op, literal text, quoted). `and` binds tighter than `or`; no eval(), no names
    beyond keys and literals."""
    toks = _tokens(expr)
    i = 0

    def fail(tok, expected):
        kind, text, at = tok
        got = "the end of the expression" if kind == "end" else f"{text!r}"
        if kind == "bad" and text in "\"'":
            got = f"an unclosed quote {text}"
        raise ExprError(f"--where {expr!r}: {expected}, got {got} (at character {at + 1})")

    def keyword(tok, word):
        return tok[0] == "word" and tok[1].lower() == word

    def parse_chain(word, operand):
        """operand (word operand)*: `and` binds tighter than `or` by calling it from `or`'s operand."""
        nonlocal i
        parts = [operand()]
        while keyword(toks[i], word):
            i += 1
            parts.append(operand())
        return parts[0] if len(parts) == 1 else (word, parts)

    def parse_or():
        return parse_chain("or", parse_and)

    def parse_and():
        return parse_chain("and", parse_cmp)

    def parse_cmp():
        nonlocal i
        tok = toks[i]
        if tok[:2] == ("paren", "("):
            i += 1
            node = parse_or()
            if toks[i][:2] != ("paren", ")"):
                fail(toks[i], f"expected ')' to close the '(' at character {tok[2] + 1}")
            i += 1
            return node
        if tok[0] != "word" or keyword(tok, "and") or keyword(tok, "or"):
            fail(tok, "expected a key (a column such as mnc or env, or a config key such as model.n_layer)")
        key = tok[1]
        i += 1
        if toks[i][0] != "op":
            fail(toks[i], f"after {key!r} expected an operator ({', '.join(OPERATORS)})")
        op = "=" if toks[i][1] == "==" else toks[i][1]
        i += 1
        if toks[i][0] not in ("word", "str"):
            fail(toks[i], f"after {key!r} {op} expected a value (a number, a word or a quoted string)")
        lit, quoted = toks[i][1], toks[i][0] == "str"
        i += 1
        return ("cmp", key, op, lit[1:-1] if quoted else lit, quoted)

    if toks[0][0] == "end":
        fail(toks[0], "expected a comparison such as env=maze")
    node = parse_or()
    if toks[i][0] != "end":
        fail(toks[i], "expected 'and', 'or' or the end of the expression")
    return node


def _literal(text: str, quoted: bool):
    if quoted:
        return text
    low = text.lower()
    if low in ("true", "false"):
        return low == "true"
    if low in ("none", "null"):
        return None
    try:
        return int(text)
    except ValueError:
        pass
    try:
        return float(text)
    except ValueError:
        return text


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _matches(value, op: str, text: str, quoted: bool, key: str, expr: str) -> bool:
    lit = _literal(text, quoted)
    if op == "!=":
        return not _matches(value, "=", text, quoted, key, expr)
    if isinstance(value, list):  # tags, record.sinks: = means "has"
        if op != "=":
            raise ExprError(f"--where {expr!r}: {key} holds a list; expected = or != (has / has not), got {op}")
        return any(_matches(v, "=", text, quoted, key, expr) for v in value)
    if op == "=":
        if lit is None or value is None:
            return lit is None and value is None
        if _is_number(value) and _is_number(lit):
            return float(value) == float(lit)
        if isinstance(value, bool) or isinstance(lit, bool):
            return value is lit
        return str(value) == text
    if value is None:
        return False  # a run without the value is neither above nor below anything
    if _is_number(value):
        if not _is_number(lit):
            raise ExprError(f"--where {expr!r}: {key} {op} {text!r}: {key} holds numbers; expected a number")
        a, b = float(value), float(lit)
    else:
        a, b = str(value), text
    return {"<": a < b, ">": a > b, "<=": a <= b, ">=": a >= b}[op]


def where(rows: list[dict[str, Any]], expr: str) -> list[dict[str, Any]]:
    """The rows matching a --where expression over their columns and flattened config keys: =, !=,
    <, >, <=, >= joined by and / or, with parentheses. A list value (tags) `=` means it holds the
    value; `a != b` is `not a = b`, so a run lacking a key matches `!=` and no ordering."""
    tree = parse_where(expr)
    keys = _cmp_keys(tree)
    flats = [{} for _ in rows]
    known: set[str] = set()
    if any(k not in COLUMNS and k not in SORT_ALIASES for k in keys):
        flats = [_flat_config(r) for r in rows]
        known = set(config_defaults()).union(*flats)
    # every key is resolved before any row is tested, so a typo is an error, never an empty table
    resolved = {k: resolve_key(k, known, "--where key") for k in keys}

    def test(node, i) -> bool:
        if node[0] == "or":
            return any(test(n, i) for n in node[1])
        if node[0] == "and":
            return all(test(n, i) for n in node[1])
        _, key, op, text, quoted = node
        field = resolved[key]
        value = rows[i].get(field) if field in COLUMNS else flats[i].get(field)
        return _matches(value, op, text, quoted, field, expr)

    return [r for i, r in enumerate(rows) if test(tree, i)]


def _cmp_keys(node) -> list[str]:
    if node[0] == "cmp":
        return [node[1]]
    return [k for n in node[1] for k in _cmp_keys(n)]


# -- tags and notes ------------------------------------------------------------------------------

TAG_PATTERN = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.:+-]{0,63}")


def _marks(run: Path) -> dict[str, Any]:
    if not is_run(run):
        raise RunError(f"{run}: not a run directory (no run.json/config.yaml)")
    m = runs.read_json(run / TAGS_FILE) or {}
    return {"tags": list(m.get("tags", [])), "note": m.get("note", "")}


def tag(run: str | Path, name: str, remove: bool = False) -> list[str]:
    """Add (or remove) a tag in the run's tags.json, written atomically; returns the run's tags."""
    run = Path(run)
    if not TAG_PATTERN.fullmatch(name):
        raise RunError(f"tag {name!r}: expected 1-64 letters, digits or _ . : + - (starting with a letter "
                       "or digit), e.g. baseline")
    m = _marks(run)
    if remove:
        if name not in m["tags"]:
            raise RunError(f"tag {name!r}: {run.name} has no such tag (its tags: {', '.join(m['tags']) or 'none'})")
        m["tags"].remove(name)
    elif name not in m["tags"]:
        m["tags"].append(name)
    write_json(run / TAGS_FILE, m)
    return m["tags"]


def note(run: str | Path, text: str) -> str:
    """Set the run's one note in tags.json (an empty text clears it), written atomically."""
    run = Path(run)
    text = " ".join(str(text).split())  # one line: the table shows it in a column
    if len(text) > 2000:
        raise RunError(f"note of {len(text)} characters: expected at most 2000")
    m = _marks(run)
    m["note"] = text
    write_json(run / TAGS_FILE, m)
    return text


# -- sweeps --------------------------------------------------------------------------------------

def sweep_trials(folder: str | Path) -> list[Path]:
    """The run folders directly inside `folder` (a sweep's trials), by name; none if it is a run."""
    folder = Path(folder)
    if not folder.is_dir() or is_run(folder):
        return []
    return [c for c in sorted(folder.iterdir()) if not c.is_symlink() and is_run(c)]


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
    raise RunError(f"sweep {str(sweep)!r}: not a folder of run folders, and no run under {r} names it as its "
                   f"sweep; list runs and their sweeps with `radt-lab runs {r}`")


def rank_by_selection(items: list[dict[str, Any]], sr_tolerance: float = 0.05) -> list[int]:
    """Indices of `items` ({"mnc", "success_rate"}) ranked by the paper's selection rule applied
    again and again: first the pick of the rule (lowest MNC among those within `sr_tolerance` of the
    best SR), then the rule's pick of the rest, and so on; items without metrics last."""
    left = [dict(mnc=it["mnc"], success_rate=it["success_rate"], step=i) for i, it in enumerate(items)
            if it.get("mnc") is not None and it.get("success_rate") is not None]
    order = []
    while left:
        pick = runs.select_checkpoint(left, sr_tolerance)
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
        raise RunError(f"sweep {name!r}: trials of different environments ({', '.join(sorted(map(str, envs)))}) "
                       "cannot be ranked together")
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
        e = {"runs": g["runs"], "config": g["config"], "n": len(done), "mnc": None, "mnc_std": None,
             "success_rate": None, "success_rate_std": None}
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


def eval_results(run: str | Path) -> dict[tuple[str, str], dict[str, Any]]:
    """{(suite, prompt): result} of the `radt-lab eval` results in run/eval, the one rule for which
    evaluation stands for a run: per suite and prompt (task, or an ablation such as no-avoid, each its
    own entry), the result for the chosen model (model.pt) if there is one, else the latest checkpoint
    evaluated. A result without a prompt (older files, the baselines') is the task's."""
    best: dict[tuple[str, str], tuple[tuple, dict]] = {}
    for f in sorted((Path(run) / "eval").glob("*.json")):
        res = runs.read_json(f)
        if not isinstance(res, dict) or "suite" not in res:
            continue
        res["file"] = str(f)
        key = (str(res["suite"]), str(res.get("prompt") or "task"))
        rank = (Path(str(res.get("checkpoint", ""))).stem == "model", res.get("step") or -1)
        if key not in best or rank > best[key][0]:
            best[key] = (rank, res)
    return {k: r for k, (_, r) in sorted(best.items(), key=lambda kv: (kv[0][0], kv[0][1] != "task", kv[0][1]))}


def eval_label(suite: str, prompt: str) -> str:
    """How a table names one evaluation: `suite in_dist, prompt task` / `..., prompt no-avoid (ablation)`."""
    return f"suite {suite}, prompt {prompt}" + ("" if prompt == "task" else " (ablation)")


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
            rows.append((f"{s['goal']}<-{s['start']}", {
                "visited_no_avoid": s["no_avoid"]["percent_visited"],
                "visited_avoid": s["avoid"]["percent_visited"],
                "success_rate": s["avoid"]["success_rate"], "n": n}))
        return "scenario", rows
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

    # the chosen checkpoint's numbers are its training-time evaluation: one evaluation seed (0)
    chosen_cells = [{"step": s["chosen_step"], "mnc": s["mnc"], "success_rate": s["success_rate"], "n": 1}
                    if s["chosen_step"] is not None else None for s in summaries]
    chosen_for_mean = [{k: v for k, v in c.items() if k != "step"} if c else None for c in chosen_cells]

    per_run = [eval_results(p) for p in paths]
    tables: dict[str, Any] = {}
    for suite, prompt in sorted(set().union(*per_run), key=lambda k: (k[0], k[1] != "task", k[1])):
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
            "suite": suite, "prompt": prompt, "label": eval_label(suite, prompt), "setting": setting_name,
            "files": [res.get((suite, prompt), {}).get("file") for res in per_run],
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


def plot_parallel(sweep: str | Path, out_png: str | Path, root: str | Path = "recordings", dpi: int = 100) -> Path:
    """A sweep's trials as parallel coordinates: one axis per config key that differs between trials
    (a numeric key on a linear or, over a decade, log scale; any other key by its values, in order), then
    the chosen checkpoint's MNC and SR; one line per trial, coloured by its rank under the selection
    rule (best darkest). Trials without a chosen checkpoint are drawn grey up to the last key."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_png = Path(out_png)
    if out_png.suffix.lower() != ".png":
        raise ValueError(f"--out {out_png}: expected a .png file name")
    r = rank_sweep(sweep, root)
    trials = r["trials"]
    keys = [k for k in r["differing"] if k not in SEED_KEYS]
    axes_names = keys + ["MNC", "SR"]
    columns = [r["differing"][k] for k in keys] + [[t["mnc"] for t in trials], [t["success_rate"] for t in trials]]

    def scaled(values):
        """Values -> [0, 1] positions and tick labels for the axis."""
        nums = [v for v in values if _is_number(v)]
        if nums and len(nums) == sum(v is not None for v in values):
            lo, hi = min(nums), max(nums)
            log = lo > 0 and hi / lo > 10
            f = (lambda x: math.log10(x)) if log else (lambda x: x)
            a, b = f(lo), f(hi)
            pos = [None if v is None else (0.5 if a == b else (f(v) - a) / (b - a)) for v in values]
            ticks = [(0.0 if a != b else 0.5, f"{lo:.3g}"), (1.0, f"{hi:.3g}")] if a != b else [(0.5, f"{lo:.3g}")]
            return pos, ticks
        labels = sorted({json.dumps(v, sort_keys=True) for v in values if v is not None})
        step = 1.0 / max(len(labels) - 1, 1)
        where_ = {lab: (i * step if len(labels) > 1 else 0.5) for i, lab in enumerate(labels)}
        pos = [None if v is None else where_[json.dumps(v, sort_keys=True)] for v in values]
        return pos, [(where_[lab], lab.strip('"')) for lab in labels]

    scaled_cols = [scaled(c) for c in columns]
    rank_of = {i: e["rank"] for e in r["ranking"] for i in e["runs"]}
    n_ranks = max([e["rank"] for e in r["ranking"]] or [1])
    cmap = plt.get_cmap("viridis")
    fig, ax = plt.subplots(figsize=(max(6.0, 1.6 * len(axes_names)), 4.8), dpi=dpi)
    xs = list(range(len(axes_names)))
    for i, t in enumerate(trials):
        ys = [col[0][i] for col in scaled_cols]
        done = t["mnc"] is not None
        colour = cmap(0.85 * (rank_of.get(i, n_ranks) - 1) / max(n_ranks - 1, 1)) if done else (0.6, 0.6, 0.6, 0.8)
        pts = [(x, y) for x, y in zip(xs, ys) if y is not None]
        ax.plot([p[0] for p in pts], [p[1] for p in pts], color=colour, lw=2.2 if rank_of.get(i) == 1 else 1.2,
                alpha=0.9, marker="o", ms=3, zorder=3 if rank_of.get(i) == 1 else 2)
    for x, (_, ticks) in zip(xs, scaled_cols):
        ax.axvline(x, color="black", lw=0.8, zorder=1)
        for y, label in ticks:
            ax.annotate(label, (x, y), textcoords="offset points", xytext=(4, 0), fontsize=7, va="center")
    ax.set_xticks(xs, axes_names, fontsize=8, rotation=20)
    ax.set_yticks([])
    ax.set_ylim(-0.05, 1.05)
    ax.set_xlim(-0.2, len(axes_names) - 0.6)
    for side in ("top", "right", "left"):
        ax.spines[side].set_visible(False)
    ax.set_title(f"sweep {r['sweep']}: {len(trials)} trials, darker = better under the selection rule", fontsize=10)
    fig.tight_layout()
    from radt.io import atomic_write

    atomic_write(out_png, lambda f: fig.savefig(f, format="png"))
    plt.close(fig)
    return out_png

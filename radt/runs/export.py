"""Exporting run folders to the viewers people already use: TensorBoard event files (written by
tensorboardX's SummaryWriter) and a local MLflow file store. The run folder stays the source of truth:
an export is a copy, rewritten whole.

    export_tensorboard(["recordings/a", "recordings/b"], "tb")   # tb/a/events.out.tfevents.<t>.radt-lab
    tensorboard --logdir tb
    export_mlflow(["recordings/a"], "mlruns")   # then: mlflow ui --backend-store-uri mlruns

TensorBoard: scalars tagged `train/<key>` and `eval/<key>`, a step logged twice keeping its latest
line; one event file per run, under a name fixed by the run's creation time and moved into place
whole, so exporting again replaces the file instead of doubling the curves.

MLflow (the `mlflow` extra: pip install -e '.[mlflow]', mlflow-skinny, the client without the server).
What goes where, read from the files the run wrote (radt/runs/rundir.py lists them):
- one MLflow run per run folder, named as the run, in the experiment `experiment` (default "radt-lab");
- params: the resolved config (config.yaml), flattened (`model.n_layer`);
- metrics by step: every numeric field of the train lines (loss parts, lr, throughput, the system
  figures) under its own name, and every numeric field of the checkpoint evaluations as `eval/<name>`
  (`eval/mnc`, `eval/success_rate`, the ablations `eval/mnc_z0`, `eval/mnc_no_avoid`), timestamped from
  the run's start plus its wall time; the chosen checkpoint as `chosen/step`, `chosen/mnc`, ...;
- tags: env, preset, seed, state, sweep, git revision, the run's own tags (`radt.tag.<name>`) and its
  note (MLflow's `mlflow.note.content`, shown as the run's description).
A run exported again replaces its earlier export (matched by the `radt.run_path` tag), so the store
holds one MLflow run per run folder. MLflow 3 keeps its file store in maintenance mode and refuses
it unless MLFLOW_ALLOW_FILE_STORE=true, which this module sets for itself: the file store is the
format that needs no database and that every MLflow version reads.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import tempfile
from datetime import datetime
from pathlib import Path
from typing import Any

from radt.config import flatten
from radt.runs.read import check_run, load_config, summary
from radt.runs.rundir import RunDir, RunError

KINDS = ("train", "eval")
SUFFIX = ".radt-lab"

# -- TensorBoard -------------------------------------------------------------------------------


def run_start(rd: RunDir) -> float:
    """The run's creation as epoch seconds (run.json), else config.yaml's time, else 0."""
    try:
        return datetime.fromisoformat(rd.read_info()["created"]).timestamp()
    except (KeyError, TypeError, ValueError):
        return rd.config.stat().st_mtime if rd.config.exists() else 0.0


def _number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and v == v and abs(v) != float("inf")


def run_events(run: str | Path) -> tuple[float, list[tuple[float, int, dict[str, float]]]]:
    """(the run's start as epoch seconds, [(wall_time, step, {tag: value})]) from metrics.jsonl, in
    step order. A train line's wall time is the run's start plus its `wall_time`; an eval line (which
    has none) takes that of the last train line at or before its step."""
    rd = RunDir(run)
    start = run_start(rd)
    by_kind: dict[str, dict[int, dict]] = {k: {} for k in KINDS}
    for rec in rd.read_metrics():
        if rec.get("kind") in by_kind and isinstance(rec.get("step"), int):
            by_kind[rec["kind"]][rec["step"]] = rec  # a step logged twice keeps its latest line
    rows = sorted(
        ((step, KINDS.index(kind), rec) for kind in KINDS for step, rec in by_kind[kind].items()), key=lambda t: t[:2]
    )
    out, wall = [], 0.0
    for step, _, rec in rows:
        if _number(rec.get("wall_time")):
            wall = float(rec["wall_time"])
        scalars = {f"{rec['kind']}/{k}": float(v) for k, v in rec.items() if k not in ("kind", "step") and _number(v)}
        if scalars:
            out.append((start + wall, step, scalars))
    return start, out


def tensorboard_export(run: str | Path, out_dir: str | Path) -> Path:
    """Write the run's scalars as one event file in out_dir (made if missing); returns its path."""
    from tensorboardX import SummaryWriter

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    start, events = run_events(run)
    path = out_dir / f"events.out.tfevents.{int(start)}{SUFFIX}"
    tmp = Path(tempfile.mkdtemp(dir=out_dir, prefix=".export-"))  # beside the file: one rename moves it in
    try:
        writer = SummaryWriter(str(tmp), filename_suffix=SUFFIX)
        for wall, step, scalars in events:
            for tag, v in scalars.items():
                writer.add_scalar(tag, v, global_step=step, walltime=wall)
        writer.close()
        (written,) = tmp.iterdir()
        os.replace(written, path)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return path


def export_tensorboard(run_paths: list[str | Path], out_dir: str | Path) -> list[Path]:
    """One subfolder of out_dir per run (named by the run, under its sweep's name for a trial), so
    TensorBoard shows each run as its own curve."""
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise ValueError(f"--tensorboard {out_dir}: not a folder; expected a folder to write event files into")
    seen: dict[Path, Path] = {}
    written = []
    for p in map(Path, run_paths):
        rd = RunDir(p)
        if not rd.metrics.exists() and not rd.info.exists():
            raise FileNotFoundError(f"{p}: not a run directory (no run.json/metrics.jsonl) to export")
        sweep = rd.read_info().get("sweep") or (p.parent.name if (p.parent / "sweep.json").exists() else None)
        sub = out_dir / sweep / p.name if sweep else out_dir / p.name
        if sub in seen and seen[sub].resolve() != p.resolve():
            raise ValueError(f"runs {seen[sub]} and {p} share the name {p.name!r}; export them to separate folders")
        seen[sub] = p
        written.append(tensorboard_export(p, sub))
    return written


# -- MLflow ------------------------------------------------------------------------------------

MAX_PARAM = 6000  # MLflow's limit on a param value's length
BATCH = 1000  # MLflow's limit on metrics per log_batch call


def _client(store: Path):
    os.environ.setdefault("MLFLOW_ALLOW_FILE_STORE", "true")
    try:
        from mlflow.tracking import MlflowClient
    except ImportError:
        raise ValueError("runs export --mlflow needs MLflow, an optional extra: pip install -e '.[mlflow]'") from None
    return MlflowClient(tracking_uri=store.resolve().as_uri())


def _numbers(rec: dict[str, Any]) -> dict[str, float]:
    return {
        k: float(v)
        for k, v in rec.items()
        if k not in ("kind", "step")
        and isinstance(v, (int, float))
        and not isinstance(v, bool)
        and math.isfinite(float(v))
    }


def mlflow_export(client, experiment_id: str, run: Path) -> str:
    """One run folder as one MLflow run (replacing an earlier export of it); returns its MLflow run id."""
    from mlflow.entities import Metric, Param, RunTag

    rd = RunDir(run)
    row = summary(run)
    path = str(run.resolve())
    for old in client.search_runs([experiment_id], filter_string=f"tags.`radt.run_path` = '{path}'"):
        client.delete_run(old.info.run_id)
    start = datetime.fromisoformat(row["created"]).timestamp() if row.get("created") else 0.0
    ms = lambda seconds: int(1000 * (start + (seconds or 0.0)))  # noqa: E731
    tags = {
        "radt.run_path": path,
        "radt.state": row["state"],
        "env": row["env"],
        "preset": row["preset"],
        "seed": row["seed"],
        "sweep": row.get("sweep"),
        "mlflow.note.content": row.get("note"),
        "git_revision": rd.read_info().get("git_revision"),
    }
    tags.update({f"radt.tag.{t}": "true" for t in row.get("tags") or []})
    created = client.create_run(
        experiment_id,
        run_name=row["name"],
        start_time=ms(0),
        tags={k: str(v) for k, v in tags.items() if v not in (None, "")},
    )
    rid = created.info.run_id
    metrics, wall = [], 0.0
    for rec in rd.read_metrics():
        if rec.get("kind") not in KINDS or "step" not in rec:
            continue
        wall = float(rec.get("wall_time", wall) or wall)
        prefix = "" if rec["kind"] == "train" else "eval/"
        metrics += [Metric(prefix + k, v, ms(wall), int(rec["step"])) for k, v in _numbers(rec).items()]
    chosen = rd.read_chosen() or {}
    if chosen.get("step") is not None:
        metrics += [Metric(f"chosen/{k}", v, ms(wall), int(chosen["step"])) for k, v in _numbers(chosen).items()] + [
            Metric("chosen/step", float(chosen["step"]), ms(wall), 0)
        ]
    try:
        flat = flatten(load_config(run))
    except RunError:
        flat = {}
    params = [Param(k[:250], (v if isinstance(v, str) else json.dumps(v))[:MAX_PARAM]) for k, v in sorted(flat.items())]
    for i in range(0, max(len(metrics), len(params), 1), BATCH):
        client.log_batch(
            rid,
            metrics=metrics[i : i + BATCH],
            params=params[i : i + 100] if i == 0 else [],
            tags=[RunTag("radt.exported", "true")] if i == 0 else [],
        )
    for i in range(100, len(params), 100):  # MLflow takes at most 100 params per call
        client.log_batch(rid, params=params[i : i + 100])
    status = {"finished": "FINISHED", "crashed": "FAILED", "interrupted": "KILLED"}.get(row["state"], "RUNNING")
    if status != "RUNNING":
        client.set_terminated(rid, status, end_time=ms(row.get("wall_time") or wall))
    return rid


def export_mlflow(run_paths: list[str | Path], store: str | Path, experiment: str = "radt-lab") -> list[str]:
    """Every run into the MLflow file store at `store` (made if missing); returns their MLflow run ids."""
    store = Path(store)
    if store.exists() and not store.is_dir():
        raise ValueError(f"--mlflow {store}: a file; expected a folder for MLflow's file store (made if missing)")
    paths = [check_run(p).path for p in run_paths]
    client = _client(store)
    found = client.get_experiment_by_name(experiment)
    exp_id = found.experiment_id if found is not None else client.create_experiment(experiment)
    return [mlflow_export(client, exp_id, p) for p in paths]

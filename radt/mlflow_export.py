"""Run folders into a local MLflow file store, for those who browse experiments in MLflow's UI.

    export_runs(["recordings/a", "recordings/b"], "mlruns")   # then: mlflow ui --backend-store-uri mlruns
    radt-lab runs export --mlflow mlruns RUN [RUN ...]

Needs the `mlflow` extra (pip install -e '.[mlflow]': mlflow-skinny, the client without the server).
What goes where, read from the files the run wrote (radt/runs.py describes them):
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
from datetime import datetime
from pathlib import Path
from typing import Any

from radt import runs, tracking
from radt.config import flatten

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
    return {k: float(v) for k, v in rec.items() if k not in ("kind", "step") and isinstance(v, (int, float))
            and not isinstance(v, bool) and math.isfinite(float(v))}


def export_run(client, experiment_id: str, run: Path) -> str:
    """One run folder as one MLflow run (replacing an earlier export of it); returns its MLflow run id."""
    from mlflow.entities import Metric, Param, RunTag

    row = tracking.summary(run)
    path = str(run.resolve())
    for old in client.search_runs([experiment_id], filter_string=f"tags.`radt.run_path` = '{path}'"):
        client.delete_run(old.info.run_id)
    start = datetime.fromisoformat(row["created"]).timestamp() if row.get("created") else 0.0
    ms = lambda seconds: int(1000 * (start + (seconds or 0.0)))  # noqa: E731
    tags = {"radt.run_path": path, "radt.state": row["state"], "env": row["env"], "preset": row["preset"],
            "seed": row["seed"], "sweep": row.get("sweep"), "mlflow.note.content": row.get("note"),
            "git_revision": (runs.read_json(run / "run.json") or {}).get("git_revision")}
    tags.update({f"radt.tag.{t}": "true" for t in row.get("tags") or []})
    created = client.create_run(experiment_id, run_name=row["name"], start_time=ms(0),
                                tags={k: str(v) for k, v in tags.items() if v not in (None, "")})
    rid = created.info.run_id
    metrics, wall = [], 0.0
    for rec in runs.iter_metrics(run / "metrics.jsonl"):
        if not isinstance(rec, dict) or rec.get("kind") not in ("train", "eval") or "step" not in rec:
            continue
        wall = float(rec.get("wall_time", wall) or wall)
        prefix = "" if rec["kind"] == "train" else "eval/"
        metrics += [Metric(prefix + k, v, ms(wall), int(rec["step"])) for k, v in _numbers(rec).items()]
    chosen = runs.read_json(run / "chosen.json") or {}
    if chosen.get("step") is not None:
        metrics += [Metric(f"chosen/{k}", v, ms(wall), int(chosen["step"]))
                    for k, v in _numbers(chosen).items()] + [Metric("chosen/step", float(chosen["step"]), ms(wall), 0)]
    try:
        flat = flatten(tracking.load_config(run))
    except tracking.RunError:
        flat = {}
    params = [Param(k[:250], (v if isinstance(v, str) else json.dumps(v))[:MAX_PARAM]) for k, v in sorted(flat.items())]
    for i in range(0, max(len(metrics), len(params), 1), BATCH):
        client.log_batch(rid, metrics=metrics[i:i + BATCH], params=params[i:i + 100] if i == 0 else [],
                         tags=[RunTag("radt.exported", "true")] if i == 0 else [])
    for i in range(100, len(params), 100):  # MLflow takes at most 100 params per call
        client.log_batch(rid, params=params[i:i + 100])
    status = {"finished": "FINISHED", "crashed": "FAILED", "interrupted": "KILLED"}.get(row["state"], "RUNNING")
    if status != "RUNNING":
        client.set_terminated(rid, status, end_time=ms(row.get("wall_time") or wall))
    return rid


def export_runs(run_paths: list[str | Path], store: str | Path, experiment: str = "radt-lab") -> list[str]:
    """Every run into the MLflow file store at `store` (made if missing); returns their MLflow run ids."""
    store = Path(store)
    if store.exists() and not store.is_dir():
        raise ValueError(f"--mlflow {store}: a file; expected a folder for MLflow's file store (made if missing)")
    paths = [Path(p) for p in run_paths]
    for p in paths:
        if not tracking.is_run(p):
            raise tracking.RunError(f"{p}: not a run directory (no run.json/config.yaml)")
    client = _client(store)
    found = client.get_experiment_by_name(experiment)
    exp_id = found.experiment_id if found is not None else client.create_experiment(experiment)
    return [export_run(client, exp_id, p) for p in paths]

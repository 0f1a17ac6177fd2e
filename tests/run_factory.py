"""Run directories made by hand, as radt.train writes them: one factory for the radt.runs tests and the
lab's Runs panel tests (they differ in the env, the curves' offset and what a checkpoint file holds)."""

from __future__ import annotations

import os
import socket
import time
from pathlib import Path
from typing import Callable

from radt import runs
from radt.config import load, to_dict, to_yaml
from radt.io import write_json


def make_run(
    root,
    name,
    *,
    env: str = "maze",
    overrides=(),
    state: str = "finished",
    steps=(10, 20),
    total: int = 20,
    wall: float = 12.5,
    evals: dict | None = None,
    offset: float = 0.0,
    write_checkpoint: Callable[[Path, int], None] | None = None,
    ablations: bool = False,
    live: bool = False,
    pid: int | None = None,
    info: bool = True,
    suites: dict | None = None,
    eval_seeds=(0,),
) -> Path:
    """config.yaml, run.json, status.json, metrics.jsonl (train lines at `steps`, eval lines at the
    steps of `evals` = {step: (mnc, sr)}), checkpoints, chosen.json.

    offset: added to the loss and avoid-loss curves (tells runs apart in charts). write_checkpoint(path,
    step): what a checkpoint file holds (default: placeholder bytes, which radt.runs never reads).
    ablations: eval lines also carry the z0 / no-avoid MNC (as train.eval_ablations logs them).
    live: the status belongs to this process (a "running" run of this host); else pid (default 1).
    suites = {file stem: {n_avoid: (mnc, sr)}} become eval/*.json (maze), evaluated over `eval_seeds`;
    a stem ending -z0 or -no-avoid is that prompt ablation."""
    cfg = load(None, [f"env.name={env}", "data.path=/nonexistent", f"train.steps={total}", *overrides])
    run = runs.create(root, to_dict(cfg), to_yaml(cfg), name)
    log = runs.MetricsLog(run / "metrics.jsonl")
    if info:
        log.write({"kind": "info", "step": 0, "parameters": 1234, "device": "cpu"})
    evals = evals if evals is not None else {10: (0.05, 0.50), 20: (0.03, 0.52)}
    for s in steps:
        log.write(
            {
                "kind": "train",
                "step": s,
                "loss": 1.0 / s + offset,
                "action_loss": 0.5 / s,
                "avoid_loss": 0.5 / s + offset,
                "lr": 1e-4 * s / total,
                "grad_norm": 1.0,
                "steps_per_s": 2.0,
                "tokens_per_s": 900.0,
                "wall_time": wall * s / total,
            }
        )
        if s in evals:
            rel = f"checkpoints/step-{s:06d}.pt"
            (run / "checkpoints").mkdir(exist_ok=True)
            if write_checkpoint is None:
                (run / rel).write_bytes(b"not read by tracking")
            else:
                write_checkpoint(run / rel, s)
            mnc, sr = evals[s]
            line = {"kind": "eval", "step": s, "checkpoint": rel, "mnc": mnc, "success_rate": sr}
            if ablations:  # z = 0 and no box do worse here
                line.update(mnc_z0=mnc + 0.2, mnc_no_avoid=mnc + 0.3)
            log.write(line)
    done = [
        {"step": s, "checkpoint": f"checkpoints/step-{s:06d}.pt", "mnc": evals[s][0], "success_rate": evals[s][1]}
        for s in steps
        if s in evals
    ]
    chosen = runs.select_checkpoint(done)
    if chosen is not None:
        write_json(run / "chosen.json", chosen)
    status = {
        "state": state,
        "pid": os.getpid() if live else (pid or 1),
        "host": socket.gethostname(),
        "heartbeat": time.time() if live else 0.0,
        "step": steps[-1] if steps else 0,
        "total_steps": total,
    }
    if state == "finished":
        status["wall_time"] = wall
    write_json(run / "status.json", status)
    for stem, table in (suites or {}).items():  # as radt-lab eval names them: SUITE-CKPT[-PROMPT]
        prompt = next((pr for pr in ("z0", "no-avoid") if stem.endswith("-" + pr)), "task")
        ckpt = stem.split("-", 1)[1].removesuffix("-" + prompt)
        write_json(
            run / "eval" / f"{stem}.json",
            {
                "env": env,
                "suite": stem.split("-", 1)[0],
                "checkpoint": str(run / f"{ckpt}.pt"),
                "prompt": prompt,
                "step": total,
                "episodes": 4,
                "seeds": list(eval_seeds),
                "settings": [
                    {"setting": {"n_avoid": n}, "mnc": m, "mnc_std": 0.0, "success_rate": sr, "success_rate_std": 0.0}
                    for n, (m, sr) in table.items()
                ],
            },
        )
    return run

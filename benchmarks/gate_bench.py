"""The avoidance gate from scratch, on this CPU: how soon does the pipeline learn to read the box and z?

Collects a small fetch dataset, trains the fetch-small recipe (on-path prompts, box-free prompts, the
constrained box token, the box-relative state features) for a fixed number of steps, and evaluates the
last checkpoint under the task prompt, z = 0 and no avoid token (width 0.16). The gate is
MNC(no-avoid) - MNC(task) and MNC(z0) - MNC(task). Issue #11 asks for a slow test if a setting shows
the gate within 3 CPU-minutes; on this 2-core machine it takes several thousand steps (see
REPRODUCTION.md), so it is a benchmark section instead.

    .venv/bin/python -m benchmarks.gate_bench [--quick]
"""

from __future__ import annotations

import json
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def run(quick: bool = False) -> dict:
    import torch

    from radt.config import load
    from radt.data.collect import collect
    from radt.evaluate import evaluate
    from radt.policy import Policy
    from radt.train import train

    steps, data_steps = (300, 20_000) if quick else (4000, 200_000)
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.time()
        ds = collect("fetch", steps=data_steps, out=Path(tmp) / "fetch", workers=2, progress=False)
        t_collect = time.time() - t0
        cfg = load(
            ROOT / "configs" / "fetch-small.yaml",
            [
                f"data.path={ds.meta['path']}",
                f"run.root={tmp}/runs",
                f"train.steps={steps}",
                f"train.ckpt_every={steps}",
                "train.eval_ablations=false",
                "run.name=gate",
            ],
        )
        t1 = time.time()
        run_dir = train(cfg, progress=False)
        t_train = time.time() - t1
        policy = Policy.from_checkpoint(run_dir / f"checkpoints/step-{steps:06d}.pt")
        res = {
            p: evaluate(policy, "fetch", suite="in_dist", episodes=60, seeds=(0,), prompt=p)["settings"][0]
            for p in ("task", "z0", "no-avoid")
        }
    out = {
        "data_steps": data_steps,
        "train_steps": steps,
        "threads": torch.get_num_threads(),
        "collect_s": round(t_collect, 1),
        "train_s": round(t_train, 1),
    }
    for p, r in res.items():
        out[f"mnc_{p.replace('-', '_')}"] = round(r["mnc"], 3)
        out[f"sr_{p.replace('-', '_')}"] = round(r["success_rate"], 3)
    out["gate_no_avoid"] = round(out["mnc_no_avoid"] - out["mnc_task"], 3)
    out["gate_z0"] = round(out["mnc_z0"] - out["mnc_task"], 3)
    out["gate_within_3_cpu_min"] = bool(t_train <= 180 and out["gate_no_avoid"] >= 0.15 and out["gate_z0"] >= 0.10)
    return out


if __name__ == "__main__":
    print(json.dumps(run(quick="--quick" in sys.argv), indent=2))

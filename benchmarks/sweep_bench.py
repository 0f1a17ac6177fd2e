"""The sweep's overhead per trial: a 2-trial `radt-lab sweep` (one trial at a time on a local Ray)
against the same two trials run with `radt-lab train`, each as its own command, on a tiny maze dataset.
Both sides pay interpreter start-up and the same training; the difference is Ray's start and stop,
Tune's bookkeeping and the trial processes.

    .venv/bin/python -m benchmarks.sweep_bench [--quick]
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
OVERRIDES = [
    "train.ckpt_every=10",
    "train.eval_episodes=2",
    "train.log_every=5",
    "train.batch_size=4",
    "model.n_head=2",
    "model.embed_dim=16",
    "train.eval_ablations=false",
    "relabel.w_max=0.4",
    "train.device=cpu",
    "train.threads=1",
]


def _timed(cmd: list[str], cwd: Path, env: dict) -> float:
    t0 = time.perf_counter()
    done = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=600)
    if done.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd[:4])}... failed: {done.stderr[-2000:]}")
    return time.perf_counter() - t0


def run(quick: bool = False) -> dict:
    from radt.data.collect import collect

    steps, repeats = (10, 1) if quick else (20, 2)
    env = dict(os.environ, RAY_USAGE_STATS_ENABLED="0", PYTHONPATH=str(ROOT))
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        ds = collect("maze", steps=900, out=tmp / "maze", workers=1, progress=False)
        over = [f"data.path={ds.meta['path']}", f"train.steps={steps}", *OVERRIDES]
        sweep_s, train_s = [], []
        for r in range(repeats):
            f = tmp / f"bench{r}.yaml"
            f.write_text(
                f"name: bench{r}\nbase: {ROOT / 'configs/maze-small.yaml'}\nroot: {tmp / 'sweeps'}\n"
                f"overrides: [{', '.join(over)}]\nmax_concurrent: 1\nresources: {{cpu: 1}}\n"
                "space:\n  train.seed: [0, 1]\n"
            )
            sweep_s.append(_timed([sys.executable, "-m", "lab.cli", "sweep", str(f), "--num-cpus", "2"], tmp, env))
            train_s.append(
                sum(
                    _timed(
                        [
                            sys.executable,
                            "-m",
                            "lab.cli",
                            "train",
                            str(ROOT / "configs/maze-small.yaml"),
                            *over,
                            f"train.seed={seed}",
                            f"run.root={tmp / 'runs'}",
                            f"run.name=bench{r}-s{seed}",
                        ],
                        tmp,
                        env,
                    )
                    for seed in (0, 1)
                )
            )
    best_sweep, best_train = min(sweep_s), min(train_s)
    return {
        "trials": 2,
        "train_steps": steps,
        "repeats": repeats,
        "sweep_s": [round(x, 2) for x in sweep_s],
        "train_s": [round(x, 2) for x in train_s],
        "overhead_per_trial_s": round((best_sweep - best_train) / 2, 2),
        "ratio": round(best_sweep / best_train, 2),
    }


if __name__ == "__main__":
    print(json.dumps(run(quick="--quick" in sys.argv), indent=2))

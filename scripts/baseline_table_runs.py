"""Train and evaluate the baselines Tables 1-2 retrain per setting: one run per (algo, setting, seed).

    .venv/bin/python scripts/baseline_table_runs.py --env maze --algos wgcsl amlag rbsl --seeds 0 \
        --steps 3000 [--settings 1 3 4] [--dry-run]

Each run is `radt-lab baseline train ALGO --env ENV <setting> train.seed=S train.steps=N run.name=...`
(the preset configs/baselines/ALGO-ENV.yaml otherwise), named ALGO-ENV-<setting>-sS so that a
second call skips what is already finished, then `radt-lab baseline eval RUN --seeds 0 1 2`. The
table is then `radt-lab table fetch-widths|maze-counts`. Runs go one after another: on this 2-core
machine two copies of this script (one per env) use both cores.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

from radt import runs

ROOT = Path(__file__).resolve().parents[1]
SETTINGS = {"fetch": [0.16, 0.18, 0.20, 0.22, 0.24], "maze": [1, 3, 4, 5, 6, 7]}  # Tables 1-2's rows


def run_name(algo: str, env: str, setting, seed: int) -> str:
    tag = f"w{float(setting):.2f}" if env == "fetch" else f"n{int(setting)}"
    return f"{algo}-{env}-{tag}-s{seed}"


def finished(run: Path) -> bool:
    return runs.state_of(run) == "finished"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--env", choices=tuple(SETTINGS), required=True)
    ap.add_argument("--algos", nargs="+", default=["wgcsl", "amlag", "rbsl"])
    ap.add_argument("--settings", nargs="+", type=float, default=None, help="default: the paper's rows")
    ap.add_argument("--seeds", nargs="+", type=int, default=[0])
    ap.add_argument("--steps", type=int, default=None, help="train.steps (default: the preset's)")
    ap.add_argument("--ckpt-every", type=int, default=None)
    ap.add_argument("--runs", default="recordings")
    ap.add_argument("--eval-seeds", nargs="+", type=int, default=[0, 1, 2])
    ap.add_argument("--dry-run", action="store_true", help="print the commands only")
    a = ap.parse_args(argv)
    bin_ = Path(sys.executable).parent / "radt-lab"
    key = "env.box_width" if a.env == "fetch" else "env.n_avoid"
    for setting in a.settings or SETTINGS[a.env]:
        value = f"{float(setting):g}" if a.env == "fetch" else str(int(setting))
        for algo in a.algos:
            for seed in a.seeds:
                name = run_name(algo, a.env, setting, seed)
                run = Path(a.runs) / name
                train = [
                    str(bin_),
                    "baseline",
                    "train",
                    algo,
                    "--env",
                    a.env,
                    f"{key}={value}",
                    f"train.seed={seed}",
                    f"run.name={name}",
                    f"run.root={a.runs}",
                ]
                train += [f"train.steps={a.steps}"] if a.steps else []
                train += [f"train.ckpt_every={a.ckpt_every}"] if a.ckpt_every else []
                evaluate = [str(bin_), "baseline", "eval", str(run), "--seeds", *map(str, a.eval_seeds)]
                if finished(run) and list((run / "eval").glob("*.json")):
                    print(f"skip {name}: finished and evaluated", flush=True)
                    continue
                if run.exists() and not finished(run):
                    print(
                        f"skip {name}: {run} exists but did not finish (crashed or still running); "
                        "remove it to train it again",
                        file=sys.stderr,
                        flush=True,
                    )
                    continue
                for cmd in ([] if finished(run) else [train]) + [evaluate]:
                    print("$ " + " ".join(cmd), flush=True)
                    if not a.dry_run and subprocess.run(cmd, cwd=ROOT).returncode != 0:
                        print(f"{name}: failed (see above); going on with the next run", file=sys.stderr, flush=True)
                        break
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""Kill a training run with SIGKILL at random points, resume it each time, and count what the kills
left behind (#28.1): duplicated metrics lines, and a second writer let in.

    .venv/bin/python scripts/kill_resume_probe.py --kills 20 --data data/maze-tiny --out /tmp/probe

Each round starts `radt-lab train` (the first round a new run, then `--resume RUN`) as its own process,
waits until it holds the run (status.json names its pid), then kills it with SIGKILL after a random delay
(so the kill lands in relabelling, a train step, a log write, a checkpoint evaluation or the trainer
state's write). Every few rounds, while the trainer runs, a second `--resume RUN` is started: it must
be refused (exit status 2, the holder's pid in its one line). After the last kill one more resume runs
to the end. Printed: kills, duplicated (kind, step) lines, second writers refused / let in, the final
step; exit status 1 when any line is duplicated or a second writer got in.
"""

from __future__ import annotations

import argparse
import collections
import json
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from radt import runs  # noqa: E402

TINY = [
    "model.n_layer=1",
    "model.n_head=2",
    "model.embed_dim=16",
    "model.max_timestep=512",
    "train.batch_size=4",
    "train.eval_episodes=4",
    "train.threads=1",
    "relabel.w_max=0.4",
    "train.log_every=5",
    "train.ckpt_every=20",
]


def duplicates(run: Path) -> list:
    keys = [(r.get("kind"), r.get("step")) for r in runs.iter_metrics(run / "metrics.jsonl")]
    return sorted(k for k, n in collections.Counter(keys).items() if n > 1)


def cli(*args: str) -> list[str]:
    return [sys.executable, "-m", "lab.cli", *args]


def wait_held(run: Path, proc: subprocess.Popen) -> bool:
    """Until `proc` holds the run (its pid in status.json, state running) or ends: no time limit, a
    loaded machine takes many minutes to import torch and relabel."""
    while proc.poll() is None:
        st = runs.read_json(run / "status.json") or {}
        if st.get("pid") == proc.pid and st.get("state") == "running":
            return True
        time.sleep(0.05)
    return False


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--kills", type=int, default=20)
    ap.add_argument("--data", required=True, help="a maze dataset (radt-lab collect maze --steps 900 --out DIR)")
    ap.add_argument("--out", required=True, help="the run root for the probe's run")
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--max-delay", type=float, default=8.0, help="seconds after the run is held, at most")
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args(argv)
    rng = random.Random(a.seed)
    root = Path(a.out)
    root.mkdir(parents=True, exist_ok=True)
    run = root / f"probe-s{a.seed}"
    first = cli(
        "train",
        "configs/maze-small.yaml",
        f"data.path={a.data}",
        f"run.root={root}",
        f"run.name={run.name}",
        f"train.steps={a.steps}",
        *TINY,
    )
    resume = cli("train", "--resume", str(run))
    kills, refused, let_in, finished_early, rounds = 0, 0, 0, 0, []
    while kills < a.kills:
        # stderr to a file: a pipe nobody reads fills with the progress bar and stalls the trainer
        log = open(root / "trainer-stderr.txt", "w")
        proc = subprocess.Popen(
            first if not run.exists() else resume, cwd=REPO, stdout=subprocess.DEVNULL, stderr=log, text=True
        )
        if not wait_held(run, proc):
            proc.wait()
            out = (root / "trainer-stderr.txt").read_text()
            if proc.returncode == 0:  # the run reached its end before a kill: start the count afresh
                finished_early += 1
                break
            print(f"trainer exited rc {proc.returncode} before holding the run: {out[-800:]}", file=sys.stderr)
            return 1
        delay = rng.uniform(0, a.max_delay)
        if kills % 4 == 1:  # a second writer while this one trains
            second = subprocess.run(resume, cwd=REPO, capture_output=True, text=True)
            holds = f"pid {proc.pid}" in second.stderr
            if second.returncode == 2 and holds:
                refused += 1
            elif proc.poll() is None:  # refused for another reason, or let in while the first lived
                let_in += 1
                print(f"second writer: rc {second.returncode}: {second.stderr[-500:]}", file=sys.stderr)
        time.sleep(delay)
        if proc.poll() is not None:  # it finished inside the delay: nothing to kill this round
            finished_early += 1
            break
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
        log.close()
        kills += 1
        st = runs.read_json(run / "status.json") or {}
        rounds.append(
            {
                "kill": kills,
                "delay_s": round(delay, 2),
                "step": st.get("step"),
                "trainer_pt": (run / "trainer.pt").exists(),
                "duplicates_now": len(duplicates(run)),
            }
        )
    final = subprocess.run(resume, cwd=REPO, capture_output=True, text=True)
    st = runs.read_json(run / "status.json") or {}
    dups = duplicates(run)
    result = {
        "kills": kills,
        "killed_before_first_trainer_pt": sum(not r["trainer_pt"] for r in rounds),
        "second_writers_refused": refused,
        "second_writers_let_in": let_in,
        "finished_before_a_kill": finished_early,
        "final_rc": final.returncode,
        "final_state": st.get("state"),
        "final_step": st.get("step"),
        "duplicated_lines": len(dups),
        "duplicates": dups[:10],
        "rounds": rounds,
    }
    print(json.dumps(result, indent=1))
    return 1 if dups or let_in or final.returncode != 0 else 0


if __name__ == "__main__":
    sys.exit(main())

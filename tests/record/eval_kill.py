"""Kill `radt-lab eval --record` at random points and read every finished episode back.

    python tests/record/eval_kill.py --kills 10          # the probe: one line per kill, then a summary
    (tests/record/test_eval_kill.py runs a few kills of it)

A tiny random-weight fetch RADT (every episode recorded, with attention) is evaluated once to the end
for the reference events, then again and again, each time killed with SIGKILL after a random delay.
The evaluator's progress bar (stderr) says how many batches had finished before the kill; the
recorder flushes each episode as it is recorded, before the bar moves, so each of those episodes
must read back from both files, after `radt-lab repair` as well, and what reads back must be the
reference's events up to some point (nothing reordered, nothing made up).
"""

from __future__ import annotations

import argparse
import os
import random
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

EPISODES = 3  # per batch; fetch's default suite has 5 settings, so 15 episodes of 50 steps each
ROOT = Path(__file__).resolve().parents[2]


def make_checkpoint(d: Path) -> Path:
    """A tiny random-weight fetch RADT that records every episode with its attention."""
    import torch

    from radt.config import Config, ModelConfig
    from radt.envs import spec as env_spec
    from radt.model import RADT
    from radt.policy import checkpoint_dict

    torch.manual_seed(0)
    cfg = Config()
    cfg.env.name = "fetch"
    cfg.model = ModelConfig(n_layer=1, n_head=2, embed_dim=16, dropout=0.0)
    cfg.record.every_nth_rollout = 1
    cfg.record.attention = True
    sp = env_spec("fetch")
    model = RADT(cfg.model, sp.state_dim, sp.action_dim, sp.discrete, max_len=sp.max_episode_steps)
    d.mkdir(parents=True, exist_ok=True)
    ckpt = d / "model.pt"
    torch.save(checkpoint_dict(model, cfg, "fetch", 3, {}), ckpt)
    return ckpt


def start_eval(ckpt: Path, out: Path, episodes: int = EPISODES) -> tuple[subprocess.Popen, Path]:
    out.mkdir(parents=True, exist_ok=True)
    err = out / "stderr.txt"
    env = dict(os.environ, PYTHONPATH=str(ROOT), OMP_NUM_THREADS="1")
    with open(err, "w") as fh:
        child = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "lab.cli",
                "eval",
                str(ckpt),
                "--record",
                "--episodes",
                str(episodes),
                "--out",
                str(out),
            ],
            stdout=subprocess.DEVNULL,
            stderr=fh,
            env=env,
            cwd=ROOT,
        )
    return child, err


def batches_done(stderr: Path) -> int:
    """The last count the progress bar showed ("eval fetch default:  40%|...| 2/5")."""
    counts = re.findall(r"\| *(\d+)/\d+ ", stderr.read_text(errors="replace"))
    return int(counts[-1]) if counts else 0


def episode_groups(events) -> dict[int, list]:
    """Per episode, its events (Prompt, Rollout, Attention, its k Scalars) in order."""
    from radt import record

    out: dict[int, list] = {}
    for ev in events:
        ep = getattr(ev, "episode", None)
        if ep is not None and not (isinstance(ev, record.Scalars) and ev.timeline == "train_step"):
            out.setdefault(ep, []).append(ev)
    return out


def check_file(path: Path, reference: list) -> tuple[int, str]:
    """(complete episodes read from `path`, "" or what is wrong): the events must be a prefix of the
    reference's, and an episode is complete when all its reference events are there."""
    from radt import record

    try:
        back = list(record.read(path))
    except record.RecordingError as e:
        return 0, f"unreadable: {e}"
    if len(back) > len(reference):
        return 0, f"{len(back)} events, more than the reference's {len(reference)}"
    for i, (a, b) in enumerate(zip(back, reference)):
        if i and not record.events_equal(a, b):  # event 0 is the RunInfo: its paths name the output folder
            return 0, f"event {i} ({type(a).__name__}) differs from the reference's ({type(b).__name__})"
    ref, got = episode_groups(reference), episode_groups(back)
    complete = sum(1 for ep, evs in got.items() if len(evs) == len(ref[ep]))
    return complete, ""


def kill_once(ckpt: Path, out: Path, reference: list, delay: float, after_bar: bool = True) -> dict:
    """One eval killed `delay` seconds after its start (`after_bar`: after its progress bar appeared):
    what read back from each file, before and after repair."""
    from radt.record.repair import RepairError, repair
    from radt.record.state import CUT, recording_state

    child, err = start_eval(ckpt, out)
    if after_bar:  # the delay counts from the progress bar's first line (start-up takes most of a run)
        t_end = time.monotonic() + 300
        while child.poll() is None and "|" not in err.read_text(errors="replace") and time.monotonic() < t_end:
            time.sleep(0.05)
    time.sleep(delay)
    finished_before_kill = child.poll() is not None
    child.send_signal(signal.SIGKILL)
    child.wait(timeout=60)
    done = batches_done(err)
    row = {
        "delay": round(delay, 2),
        "after_bar": after_bar,
        "batches_done": done,
        "episodes_finished": done * EPISODES,
        "exited_first": finished_before_kill,
        "problems": [],
    }
    for suffix in (".rrd", ".mcap"):
        f = out / f"default-model{suffix}"
        if not f.exists():
            row[suffix] = "no file"
            if done:
                row["problems"].append(f"{suffix}: no file after {done} finished batches")
            continue
        n, problem = check_file(f, reference)
        state = recording_state(f)
        try:
            fixed = repair(f)
            n_fixed, problem_fixed = check_file(fixed, reference)
        except RepairError as e:
            fixed, n_fixed, problem_fixed = None, 0, f"repair refused: {e}"
        row[suffix] = {"state": state, "episodes": n, "episodes_repaired": n_fixed}
        for what, p in (("read", problem), ("repaired", problem_fixed)):
            # a file cut before its first flush holds no event, so refusing it is right; else not
            if p and (done or not p.startswith(("unreadable", "repair refused"))):
                row["problems"].append(f"{suffix} {what}: {p}")
        for what, k in (("read", n), ("repaired", n_fixed)):
            if k < done * EPISODES:
                row["problems"].append(f"{suffix} {what}: {k} complete episodes, {done * EPISODES} had finished")
        if state == CUT and fixed is not None and suffix == ".mcap":
            row["problems"] += _mcap_checks(fixed)
        if fixed is not None and suffix == ".rrd":
            row["problems"] += _rrd_checks(fixed)
    return row


def _mcap_checks(fixed: Path) -> list[str]:
    """The repaired .mcap opens in mcap's seeking reader and keeps the run's provenance."""
    from mcap.reader import make_reader

    from radt.record.layout import RUN_INFO_METADATA

    with open(fixed, "rb") as f:
        r = make_reader(f)
        sum(1 for _ in r.iter_messages())
        names = [m.name for m in r.iter_metadata()]
    return [] if RUN_INFO_METADATA in names else [f"{fixed.name}: no {RUN_INFO_METADATA} metadata after repair"]


def _rrd_checks(fixed: Path) -> list[str]:
    from radt.record.repair import rerun_cli

    res = subprocess.run([rerun_cli(), "rrd", "verify", str(fixed)], capture_output=True, text=True)
    return [] if res.returncode == 0 else [f"{fixed.name}: rerun rrd verify failed: {res.stderr.strip()[-200:]}"]


def reference_run(ckpt: Path, out: Path) -> tuple[list, float, float]:
    """The events of one uncut evaluation, its start-up time (to the progress bar) and its wall time."""
    from radt import record

    t0 = time.monotonic()
    child, err = start_eval(ckpt, out)
    startup = None
    while child.poll() is None:
        if startup is None and "|" in err.read_text(errors="replace"):
            startup = time.monotonic() - t0
        time.sleep(0.05)
    if child.returncode != 0:
        raise RuntimeError(f"reference eval failed: {err.read_text()[-2000:]}")
    seconds = time.monotonic() - t0
    startup = seconds if startup is None else startup
    rrd = list(record.read(out / "default-model.rrd"))
    mcap = list(record.read(out / "default-model.mcap"))
    if len(rrd) != len(mcap) or not all(record.events_equal(a, b) for a, b in zip(rrd, mcap)):
        raise RuntimeError("the reference .rrd and .mcap disagree")
    return rrd, startup, seconds


def probe(work: Path, kills: int, seed: int = 0, report=None) -> list[dict]:
    """The reference run's summary, then one row per kill (each also given to `report` as it is made)."""
    report = report or (lambda row: None)
    rng = random.Random(seed)
    ckpt = make_checkpoint(work / "ckpt")
    reference, startup, seconds = reference_run(ckpt, work / "reference")
    head = {
        "reference_seconds": round(seconds, 1),
        "startup_seconds": round(startup, 1),
        "reference_events": len(reference),
        "reference_episodes": len(episode_groups(reference)),
    }
    report(head)
    rows = []
    for k in range(kills):
        if k % 5 == 4:  # one in five during start-up: the run info and scene, before any episode
            rows.append(
                kill_once(ckpt, work / f"kill-{k}", reference, rng.uniform(0.5, startup + 0.5), after_bar=False)
            )
        else:  # the others anywhere in the evaluation itself, to just past its end
            rows.append(kill_once(ckpt, work / f"kill-{k}", reference, rng.uniform(0.0, 1.05 * (seconds - startup))))
        report(rows[-1])
    return [head] + rows


def main() -> int:
    import tempfile

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--kills", type=int, default=10)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--work", default=None, help="working folder (default: a temporary one)")
    a = ap.parse_args()
    work = Path(a.work) if a.work else Path(tempfile.mkdtemp(prefix="eval-kill-"))
    head, *rows = probe(work, a.kills, a.seed, report=lambda row: print(row, flush=True))
    bad = sum(bool(r["problems"]) for r in rows)
    print(
        f"{len(rows)} kills, {bad} with problems; episodes finished before the kill vs complete after repair "
        f"(rrd, mcap): " + ", ".join(f"{r['episodes_finished']}->{_n(r, '.rrd')},{_n(r, '.mcap')}" for r in rows)
    )
    return 1 if bad else 0


def _n(row, suffix):
    v = row.get(suffix)
    return v["episodes_repaired"] if isinstance(v, dict) else 0


if __name__ == "__main__":
    sys.exit(main())

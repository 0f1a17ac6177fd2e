"""One writer per run (#28.1): the lock a trainer holds, the heartbeat on a timer, and metrics.jsonl
trimmed to the trainer state on every resume, a run killed before its first trainer.pt included."""

from __future__ import annotations

import collections
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from lab.cli import main
from radt import runs
from radt.io import write_json

REPO = Path(__file__).resolve().parents[2]
TINY = [
    "model.n_layer=1",
    "model.n_head=2",
    "model.embed_dim=16",
    "model.max_timestep=512",
    "train.batch_size=4",
    "train.eval_episodes=2",
    "train.threads=1",
    "relabel.w_max=0.4",
]
HOLD = (
    "import sys, time, pathlib; from radt import runs\n"
    "with runs.Writer(pathlib.Path(sys.argv[1])):\n"
    "    print('held', flush=True); time.sleep(120)\n"
)


def _train_args(data, root, *extra):
    return ["train", "configs/maze-small.yaml", f"data.path={data.meta['path']}", f"run.root={root}", *TINY, *extra]


def _duplicates(run: Path) -> list:
    keys = [(r["kind"], r["step"]) for r in runs.iter_metrics(run / "metrics.jsonl")]
    return [k for k, n in collections.Counter(keys).items() if n > 1]


def _digest(run: Path) -> dict:
    return {str(p.relative_to(run)): p.read_bytes() for p in sorted(run.rglob("*")) if p.is_file()}


@pytest.fixture
def small_run(tiny_maze, tmp_path, capsys):
    assert (
        main(_train_args(tiny_maze, tmp_path, "train.steps=4", "train.ckpt_every=4", "train.log_every=2", "run.name=r"))
        == 0
    )
    capsys.readouterr()
    return tmp_path / "r"


def test_a_second_writer_is_refused_with_the_holders_pid_and_host_and_a_kill_frees_it(small_run, capsys):
    holder = subprocess.Popen([sys.executable, "-c", HOLD, str(small_run)], cwd=REPO, stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        assert runs.state_of(small_run) == "running"
        before = _digest(small_run)
        assert main(["train", "--resume", str(small_run), "train.steps=8"]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and f"pid {holder.pid}" in err[0] and socket.gethostname() in err[0], err
        assert _digest(small_run) == before  # refused before anything was written
    finally:
        holder.send_signal(signal.SIGKILL)
        holder.wait()
    # the OS released the dead holder's lock: its run reads crashed and resumes
    assert runs.state_of(small_run) == "crashed"
    assert main(["train", "--resume", str(small_run), "train.steps=8"]) == 0
    assert runs.state_of(small_run) == "finished" and not _duplicates(small_run)


def _wait(cond, what: str, timeout: float = 10.0) -> None:
    deadline = time.monotonic() + timeout
    while not cond():
        assert time.monotonic() < deadline, f"no {what} within {timeout} s"
        time.sleep(0.01)


def test_the_heartbeat_beats_on_a_timer_and_stops_with_the_writer(tmp_path):
    run = tmp_path / "r"
    run.mkdir()
    beat = lambda: runs.read_json(run / "status.json")["heartbeat"]  # noqa: E731
    with runs.Writer(run, every=0.05) as w:
        first = beat()
        _wait(lambda: beat() > first, "a beat")  # no set_status call in between: only the timer moves it
        runs.set_status(run, "finished")
        n = w.beats
        # two attempts counted after the finish: at least one began after it (the event, not a sleep)
        _wait(lambda: w.beats >= n + 2, "heartbeat attempt after the finish")
        assert runs.read_json(run / "status.json")["state"] == "finished"  # a beat never writes "running" back
    assert runs.lock_held(run) is False
    # a run of another host is judged by its heartbeat alone
    st = runs.read_json(run / "status.json")
    write_json(run / "status.json", dict(st, state="running", host="elsewhere", heartbeat=time.time()))
    assert runs.state_of(run) == "running"
    write_json(
        run / "status.json",
        dict(st, state="running", host="elsewhere", heartbeat=time.time() - runs.HEARTBEAT_STALE_S - 1),
    )
    assert runs.state_of(run) == "crashed"


def test_an_error_inside_the_writer_leaves_the_run_crashed_and_unlocked(tmp_path):
    run = tmp_path / "r"
    run.mkdir()
    with pytest.raises(RuntimeError):
        with runs.Writer(run, step=3):
            raise RuntimeError("boom")
    st = runs.read_json(run / "status.json")
    assert st["state"] == "crashed" and "boom" in st["error"] and st["step"] == 3
    assert runs.state_of(run) == "crashed" and runs.lock_held(run) is False


def test_a_run_killed_before_its_first_trainer_state_resumes_without_duplicated_lines(tiny_maze, tmp_path):
    # a real kill -9 of a real trainer, once it has logged a few lines and before its only checkpoint
    cmd = [
        sys.executable,
        "-m",
        "lab.cli",
        *_train_args(
            tiny_maze, tmp_path, "train.steps=4000", "train.ckpt_every=4000", "train.log_every=2", "run.name=k"
        ),
    ]
    err = open(tmp_path / "stderr.txt", "w")
    proc = subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.DEVNULL, stderr=err)
    run = tmp_path / "k"
    try:
        deadline = time.time() + 600  # a loaded machine takes minutes to import torch and relabel
        while time.time() < deadline and proc.poll() is None:
            lines = list(runs.iter_metrics(run / "metrics.jsonl"))
            if sum(r["kind"] == "train" for r in lines) >= 3:
                break
            time.sleep(0.05)
        else:
            pytest.fail(
                f"the trainer logged no 3 train lines (rc {proc.poll()}): "
                f"{(tmp_path / 'stderr.txt').read_text()[-2000:]}"
            )
    finally:
        if proc.poll() is None:
            os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
        err.close()
    assert not (run / "trainer.pt").exists()
    assert runs.state_of(run) == "crashed"
    assert main(["train", "--resume", str(run), "train.steps=6", "train.ckpt_every=6"]) == 0
    lines = list(runs.iter_metrics(run / "metrics.jsonl"))
    assert not _duplicates(run)
    assert [r["step"] for r in lines if r["kind"] == "train"] == [2, 4, 6]
    assert [r["kind"] for r in lines].count("info") == 1


def test_run_names_stay_inside_the_recordings_root(tiny_maze, tmp_path, capsys):
    root = tmp_path / "root"
    root.mkdir()
    for name in ("../x", "a/b", "..", ".hidden", "/abs"):
        assert main(_train_args(tiny_maze, root, "train.steps=2", f"run.name={name}")) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "run.name" in err[0], err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["root"] and not any(root.iterdir())
    # a ROOT/NAME symlink that leads out of the root is refused too
    (root / "out").symlink_to(tmp_path / "elsewhere")
    with pytest.raises(ValueError, match="leads outside"):
        runs.run_path(root, "out")

"""Writing a run folder (radt/runs/rundir.py lists its files): create it, hold its lock, keep its status.

One process writes a run at a time (`Writer`): it holds an exclusive flock on writer.lock, which the OS
releases when the process ends however it ends (kill -9 included), so a lock is never stale; a second
writer (a `--resume` of a run that is training) is refused naming the holder's pid and host. While it
writes, a timer thread renews status.json's heartbeat every HEARTBEAT_EVERY_S, whatever the trainer is
doing (a long checkpoint evaluation included). A run whose status says "running" crashed when, on its
own host, nobody holds its lock (or, for a folder without one, its pid is gone), and elsewhere (a copied
or shared folder) when its heartbeat is older than HEARTBEAT_STALE_S.
"""

from __future__ import annotations

import fcntl
import json
import os
import socket
import threading
import time
import uuid
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from radt.config import ConfigError, check_run_name
from radt.io import atomic_write, flock_held, git_revision, package_versions, write_json
from radt.runs.rundir import RunDir, iter_metrics, read_json

HEARTBEAT_STALE_S = 120
HEARTBEAT_EVERY_S = 10.0  # a twelfth of the staleness limit: a live run never looks crashed
_STATUS_LOCK = threading.Lock()  # the heartbeat thread and the trainer both rewrite status.json


class RunInUse(FileExistsError):
    """A run another process is writing (it holds the run's writer.lock)."""


def new_run_name(env: str, preset: str, seed: int) -> str:
    stamp = datetime.now().strftime("%Y%m%d-%H%M%S")
    tag = preset or f"{env}-custom"
    return f"{tag}-s{seed}-{stamp}-{uuid.uuid4().hex[:4]}"


def create(root: str | Path, cfg_dict: dict[str, Any], config_yaml: str, name: str = "") -> Path:
    env = cfg_dict["env"]["name"]
    preset = cfg_dict["run"].get("preset", "")
    seed = cfg_dict["train"]["seed"]
    name = name or new_run_name(env, preset, seed)
    run = run_path(root, name)
    rd = RunDir(run)
    if rd.info.exists():
        raise FileExistsError(f"run {run} already exists; use --resume {run} to continue it")
    rd.checkpoints.mkdir(parents=True, exist_ok=True)
    rd.config.write_text(config_yaml)
    write_json(
        rd.info,
        {
            "name": name,
            "env": env,
            "preset": preset,
            "seed": seed,
            "git_revision": git_revision(),
            "versions": package_versions(),
            "host": socket.gethostname(),
            "created": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        },
    )
    return run


def run_path(root: str | Path, name: str) -> Path:
    """ROOT/NAME for a run name, refused (ConfigError) unless it is one folder name directly under root:
    `run.name=../x` or `a/b` would write outside the recordings root or where no listing looks."""
    check_run_name(name)
    run = Path(root) / name
    if run.resolve().parent != Path(root).resolve():  # a symlinked ROOT/NAME pointing elsewhere
        raise ConfigError(f"run.name={name!r}: {run} leads outside {root} (a symlink?); choose another run.name")
    return run


def set_status(run: Path, state: str, **extra) -> None:
    with _STATUS_LOCK:
        old = RunDir(run).read_status()
        if state == "running":
            old.pop("error", None)  # a resumed run is no longer the crash it was
        old.update(extra)
        old.update(state=state, pid=os.getpid(), host=socket.gethostname(), heartbeat=time.time())
        write_json(RunDir(run).status, old)


def beat(run: Path) -> bool:
    """Renew the heartbeat of a run this process is writing; a status another state or process wrote
    (finished, crashed, stopped by a sweep) is left alone. Returns whether it wrote."""
    with _STATUS_LOCK:
        st = read_json(RunDir(run).status)
        if not st or st.get("state") != "running" or st.get("pid") != os.getpid():
            return False
        st["heartbeat"] = time.time()
        write_json(RunDir(run).status, st)
        return True


def state_of(run: Path) -> str:
    """running | finished | crashed | interrupted | new, judged from status.json and, for a run that
    says running, its writer's lock on this host (its heartbeat for another host's run)."""
    st = read_json(RunDir(run).status)
    if st is None:
        return "new"
    if st.get("state") != "running":
        return st.get("state", "unknown")
    if st.get("host", socket.gethostname()) != socket.gethostname():
        # another machine's run (a copied or shared folder): only the heartbeat can tell
        return "running" if time.time() - st.get("heartbeat", 0) < HEARTBEAT_STALE_S else "crashed"
    held = lock_held(Path(run))
    if held is not None:
        return "running" if held else "crashed"
    return "running" if _pid_alive(st.get("pid")) else "crashed"  # a folder from before writer.lock


def lock_held(run: Path) -> bool | None:
    """Whether a process holds RUN/writer.lock (None: the run has no lock file). A shared probe,
    released at once; Writer retries for a moment, so a probe never refuses a real writer."""
    return flock_held(RunDir(run).lock)


def lock_holder(run: Path) -> dict[str, Any]:
    """What the writer wrote into its lock file: pid, host, since (empty when unreadable)."""
    try:
        info = json.loads(RunDir(run).lock.read_text() or "{}")
        return info if isinstance(info, dict) else {}
    except (OSError, ValueError):
        return {}


class Writer:
    """The one writer of a run, for as long as the `with` block lasts:

        with runs.Writer(run_dir, step=0, total_steps=N):   # refused (RunInUse) if another holds it
            ...                                            # status "running", heartbeat on a timer
        # an exception leaves status crashed (interrupted for Ctrl-C) with the error, then goes on up

    The lock is an exclusive flock on RUN/writer.lock: the OS drops it with the process, so a kill -9
    never leaves a run locked. The fd is not inherited by exec'd children (Python's default)."""

    ACQUIRE_TRIES = 20  # x 0.05 s: outlasts a state_of probe holding the lock shared for a moment

    def __init__(self, run: str | Path, every: float = HEARTBEAT_EVERY_S, **status):
        self.run, self.every, self.status = Path(run), float(every), status
        self._fd: int | None = None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.beats = 0  # heartbeat attempts made (written or left alone), for a caller to wait on

    def __enter__(self) -> "Writer":
        fd = os.open(RunDir(self.run).lock, os.O_RDWR | os.O_CREAT, 0o644)
        for i in range(self.ACQUIRE_TRIES):
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                break
            except BlockingIOError:
                if i == self.ACQUIRE_TRIES - 1:
                    os.close(fd)
                    h = lock_holder(self.run)
                    raise RunInUse(
                        f"run {self.run} is being written by pid {h.get('pid', '?')} on host {h.get('host', '?')} "
                        f"(since {h.get('since', '?')}): one writer per run; wait for it to end, or stop that "
                        f"process, then `radt-lab train --resume {self.run}`"
                    ) from None
                time.sleep(0.05)
        self._fd = fd
        me = json.dumps(
            {
                "pid": os.getpid(),
                "host": socket.gethostname(),
                "since": datetime.now(timezone.utc).isoformat(timespec="seconds"),
            }
        )
        os.ftruncate(fd, 0)
        os.pwrite(fd, me.encode(), 0)
        set_status(self.run, "running", **self.status)
        self._thread = threading.Thread(target=self._beat, name=f"heartbeat {self.run.name}", daemon=True)
        self._thread.start()
        return self

    def _beat(self) -> None:
        while not self._stop.wait(self.every):
            try:
                beat(self.run)
            except OSError:  # a full disk or a removed folder: the trainer's own writes will say so
                pass
            self.beats += 1

    def __exit__(self, typ, e, tb) -> bool:
        self._stop.set()
        if self._thread is not None:
            self._thread.join()
        try:
            if e is not None:  # whatever stopped it, the run's status says so; the error goes on up
                st = RunDir(self.run).read_status()
                set_status(
                    self.run,
                    "interrupted" if isinstance(e, KeyboardInterrupt) else "crashed",
                    step=int(st.get("step", 0)),
                    error=repr(e)[:500],
                )
        finally:
            if self._fd is not None:
                os.ftruncate(self._fd, 0)  # nobody writes it now
                os.close(self._fd)  # closing releases the flock
                self._fd = None
        return False


def _pid_alive(pid) -> bool:
    if not pid:
        return False
    try:
        os.kill(int(pid), 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    # a zombie (killed child not yet reaped) is not alive
    try:
        with open(f"/proc/{int(pid)}/stat") as f:
            return f.read().split(") ", 1)[1][0] != "Z"
    except (OSError, IndexError):
        return True


def pause_bar(bar, seconds: float) -> None:
    """Leave `seconds` (a checkpoint evaluation) out of a training bar's rate and ETA: the tqdm bar's
    clocks move past the pause, as tqdm.unpause does (which counts from the last print, and tqdm prints
    only every few steps)."""
    if not bar.disable:
        bar.start_t += seconds
        bar.last_print_t += seconds


class Cadence:
    """When a training loop (RADT's, radt/train.py, and the baselines', radt/baselines/common.py) writes
    a train line, checkpoints and stops, and its clock: `tc` is the config's train section (steps,
    log_every, ckpt_every, max_minutes). Checkpoint evaluations are not training: `paused(seconds, bar)`
    takes them out of the rate of the next train line and of the progress bar's rate and ETA."""

    def __init__(self, tc, wall_before: float = 0.0):
        self.tc, self.wall_before = tc, float(wall_before)
        self.t_start = self.t_window = time.time()
        self.steps_window = 0

    def stepped(self) -> None:
        self.steps_window += 1

    def log_due(self, step: int) -> bool:
        return step % self.tc.log_every == 0 or step == self.tc.steps

    def out_of_time(self) -> bool:
        return bool(self.tc.max_minutes) and time.time() - self.t_start > 60.0 * self.tc.max_minutes

    def checkpoint_due(self, step: int) -> bool:
        """Every ckpt_every steps, at the last step, and at a train.max_minutes stop."""
        return step % self.tc.ckpt_every == 0 or step == self.tc.steps or self.out_of_time()

    def wall_time(self) -> float:
        """Seconds of this run so far, across resumes."""
        return self.wall_before + time.time() - self.t_start

    def window(self) -> tuple[float, int]:
        """(seconds, steps) since the last call: the train line's rate; a new window starts."""
        now = time.time()
        dt, n = max(now - self.t_window, 1e-9), self.steps_window
        self.t_window, self.steps_window = now, 0
        return dt, n

    def paused(self, seconds: float, bar=None) -> None:
        self.t_window += seconds
        if bar is not None:
            pause_bar(bar, seconds)

    def stop_note(self, step: int) -> str:
        return f"train.max_minutes={self.tc.max_minutes:g}: stopping at step {step} of {self.tc.steps}"


def write_chosen(run: Path, evals: list[dict[str, Any]]) -> dict[str, Any] | None:
    """chosen.json after each checkpoint evaluation: the checkpoint the selection rule picks so far."""
    chosen = select_checkpoint(evals)
    write_json(RunDir(run).chosen, chosen)
    return chosen


def finish(run: Path, evals: list[dict[str, Any]], step: int, wall_time: float, **extra) -> dict[str, Any] | None:
    """The end of a training loop: the chosen checkpoint copied to model.pt, the status "finished"."""
    import shutil

    rd = RunDir(run)
    chosen = select_checkpoint(evals)
    if chosen is not None:
        shutil.copyfile(rd.path / chosen["checkpoint"], rd.model)
    set_status(run, "finished", step=step, wall_time=wall_time, chosen=chosen, **extra)
    return chosen


class MetricsLog:
    """Append-only JSONL; on resume, lines past the resumed step are dropped (they will be redone)."""

    def __init__(self, path: Path):
        self.path = Path(path)

    def truncate_after(self, step: int) -> int:
        """Keep the lines up to `step` (a resume redoes what came after; -1 keeps none, for a run that
        starts over); a line a crash cut short is dropped. Returns how many such torn lines were
        dropped. Written atomically."""
        if not self.path.exists():
            return 0
        keep, torn = [], 0
        for ln in self.path.read_text().splitlines():
            if not ln.strip():
                continue
            try:
                rec = json.loads(ln)
            except json.JSONDecodeError:
                torn += 1
                continue
            if int(rec.get("step", 0)) <= step:
                keep.append(ln)
        atomic_write(self.path, lambda f: f.write("".join(k + "\n" for k in keep)), mode="w")
        return torn

    def write(self, record: dict[str, Any]) -> None:
        with open(self.path, "a") as f:
            f.write(json.dumps(record) + "\n")
            f.flush()

    def read(self) -> list[dict[str, Any]]:
        return list(iter_metrics(self.path))


def select_checkpoint(evals: list[dict[str, Any]], sr_tolerance: float = 0.05) -> dict[str, Any] | None:
    """The paper's stopping rule (appendix B.2): among checkpoints whose success rate is within
    `sr_tolerance` of the best success rate, the one with the lowest MNC (ties: higher SR, then the
    earlier step)."""
    if not evals:
        return None
    best_sr = max(e["success_rate"] for e in evals)
    ok = [e for e in evals if e["success_rate"] >= best_sr - sr_tolerance - 1e-12]
    return min(ok, key=lambda e: (e["mnc"], -e["success_rate"], e["step"]))


# The process's CPU time at the previous reading, so each train line's cpu_percent covers its own window.
_CPU_MARK: dict[int, tuple[float, float]] = {}


def system_figures(device: Any = None) -> dict[str, float]:
    """The training process's system figures for a train line: `cpu_percent` (its CPU time over the
    wall time since the previous call, 100 = one core busy, as top counts), `rss_mb` (resident memory),
    and under CUDA `gpu_mem_mb` / `gpu_mem_peak_mb` (torch's allocated memory, now and at its peak)."""
    now, t = time.time(), os.times()
    cpu = t.user + t.system
    last_wall, last_cpu = _CPU_MARK.get(os.getpid(), (now, cpu))
    _CPU_MARK[os.getpid()] = (now, cpu)
    out = {"cpu_percent": 100.0 * (cpu - last_cpu) / (now - last_wall) if now > last_wall else None}
    try:  # Linux: pages resident now (ru_maxrss would be the peak, not the present)
        with open("/proc/self/statm") as f:
            out["rss_mb"] = int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20
    except (OSError, ValueError, IndexError):
        import resource

        out["rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024  # kB on Linux, the peak
    if getattr(device, "type", str(device)).startswith("cuda"):
        import torch

        out["gpu_mem_mb"] = torch.cuda.memory_allocated(device) / 2**20
        out["gpu_mem_peak_mb"] = torch.cuda.max_memory_allocated(device) / 2**20
    return {k: v for k, v in out.items() if v is not None}

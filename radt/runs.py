"""Run directories: everything one experiment made, in one folder that can be copied whole.

    recordings/fetch-small-s0-20261214-031502-3fa2/
      config.yaml          the resolved config (every default filled in)
      run.json             name, env, preset, seed, git revision, package versions, created
      status.json          state (running | finished | crashed), pid, heartbeat, step, wall time
      metrics.jsonl        one JSON object a line: {"kind": "train", "step", "loss", ...} and
                           {"kind": "eval", "step", "mnc", "success_rate", ...} per checkpoint
      checkpoints/step-000500.pt ...   model checkpoints (radt.policy format)
      trainer.pt           the latest trainer state (optimiser, RNG, data order) for --resume
      chosen.json          the checkpoint the selection rule picked, with its metrics
      eval/                `radt-lab eval` results for this run
      *.rrd, *.mcap        recordings

A run whose status says "running" but whose process is gone (and whose heartbeat is stale) crashed.
"""

from __future__ import annotations

import json
import os
import socket
import time
import uuid
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, Iterator

from radt.io import git_revision, package_versions, write_json

HEARTBEAT_STALE_S = 120


def new_run_name(env: str, preset: str, seed: int) -> str:
    stamp = datetime.now().strftime("%Y%m%d-%H%M%S")
    tag = preset or f"{env}-custom"
    return f"{tag}-s{seed}-{stamp}-{uuid.uuid4().hex[:4]}"


def create(root: str | Path, cfg_dict: dict[str, Any], config_yaml: str, name: str = "") -> Path:
    env = cfg_dict["env"]["name"]
    preset = cfg_dict["run"].get("preset", "")
    seed = cfg_dict["train"]["seed"]
    name = name or new_run_name(env, preset, seed)
    run = Path(root) / name
    if (run / "run.json").exists():
        raise FileExistsError(f"run {run} already exists; use --resume {run} to continue it")
    (run / "checkpoints").mkdir(parents=True, exist_ok=True)
    (run / "config.yaml").write_text(config_yaml)
    write_json(run / "run.json", {
        "name": name,
        "env": env,
        "preset": preset,
        "seed": seed,
        "git_revision": git_revision(),
        "versions": package_versions(),
        "host": socket.gethostname(),
        "created": datetime.now(timezone.utc).isoformat(timespec="seconds"),
    })
    return run


def set_status(run: Path, state: str, **extra) -> None:
    old = read_json(run / "status.json") or {}
    old.update(extra)
    old.update(state=state, pid=os.getpid(), host=socket.gethostname(), heartbeat=time.time())
    write_json(run / "status.json", old)


def read_json(path: Path) -> dict[str, Any] | None:
    try:
        return json.loads(Path(path).read_text())
    except (FileNotFoundError, json.JSONDecodeError):
        return None


def state_of(run: Path) -> str:
    """running | finished | crashed | new, judged from status.json and whether its pid lives."""
    st = read_json(Path(run) / "status.json")
    if st is None:
        return "new"
    if st.get("state") != "running":
        return st.get("state", "unknown")
    if st.get("host", socket.gethostname()) != socket.gethostname():
        # another machine's run (a copied folder): only the heartbeat can tell
        return "running" if time.time() - st.get("heartbeat", 0) < HEARTBEAT_STALE_S else "crashed"
    return "running" if _pid_alive(st.get("pid")) else "crashed"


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


class MetricsLog:
    """Append-only JSONL; on resume, lines past the resumed step are dropped (they will be redone)."""

    def __init__(self, path: Path):
        self.path = Path(path)

    def truncate_after(self, step: int) -> int:
        """Keep the lines up to `step` (a resume redoes what came after); a line a crash cut short is
        dropped. Returns how many such torn lines were dropped. Written atomically."""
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
        from radt.io import atomic_write

        atomic_write(self.path, lambda f: f.write("".join(k + "\n" for k in keep)), mode="w")
        return torn

    def write(self, record: dict[str, Any]) -> None:
        with open(self.path, "a") as f:
            f.write(json.dumps(record) + "\n")
            f.flush()

    def read(self) -> list[dict[str, Any]]:
        return list(iter_metrics(self.path))


def iter_metrics(path: Path) -> Iterator[dict[str, Any]]:
    if not Path(path).exists():
        return
    for line in Path(path).read_text().splitlines():
        try:
            yield json.loads(line)
        except json.JSONDecodeError:
            continue  # a line cut by a crash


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

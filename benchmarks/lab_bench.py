"""Lab latency: from a drag's end to the new rollout path reaching the browser, fetch and maze, CPU.

Counterfactuals on, as the lab opens (every rollout beside the same start and seed under the other
z and under the goal alone, in one batch); the same drags with them off give the latency they add.

A headless viser client (tests/lab/viser_client.py) drags the goal gizmo over the websocket, as the
page does, and times DragEnd sent -> the message updating /rollout/path0 received. The server-side
part (DragEnd handled -> path queued) is reported too. The policy is the one the lab ships:
radt/checkpoints/<env>/model.pt where it exists, else a RADT with random weights at the size of the
env's small preset (configs/<env>-small.yaml, what the shipped model is trained from); latency does
not depend on what the weights are. `--paper` times the paper's sizes instead (fetch 4x4x256, maze
6x6x384, appendix). Goals alternate between two points so that every drag is a real change.

    .venv/bin/python -m benchmarks.lab_bench [--quick] [--paper] [--env fetch]
"""

from __future__ import annotations

import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
PAPER_MODEL = {
    "fetch": dict(n_layer=4, n_head=4, embed_dim=256, adelta=2.0),
    "maze": dict(n_layer=6, n_head=6, embed_dim=384, adelta=1.0),
}
FETCH_TARGET_MS, MAZE_TARGET_MS = 150, 300  # drag end -> path p95, one tab, counterfactuals on (issue 23)
GOALS = {"fetch": [(1.30, 0.62, 0.58), (1.45, 0.92, 0.50)], "maze": [(1.0, -1.0, 0.1), (-1.0, -1.0, 0.1)]}


def _checkpoint(env: str, path: Path, paper: bool = False) -> tuple[Path, str]:
    """(checkpoint to serve, what it is): the shipped one, else random weights at the preset's size."""
    import torch

    from lab.app import default_checkpoint
    from radt.config import Config, ModelConfig, load
    from radt.envs import spec
    from radt.model import RADT
    from radt.policy import checkpoint_dict

    if not paper and default_checkpoint(env).is_file():
        return default_checkpoint(env), f"shipped {default_checkpoint(env).relative_to(ROOT)}"
    torch.manual_seed(0)
    sp = spec(env)
    if paper:
        cfg = Config()
        cfg.env.name = env
        cfg.model = ModelConfig(**PAPER_MODEL[env])
        what = "paper size"
    else:
        cfg = load(ROOT / "configs" / f"{env}-small.yaml")
        what = f"configs/{env}-small.yaml size"
    m = cfg.model
    max_len = min(sp.max_episode_steps, m.max_timestep)
    model = RADT(m, sp.state_dim, sp.action_dim, sp.discrete, max_len=max_len, box_dims=sp.box_dims)
    torch.save(checkpoint_dict(model, cfg, env, step=0), path)
    return path, f"random weights, {what} ({m.n_layer} layers, {m.n_head} heads, {m.embed_dim} wide)"


def _pcts(xs) -> dict:
    xs = np.asarray(xs) * 1000
    return {"p50_ms": float(np.percentile(xs, 50)), "p95_ms": float(np.percentile(xs, 95)), "n": int(len(xs))}


def _drag_loop(client, s, env: str, drags: int, wire: list, offset: int = 0) -> None:
    """`drags` + 1 drags of one tab's goal, each waiting for its new path (the first is not counted)."""
    owner = str(s.client.client_id)
    goals = GOALS[env]
    for i in range(drags + 1):
        gen = s.worker.generation
        goal = np.asarray(goals[(i + offset) % 2], float)
        goal[:2] += 0.02 * (offset % 4)  # tabs prompt different goals
        client.send("TransformControlsDragStartMessage", name="/task/goal", owner=owner)
        client.send(
            "TransformControlsUpdateMessage",
            name="/task/goal",
            wxyz=(1.0, 0, 0, 0),
            position=tuple(float(v) for v in goal),
            owner=owner,
        )
        t0 = time.perf_counter()
        client.send("TransformControlsDragEndMessage", name="/task/goal", owner=owner)
        end = time.monotonic() + 60
        while time.monotonic() < end:
            # the path node exists after the first rollout: a new path is an update of its points.
            # Blocks until messages come (no polling: these clients share the server's process)
            got = client.wait_received(
                "SceneNodeUpdateMessage", "/rollout/path0", since=t0, where=lambda m: "points" in m.get("updates", {})
            )
            if got and s.worker.finished > gen:
                if i:
                    wire.append(min(m["_received"] for m in got) - t0)
                break
            if got:  # the path is in, its generation not yet marked finished (a few ms)
                time.sleep(0.002)
        else:
            raise RuntimeError(f"{env}: no new path 60 s after drag {i}")


def drag_latency(
    env: str, drags: int, tmp: Path, paper: bool = False, clients: int = 1, counterfactuals: bool = True
) -> dict:
    """Drag end -> new path received, with `clients` tabs dragging at once (each waits for its own path);
    `counterfactuals`: the tabs' Counterfactuals box (on by default in the lab)."""
    import threading

    sys.path.insert(0, str(ROOT / "tests" / "lab"))
    from viser_client import FakeViserClient

    from lab.app import LabServer

    ckpt, model = _checkpoint(env, tmp / f"{env}.pt", paper)
    lab = LabServer(env, checkpoint=ckpt, port=0, recordings_root=tmp)
    try:
        conns = [FakeViserClient(lab.port) for _ in range(clients)]
        sessions = lab.wait_for_session(clients, timeout=60)
        for s in sessions:
            s.wait(1, 120)
            s.gui.counterfactual_box.value = counterfactuals  # read by every rollout the drags ask for
        wire: list[float] = []
        errors: list[BaseException] = []

        def tab(k, c, s):
            try:
                _drag_loop(c, s, env, drags, wire, k)
            except BaseException as e:  # noqa: BLE001 - said below, not lost in the thread
                errors.append(e)

        threads = [threading.Thread(target=tab, args=(k, c, s)) for k, (c, s) in enumerate(zip(conns, sessions))]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        if errors:
            raise errors[0]
        for c in conns:
            c.close()
        server = [t["latency_s"] for s in sessions for t in s.timings[-drags:]]
        return {
            "wire": _pcts(wire),
            "server": _pcts(server),
            "steps": int(sessions[0].result.lengths[0]),
            "model": model,
            "max_batch": max(lab.scheduler.batches, default=0),
            "restarts": lab.scheduler.restarts,
        }
    finally:
        lab.stop()


def run(quick: bool = False, paper: bool = False, envs=("fetch", "maze")) -> dict:
    drags = 5 if quick else 30
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        for env in envs:
            r = drag_latency(env, drags, Path(tmp), paper)
            out[f"{env}_model"] = r["model"]
            out[f"{env}_p50_ms"] = round(r["wire"]["p50_ms"], 1)
            out[f"{env}_p95_ms"] = round(r["wire"]["p95_ms"], 1)
            out[f"{env}_server_p95_ms"] = round(r["server"]["p95_ms"], 1)
            out[f"{env}_rollout_steps"] = r["steps"]
            out[f"{env}_drags"] = r["wire"]["n"]
            # the same drags without the counterfactuals: what showing them costs
            off = drag_latency(env, drags, Path(tmp), paper, counterfactuals=False)
            out[f"{env}_no_counterfactuals_p50_ms"] = round(off["wire"]["p50_ms"], 1)
            out[f"{env}_no_counterfactuals_p95_ms"] = round(off["wire"]["p95_ms"], 1)
            out[f"{env}_counterfactuals_add_p50_ms"] = round(r["wire"]["p50_ms"] - off["wire"]["p50_ms"], 1)
        # eight tabs dragging at once (the scheduler batches their forward passes), beside one tab
        if env == "maze" or len(envs) == 1:
            r8 = drag_latency(env, max(3, drags // 3), Path(tmp), paper, clients=8)
            out[f"{env}_8clients_p95_ms"] = round(r8["wire"]["p95_ms"], 1)
            out[f"{env}_8clients_max_batch"] = r8["max_batch"]
            out[f"{env}_8clients_restarts"] = r8["restarts"]  # batches restarted to take in a newcomer
            out[f"{env}_8_vs_1_p95"] = round(r8["wire"]["p95_ms"] / max(out[f"{env}_p95_ms"], 1e-9), 2)
    if "fetch_p95_ms" in out:
        out["fetch_target_met"] = out["fetch_p95_ms"] < FETCH_TARGET_MS
    if "maze_p95_ms" in out:
        out["maze_target_met"] = out["maze_p95_ms"] < MAZE_TARGET_MS
    if "maze_8_vs_1_p95" in out:
        out["maze_8clients_target_met"] = out["maze_8_vs_1_p95"] <= 3.0
    out["load_avg_1m"] = round(os.getloadavg()[0], 2)  # shared machines: latency tracks the load
    return out


if __name__ == "__main__":
    import json

    envs = tuple(sys.argv[sys.argv.index("--env") + 1].split(",")) if "--env" in sys.argv else ("fetch", "maze")
    print(json.dumps(run(quick="--quick" in sys.argv, paper="--paper" in sys.argv, envs=envs), indent=2))

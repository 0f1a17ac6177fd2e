"""Relabel throughput: trajectories relabeled per second into the paired dataset, per sampler.

The data is synthetic and needs no simulator: a Fetch-like dataset shaped like the paper's 2M-step
one (40k trajectories x 50 steps, 10-dim states) whose gripper position is a random walk inside
the Fetch state bounds (FetchReach moves the gripper at most 0.05 m per step; random actions give
a walk of steps up to 0.03 m per axis here). `uniform` and `contour` run on it. The limited-region
sampler has no Fetch region, so it runs on maze-shaped (1M steps: 3,333 x 300) and cardio-shaped
(60k steps: 2,000 x 30) random data, as in the paper's datasets. Target: the whole paired Fetch
dataset relabeled with the contour sampler in under 60 s.
"""

from __future__ import annotations

import time
import types

import numpy as np

from radt.config import RelabelConfig
from radt.data.relabel import BatchSampler, relabel_paired
from radt.envs import spec

FETCH_START = np.array([1.342, 0.749, 0.535])  # FetchReach's initial gripper position


def fetch_like(E: int, T: int = 50, seed: int = 0):
    sp = spec("fetch")
    rng = np.random.default_rng(seed)
    lo, hi = sp.state_low[:3], sp.state_high[:3]
    st = np.zeros((E, T + 1, sp.state_dim), np.float32)
    pos = np.broadcast_to(FETCH_START, (E, 3)) + rng.uniform(-0.05, 0.05, (E, 3))
    for t in range(T + 1):  # clip every step so the walk stays in the bounds (a walk, not a clipped sum)
        st[:, t, :3] = pos
        pos = np.clip(pos + rng.uniform(-0.03, 0.03, (E, 3)), lo, hi)
    st[:, :, 3:5] = rng.uniform(-0.02, 0.02, (E, T + 1, 2))
    st[:, 1:, 5:8] = np.diff(st[:, :, :3], axis=1)
    return types.SimpleNamespace(
        states=st, actions=rng.uniform(-1, 1, (E, T, 4)).astype(np.float32), lengths=np.full(E, T, np.int64), spec=sp
    )


def maze_like(E: int, T: int = 300, seed: int = 0):
    sp = spec("maze")
    rng = np.random.default_rng(seed)
    st = np.zeros((E, T + 1, 4), np.float32)
    xy = rng.uniform(-1.4, 1.4, (E, 2))
    for t in range(T + 1):
        st[:, t, :2] = xy
        xy = np.clip(xy + rng.normal(0, 0.03, (E, 2)), -1.45, 1.45)
    return types.SimpleNamespace(
        states=st, actions=rng.uniform(-1, 1, (E, T, 2)).astype(np.float32), lengths=np.full(E, T, np.int64), spec=sp
    )


def cardio_like(E: int, T: int = 30, seed: int = 0):
    sp = spec("cardio")
    rng = np.random.default_rng(seed)
    pool = rng.integers(0, 2, (200, 15))  # a few hundred states recur, as attractors do
    p = 1.0 / np.arange(1, 201)
    st = pool[rng.choice(200, size=(E, T + 1), p=p / p.sum())].astype(np.float32)
    return types.SimpleNamespace(
        states=st, actions=rng.integers(0, 15, (E, T)), lengths=np.full(E, T, np.int64), spec=sp
    )


def _time_paired(ds, cfg) -> dict:
    t0 = time.perf_counter()
    p = relabel_paired(ds, ds.spec, cfg, seed=0)
    s = time.perf_counter() - t0
    E = len(ds.lengths)
    return {
        "s": s,
        "traj_per_s": E / s,
        "z1_pass_one": float(p.z[:E].mean()),
        "fallback_rate": p.fallbacks / E,
        "sampler_fallback_rate": p.sampler_fallbacks / E,
    }


def run(quick: bool = False) -> dict:
    scale = 10 if quick else 1
    out: dict = {}
    fetch = fetch_like(40_000 // scale)
    out["fetch_trajectories"] = len(fetch.lengths)
    for name in ("uniform", "contour"):
        r = _time_paired(fetch, RelabelConfig(sampler=name, w_max=0.16))
        for k, v in r.items():
            out[f"fetch_{name}_{k}"] = v
    out["fetch_contour_paired_under_60s"] = out["fetch_contour_s"] < 60 * (1 if not quick else 1 / scale)
    maze = maze_like(3_333 // scale)
    r = _time_paired(maze, RelabelConfig(sampler="limited", w_max=0.4))
    out.update({f"maze_limited_{k}": v for k, v in r.items()})
    cardio = cardio_like(2_000 // scale)
    r = _time_paired(cardio, RelabelConfig(sampler="limited", random_prefix=True))
    out.update({f"cardio_limited_{k}": v for k, v in r.items()})
    # relabeling inside the batch sampler (OGBench-style): cost of one batch of 128
    bs = BatchSampler(fetch, fetch.spec, RelabelConfig(sampler="contour", mode="per_batch"), seed=0)
    t0 = time.perf_counter()
    bs.sample(128)  # the first batch makes every trajectory's hull once (no random prefix: they never change)
    out["fetch_contour_per_batch_first_s"] = time.perf_counter() - t0
    n = 5 if quick else 20
    t0 = time.perf_counter()
    for _ in range(n):
        bs.sample(128)
    out["fetch_contour_per_batch128_ms"] = (time.perf_counter() - t0) / n * 1e3
    return out


if __name__ == "__main__":
    for k, v in run(quick=True).items():
        print(f"{k:40s} {v}")

"""Collection throughput: the sharded parallel collector against a plain single-env gymnasium loop.

Both collect the same number of FetchReachObstacle steps with uniform random actions in the same run,
so the ratio is measured side by side on the same (shared, noisy) machine. Also: batch sampling
throughput of 128 random trajectories from a 2M-step-shaped dataset.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np


def plain_loop(env_name: str, steps: int, seed: int = 0) -> float:
    """What a user would write first: one env, one process, step until done, reset."""
    import gymnasium as gym

    import radt.envs  # noqa: F401

    env = gym.make(radt.envs.spec(env_name).env_id, terminate_on_success=False)
    rng = np.random.default_rng(seed)
    t0 = time.perf_counter()
    env.reset(seed=seed)
    states = []
    for _ in range(steps):
        obs, _, term, trunc, _ = env.step(rng.uniform(-1, 1, env.action_space.shape).astype(np.float32))
        states.append(obs)
        if term or trunc:
            env.reset()
    return time.perf_counter() - t0


def run(quick: bool = False) -> dict:
    from radt.data.collect import collect
    from radt.data.dataset import Dataset

    steps = 20_000 if quick else 100_000
    t_plain = plain_loop("fetch", steps)
    with tempfile.TemporaryDirectory() as d:
        t0 = time.perf_counter()
        collect("fetch", steps=steps, out=Path(d) / "fetch", workers=2, progress=False)
        t_par = time.perf_counter() - t0
    # batch sampling from an array the shape of the 2M-step Fetch dataset (40k x 51 x 10)
    E = 40_000
    with tempfile.TemporaryDirectory() as d:
        rng = np.random.default_rng(0)
        ds = Dataset(
            states=rng.normal(size=(E, 51, 10)).astype(np.float32),
            actions=rng.uniform(-1, 1, (E, 50, 4)).astype(np.float32),
            lengths=np.full(E, 50),
            terminations=np.zeros((E, 50), bool),
            truncations=np.zeros((E, 50), bool),
            meta={"env": "fetch"},
        )
        ds.save(Path(d) / "big")
        t0 = time.perf_counter()
        big = Dataset.load(Path(d) / "big")
        t_load = time.perf_counter() - t0
        n = 200
        t0 = time.perf_counter()
        for _ in range(n):
            idx = rng.integers(0, E, 128)
            _ = (np.asarray(big.states[idx]), np.asarray(big.actions[idx]))
        t_batch = (time.perf_counter() - t0) / n
    return {
        "steps": steps,
        "plain_steps_per_s": steps / t_plain,
        "parallel_steps_per_s": steps / t_par,
        "speedup": t_plain / t_par,
        "load_2m_dataset_s": t_load,
        "batch128_ms": t_batch * 1e3,
    }


if __name__ == "__main__":
    print(run(quick=True))

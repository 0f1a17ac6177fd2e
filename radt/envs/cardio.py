"""Cardiogenesis's registry entry (the env itself: cardiogenesis.py, built only when made)."""

from __future__ import annotations

import numpy as np

from radt.envs import Drawing, EnvEntry, ReachAvoidSpec, register

SPEC = ReachAvoidSpec(
    name="cardio",
    env_id="radt/CardiogenesisCellReprogramming-v0",
    state_dim=15,
    action_dim=15,
    discrete=True,
    state_low=np.zeros(15, np.float32),
    state_high=np.ones(15, np.float32),
    box_dims=tuple(range(15)),
    max_episode_steps=30,
    env_kwargs_keys=("goal",),
    default_steps=60_000,
    success_distance=0.0,
    limited_region="frequent_states",
)

ENTRY = register(
    EnvEntry(
        spec=SPEC,
        entry_point="radt.envs.cardiogenesis:CardiogenesisEnv",
        collection="walk",  # appendix C.2: one random walk, split into 30-step trajectories
        paper_sampler="limited",  # the most frequent states
        protocol="visitation",  # section 4.3's protocol, not the zero-shot suites
        drawing=Drawing(view="genes", dims=()),
    )
)

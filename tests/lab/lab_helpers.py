"""Small pieces the lab tests share: tiny real checkpoints and a scripted stand-in policy."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest


def make_checkpoint(env: str, path: Path, seed: int = 0, z_guidance: float = 0.0, action_gain: float = 1.0) -> Path:
    """A real radt checkpoint of a tiny RADT with random weights (what the lab loads in production)."""
    import torch

    from radt.config import Config, ModelConfig
    from radt.envs import spec
    from radt.model import RADT
    from radt.policy import checkpoint_dict

    torch.manual_seed(seed)
    sp = spec(env)
    cfg = Config()
    cfg.env.name = env
    cfg.model = ModelConfig(
        n_layer=2, n_head=2, embed_dim=16, adelta=1.0, z_guidance=z_guidance, action_gain=action_gain
    )
    model = RADT(cfg.model, sp.state_dim, sp.action_dim, sp.discrete, max_len=sp.max_episode_steps)
    torch.save(checkpoint_dict(model, cfg, env, step=0), path)
    return path


@pytest.fixture(scope="session")
def checkpoints(tmp_path_factory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("checkpoints")
    return {env: make_checkpoint(env, root / f"{env}.pt") for env in ("fetch", "maze", "cardio")}


class GoalSeeker:
    """The Policy interface, scripted: steer the agent's position straight at the goal's (fetch,
    maze). Its attention puts all prompt weight on `goal`, so tests can check the extraction."""

    def __init__(self, spec, gain: float = 10.0):
        self.spec, self.gain, self.adelta = spec, gain, 0.0
        self.resets = []

    def reset(self, goal, boxes, box_mask=None, z=1):
        self.goal = np.asarray(goal, np.float32)
        self.resets.append((self.goal.copy(), np.asarray(boxes).copy(), np.asarray(box_mask).copy(), z))
        self.t = 0

    def act(self, states, return_attention=False):
        k = len(self.spec.box_dims)
        d = self.goal[:, :k] - np.asarray(states)[:, :k]
        a = np.zeros((len(states), self.spec.action_dim), np.float32)
        a[:, :k] = np.clip(self.gain * d, -1, 1)
        n_boxes = 1  # the tests give one box (or the masked free box)
        tokens = ["z", "i_b"] + [f"box[{i}]" for i in range(n_boxes)] + ["i_g", "goal", "e"]
        tokens += [f"{x}_{t}" for t in range(self.t) for x in ("s", "a")] + [f"s_{self.t}"]
        self.t += 1
        if not return_attention:
            return a
        att = np.zeros((1, len(states), 1, len(tokens)), np.float32)
        att[..., tokens.index("goal")] = 0.75
        att[..., -1] = 0.25
        return a, {"attention": att, "tokens": tokens}


def wait_until(cond, timeout: float = 60.0, what: str = "condition"):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        v = cond()
        if v:
            return v
        time.sleep(0.02)
    raise AssertionError(f"timed out after {timeout} s waiting for {what}")

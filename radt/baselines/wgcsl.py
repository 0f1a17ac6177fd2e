"""WGCSL: Weighted Goal-Conditioned Supervised Learning (Yang et al., ICLR 2022), the paper's
goal-only baseline (section 4; it reads the regions in its state but is never told to avoid them).

    run_dir = train(load("configs/baselines/wgcsl-maze.yaml", ["train.steps=2000"]))

Goal-conditioned behaviour cloning on hindsight goals, each sample weighted by three terms:

    w = gamma ** h                        discount relabelling weight: h = t' - t, the goal's distance
      * clip(exp(A), 0, adv_clip)         exp-advantage weight, A = r + gamma V(s', g) - V(s, g)
      * (1 if A >= q else baw_floor)      best-advantage filter: q, the running percentile of recent A

    actor loss  = mean_i w_i || pi(s_i, g_i) - a_i ||^2
    critic loss = mean_i (Q(s_i, g_i, a_i) - clip(r_i + gamma Q'(s'_i, g_i, pi'(s'_i, g_i)), 0, 1/(1-gamma)))^2

with V(s, g) = Q'(s, g, pi'(s, g)) from the target networks, 0/1 rewards (reached the goal at s'), and
goals relabelled to future states of the same episode (task.BaselineData.sample, HER's `future`).
The percentile rises by `baw_delta` per update up to `baw_max` over a FIFO of the last `baw_queue`
advantages, as the official code (YangRui2015/AWGCSL, `gamma_exp_adv_clip10_baw`) does; there, a
sample below it is down-weighted to 0.05 rather than dropped, which `baw_floor` keeps (0 drops it).
Cao et al.'s PyTorch port (the paper's source of baselines) leaves the filter out; `baw_floor=1` does.

The whole loop is `train` below: data, networks, one update, checkpoints evaluated by radt.evaluate,
radt's checkpoint selection rule.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field
from typing import ClassVar
from pathlib import Path

import numpy as np
import torch

from radt.baselines.common import BaselineConfig, load_config, train_file, train_run
from radt.baselines.nets import Actor, Critic, polyak
from radt.config import ConfigError

ALGO = "wgcsl"


@dataclass
class WGCSLSection:
    gamma: float = 0.98  # paper appendix C (1 - 1/T for FetchReach's T = 50)
    hidden: int = 256  # 3 x 256 MLPs (paper appendix C)
    layers: int = 3
    lr_actor: float = 5e-4  # Cao's and the official code's
    lr_critic: float = 5e-4
    polyak: float = 0.95  # Cao's: target <- 0.95 target + 0.05 online
    adv_clip: float = 10.0  # clip(exp(A), 0, 10): the official `exp_adv_clip10`
    baw_max: float = 80.0  # the best-advantage percentile's ceiling (official 80)
    baw_delta: float = 0.15  # its rise per update (official FetchReach 0.15)
    baw_queue: int = 50_000  # advantages kept for the percentile (official 50k)
    baw_floor: float = 0.05  # weight below the percentile (official 0.05; 0 drops the sample)

    def check(self) -> None:
        if not 0 < self.gamma < 1:
            raise ConfigError(f"wgcsl.gamma: expected 0 < gamma < 1, got {self.gamma!r}")
        if not 0 <= self.polyak < 1:
            raise ConfigError(f"wgcsl.polyak: expected 0 <= polyak < 1, got {self.polyak!r}")
        if not 0 <= self.baw_max <= 100 or self.baw_delta < 0:
            raise ConfigError(
                f"wgcsl.baw_max / baw_delta: expected a percentile in [0, 100] and a rise >= 0, got "
                f"{self.baw_max!r} / {self.baw_delta!r}"
            )
        if not 0 <= self.baw_floor <= 1 or self.adv_clip <= 0:
            raise ConfigError(
                f"wgcsl.baw_floor / adv_clip: expected a floor in [0, 1] and a clip > 0, got "
                f"{self.baw_floor!r} / {self.adv_clip!r}"
            )
        if self.hidden < 1 or self.layers < 1 or self.baw_queue < 1 or self.lr_actor <= 0 or self.lr_critic <= 0:
            raise ConfigError("wgcsl.hidden, layers, baw_queue: expected >= 1 and lr_actor, lr_critic > 0")


@dataclass
class Config(BaselineConfig):
    ALGO: ClassVar[str] = ALGO
    algo: str = ALGO
    wgcsl: WGCSLSection = field(default_factory=WGCSLSection)


def load(path: str | Path | None = None, overrides=()) -> Config:
    return load_config(Config, path, overrides)


# -- the weights: the heart of WGCSL ---------------------------------------------------------------


class BestAdvantageFilter:
    """The running percentile threshold of the best-advantage weight: a FIFO of recent advantages, and
    a percentile that starts at 0 and rises by `delta` per batch up to `max_pct`."""

    def __init__(self, size: int = 50_000, delta: float = 0.15, max_pct: float = 80.0):
        self.buf = np.zeros(int(size), np.float64)  # a ring: the newest `size` advantages
        self.n, self.head = 0, 0
        self.delta, self.max_pct, self.pct = float(delta), float(max_pct), 0.0

    def threshold(self, adv: np.ndarray) -> float:
        """Push this batch's advantages, step the percentile, return the threshold for this batch."""
        adv = np.asarray(adv, np.float64).ravel()[-len(self.buf) :]
        idx = (self.head + np.arange(len(adv))) % len(self.buf)
        self.buf[idx] = adv
        self.head, self.n = (self.head + len(adv)) % len(self.buf), min(self.n + len(adv), len(self.buf))
        self.pct = min(self.pct + self.delta, self.max_pct)
        return float(np.percentile(self.buf[: self.n], self.pct))


def weights(
    adv: np.ndarray, offset: np.ndarray, gamma: float, threshold: float, adv_clip: float = 10.0, floor: float = 0.05
) -> np.ndarray:
    """gamma ** offset * clip(exp(adv), 0, adv_clip) * (1 if adv >= threshold else floor), per sample."""
    adv, offset = np.asarray(adv, np.float64), np.asarray(offset, np.float64)
    w = gamma**offset * np.clip(np.exp(np.minimum(adv, 50.0)), 0.0, adv_clip)
    return (w * np.where(adv >= threshold, 1.0, floor)).astype(np.float32)


class WGCSL:
    """The networks and one update. `update(batch)` takes BaselineData.sample's dict."""

    def __init__(self, obs_dim: int, goal_dim: int, action_dim: int, cfg: WGCSLSection):
        self.cfg = cfg
        self.actor = Actor(obs_dim, goal_dim, action_dim, cfg.hidden, cfg.layers)
        self.critic = Critic(obs_dim, goal_dim, action_dim, cfg.hidden, cfg.layers)
        self.actor_targ, self.critic_targ = copy.deepcopy(self.actor), copy.deepcopy(self.critic)
        self.opt_actor = torch.optim.Adam(self.actor.parameters(), lr=cfg.lr_actor)
        self.opt_critic = torch.optim.Adam(self.critic.parameters(), lr=cfg.lr_critic)
        self.baw = BestAdvantageFilter(cfg.baw_queue, cfg.baw_delta, cfg.baw_max)
        self.nets = (self.actor, self.critic)

    def extra_state(self) -> dict[str, dict]:
        """The checkpoint's `extra`: the critic."""
        return {"critic": self.critic.state_dict()}

    @staticmethod
    def progress(parts: dict[str, float]) -> dict[str, float]:
        return {"actor": parts["actor_loss"], "critic": parts["critic_loss"]}

    def set_normalizers(self, obs_mean, obs_std, goal_mean, goal_std) -> None:
        for net in (self.actor, self.critic, self.actor_targ, self.critic_targ):
            net.obs_norm.set(obs_mean, obs_std)
            net.goal_norm.set(goal_mean, goal_std)

    def actor_loss(
        self, o: torch.Tensor, g: torch.Tensor, a: torch.Tensor, w: torch.Tensor
    ) -> tuple[torch.Tensor, dict[str, float]]:
        """The weighted regression mean_i w_i ||pi(s_i, g_i) - a_i||^2 and its extra train-line figures
        (none). One method so that an algorithm built on WGCSL (RbSL's goal actor) changes only this."""
        return (w * ((self.actor(o, g) - a) ** 2).sum(-1)).mean(), {}

    def update(self, batch: dict[str, np.ndarray]) -> dict[str, float]:
        c = self.cfg
        b = {
            k: torch.from_numpy(np.ascontiguousarray(batch[k])) for k in ("obs", "next_obs", "goal", "action", "reward")
        }
        o, o2, g, a, r = b["obs"], b["next_obs"], b["goal"], b["action"], b["reward"]
        with torch.no_grad():
            v_next = self.critic_targ(o2, g, self.actor_targ(o2, g))
            target = (r + c.gamma * v_next).clamp(0.0, 1.0 / (1.0 - c.gamma))
            adv = (r + c.gamma * v_next - self.critic_targ(o, g, self.actor_targ(o, g))).numpy()
        critic_loss = ((self.critic(o, g, a) - target) ** 2).mean()
        self.opt_critic.zero_grad(set_to_none=True)
        critic_loss.backward()
        self.opt_critic.step()

        thr = self.baw.threshold(adv)
        w = torch.from_numpy(weights(adv, batch["offset"], c.gamma, thr, c.adv_clip, c.baw_floor))
        actor_loss, actor_parts = self.actor_loss(o, g, a, w)
        self.opt_actor.zero_grad(set_to_none=True)
        actor_loss.backward()
        self.opt_actor.step()

        polyak(self.actor_targ, self.actor, c.polyak)
        polyak(self.critic_targ, self.critic, c.polyak)
        kept = float((adv >= thr).mean())
        return {
            "loss": actor_loss.item(),
            "actor_loss": actor_loss.item(),
            "critic_loss": critic_loss.item(),
            "q_mean": float(target.mean()),
            "adv_mean": float(adv.mean()),
            "baw_threshold": thr,
            "baw_percentile": self.baw.pct,
            "baw_kept": kept,
            "weight_mean": float(w.mean()),
            **actor_parts,
        }


# -- training ------------------------------------------------------------------------------------


def train(cfg: Config, progress: bool = True) -> Path:
    """Train WGCSL on cfg.data.path for cfg.train.steps updates (common.train_run's loop);
    returns the run directory."""
    return train_run(
        cfg, ALGO, lambda task, action_dim, data: WGCSL(task.state_dim, task.goal_dim, action_dim, cfg.wgcsl), progress
    )


def run(config: str | Path | None, overrides=(), progress: bool = True) -> Path:
    """CLI entry: `radt-lab baseline train wgcsl --env maze [key=value ...]`."""
    return train_file(load, train, config, overrides, progress)

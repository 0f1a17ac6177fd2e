"""AM-Lag: Actionable Models (Chebotar et al. 2021) with a Lagrangian cost constraint (Stooke et al.
2020), as Cao et al. (2024) build it and the paper compares against (section 4, appendix C.1).

    run_dir = train(load("configs/baselines/amlag-maze.yaml", ["train.steps=2000"]))

Three networks and one multiplier, on goals relabelled to future states of the same episode
(task.BaselineData.sample, HER's `future`; random-policy data has no commanded goal, so every goal is
a hindsight one):

    goal critic  Q(s, a, g) in [0, 1]: Actionable Models' target, reaching the goal is terminal,
                 y  = r + (1 - r) gamma Q'(s', pi'(s', g), g)            (r = 1: s' reached g)
                 plus the conservative term on negative actions: K uniform random actions per state,
                 one drawn with probability softmax(Q(s, a_k, g)) (the hardest), regressed to 0
                 loss = mean (Q(s, a, g) - y)^2 + neg_weight * mean Q(s, a_neg, g)^2
    cost critic  Qc(s, a, g) >= 0, the discounted 0/1 cost until the goal is reached,
                 yc = c + (1 - r) gamma Qc'(s', pi'(s', g), g), clipped to [0, 1/(1 - gamma)]
    actor        pi(s, g) maximising Q - lambda Qc:  loss = mean(-Q(s, pi, g) + lambda Qc(s, pi, g))
                 (+ bc_weight mean ||pi - a||^2, ours and off by default: a diagnostic, see AMLagSection)
    multiplier   lambda >= 0 by projected dual ascent on the constraint E[Qc(s, pi(s, g), g)] <= d:
                 lambda <- clip(lambda + lambda_lr (mean Qc(s, pi, g) - d), 0, lambda_max)

Differences from Cao's `cactionablemodel_agent.py` (AMlag), on purpose: its multiplier is fixed at
10 (a PID Lagrangian class is there but unused); here it is learned, as the method's name says and the
issue asks. Its rewards are -1/0 with Q clamped to [-50, 0]; here they are Actionable Models' 0/1
with terminal goals, the harness's rewards. Its goals are relabelled half the time (the rest keep
the data's goal); ours has no data goal. Actionable Models' goal chaining and CEM maximisation are
left out: the target action is the target actor's, as in Cao's port.

The loop is `train` below, the same shape as wgcsl.py's: checkpoints evaluated by radt.evaluate,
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
from radt.baselines.nets import Actor, Critic, frozen, polyak
from radt.config import ConfigError

ALGO = "amlag"


@dataclass
class AMLagSection:
    gamma: float = 0.98  # paper appendix C
    hidden: int = 256  # 3 x 256 MLPs (paper appendix C)
    layers: int = 3
    lr_actor: float = 1e-3  # Cao's AMlag uses 1e-3 (the other baselines 5e-4)
    lr_critic: float = 1e-3  # both critics
    polyak: float = 0.95  # Cao's
    n_negatives: int = 10  # uniform random actions per state (Cao's 10)
    neg_weight: float = 1.0  # weight of the conservative term
    cost_limit: float = 3.18  # d, in discounted-cost units: Cao's q_thres = 5 (1 - gamma^50) / (1 - gamma) / 50
    lambda_init: float = 1.0
    lambda_lr: float = 5e-3  # dual ascent step per update
    lambda_max: float = 100.0  # the projection's ceiling (Cao's fixed multiplier is 10)
    # Ours, not Cao's (0 = the paper's baseline): a behaviour-cloning term on the relabelled batch,
    # bc_weight * mean ||pi(s, g) - a||^2, TD3+BC's anchor. A diagnostic of the maze collapse: on our
    # maze data the actor follows a flat Q into a saturated constant action (REPRODUCTION.md).
    bc_weight: float = 0.0

    def check(self) -> None:
        if not 0 < self.gamma < 1:
            raise ConfigError(f"amlag.gamma: expected 0 < gamma < 1, got {self.gamma!r}")
        if not 0 <= self.polyak < 1:
            raise ConfigError(f"amlag.polyak: expected 0 <= polyak < 1, got {self.polyak!r}")
        if self.hidden < 1 or self.layers < 1 or self.n_negatives < 1:
            raise ConfigError(
                f"amlag.hidden / layers / n_negatives: expected integers >= 1, got {self.hidden!r} / "
                f"{self.layers!r} / {self.n_negatives!r}"
            )
        if not (np.isfinite(self.bc_weight) and self.bc_weight >= 0):
            raise ConfigError(f"amlag.bc_weight: expected a finite number >= 0, got {self.bc_weight!r}")
        if self.lr_actor <= 0 or self.lr_critic <= 0 or self.lambda_lr < 0 or self.neg_weight < 0:
            raise ConfigError(
                f"amlag.lr_actor / lr_critic: expected > 0, lambda_lr / neg_weight: expected >= 0; got "
                f"{self.lr_actor!r} / {self.lr_critic!r} / {self.lambda_lr!r} / {self.neg_weight!r}"
            )
        if not np.isfinite(self.cost_limit) or self.cost_limit < 0:
            raise ConfigError(
                f"amlag.cost_limit: expected a finite number >= 0 (discounted cost), got {self.cost_limit!r}"
            )
        if not 0 <= self.lambda_init <= self.lambda_max:
            raise ConfigError(
                f"amlag.lambda_init / lambda_max: expected 0 <= lambda_init <= lambda_max, got "
                f"{self.lambda_init!r} / {self.lambda_max!r}"
            )


@dataclass
class Config(BaselineConfig):
    ALGO: ClassVar[str] = ALGO
    algo: str = ALGO
    amlag: AMLagSection = field(default_factory=AMLagSection)


def load(path: str | Path | None = None, overrides=()) -> Config:
    return load_config(Config, path, overrides)


# -- the targets and the multiplier: the heart of AM-Lag ------------------------------------------


def goal_target(reward: torch.Tensor, q_next: torch.Tensor, gamma: float) -> torch.Tensor:
    """Actionable Models' relabelled target: 1 where s' reached the goal (terminal), else gamma Q'(s')."""
    return (reward + (1.0 - reward) * gamma * q_next).clamp(0.0, 1.0)


def cost_target(cost: torch.Tensor, reward: torch.Tensor, qc_next: torch.Tensor, gamma: float) -> torch.Tensor:
    """The discounted 0/1 cost to go, which stops where the goal is reached (the episode ends there)."""
    return (cost + (1.0 - reward) * gamma * qc_next).clamp(0.0, 1.0 / (1.0 - gamma))


def dual_step(lam: float, qc_mean: float, limit: float, lr: float, lam_max: float) -> float:
    """Projected dual ascent: lambda rises while the constraint E[Qc] <= limit is violated, falls while
    it holds, and never leaves [0, lam_max]."""
    return float(np.clip(lam + lr * (qc_mean - limit), 0.0, lam_max))


class AMLag:
    """The networks, the multiplier and one update. `update(batch)` takes BaselineData.sample's dict."""

    def __init__(self, obs_dim: int, goal_dim: int, action_dim: int, cfg: AMLagSection):
        self.cfg, self.action_dim = cfg, action_dim
        self.actor = Actor(obs_dim, goal_dim, action_dim, cfg.hidden, cfg.layers)
        self.critic = Critic(obs_dim, goal_dim, action_dim, cfg.hidden, cfg.layers)
        self.cost_critic = Critic(obs_dim, goal_dim, action_dim, cfg.hidden, cfg.layers)
        self.actor_targ, self.critic_targ, self.cost_targ = (
            copy.deepcopy(n) for n in (self.actor, self.critic, self.cost_critic)
        )
        self.opt_actor = torch.optim.Adam(self.actor.parameters(), lr=cfg.lr_actor)
        self.opt_critic = torch.optim.Adam(self.critic.parameters(), lr=cfg.lr_critic)
        self.opt_cost = torch.optim.Adam(self.cost_critic.parameters(), lr=cfg.lr_critic)
        self.lam = float(cfg.lambda_init)
        self.nets = (self.actor, self.critic, self.cost_critic)

    def progress(self, parts: dict[str, float]) -> dict[str, float]:
        return {"critic": parts["critic_loss"], "qc": parts["qc_pi"], "lam": self.lam}

    def set_normalizers(self, obs_mean, obs_std, goal_mean, goal_std) -> None:
        for net in (self.actor, self.critic, self.cost_critic, self.actor_targ, self.critic_targ, self.cost_targ):
            net.obs_norm.set(obs_mean, obs_std)
            net.goal_norm.set(goal_mean, goal_std)

    def negative_actions(self, o: torch.Tensor, g: torch.Tensor) -> torch.Tensor:
        """One negative action per state: K uniform ones in [-1, 1]^d_a, drawn by softmax(Q)."""
        n, k = len(o), self.cfg.n_negatives
        cand = torch.rand(n, k, self.action_dim) * 2.0 - 1.0
        with torch.no_grad():
            q = self.critic(o.repeat_interleave(k, 0), g.repeat_interleave(k, 0), cand.reshape(n * k, -1)).reshape(n, k)
            pick = torch.multinomial(torch.softmax(q, -1), 1).squeeze(-1)
        return cand[torch.arange(n), pick]

    def update(self, batch: dict[str, np.ndarray]) -> dict[str, float]:
        c = self.cfg
        b = {
            k: torch.from_numpy(np.ascontiguousarray(batch[k]))
            for k in ("obs", "next_obs", "goal", "action", "reward", "cost")
        }
        o, o2, g, a, r, cost = b["obs"], b["next_obs"], b["goal"], b["action"], b["reward"], b["cost"]
        with torch.no_grad():
            a2 = self.actor_targ(o2, g)
            y = goal_target(r, self.critic_targ(o2, g, a2), c.gamma)
            yc = cost_target(cost, r, self.cost_targ(o2, g, a2), c.gamma)

        neg_q = self.critic(o, g, self.negative_actions(o, g))
        td_loss = ((self.critic(o, g, a) - y) ** 2).mean()
        neg_loss = (neg_q**2).mean()
        critic_loss = td_loss + c.neg_weight * neg_loss
        self.opt_critic.zero_grad(set_to_none=True)
        critic_loss.backward()
        self.opt_critic.step()

        cost_loss = ((self.cost_critic(o, g, a) - yc) ** 2).mean()
        self.opt_cost.zero_grad(set_to_none=True)
        cost_loss.backward()
        self.opt_cost.step()

        with frozen(self.critic, self.cost_critic):  # the actor's gradient goes through the critics only
            pi = self.actor(o, g)
            q_pi, qc_pi = self.critic(o, g, pi), self.cost_critic(o, g, pi)
            actor_loss = (-q_pi + self.lam * qc_pi).mean()
            if c.bc_weight:
                actor_loss = actor_loss + c.bc_weight * ((pi - a) ** 2).sum(-1).mean()
            self.opt_actor.zero_grad(set_to_none=True)
            actor_loss.backward()
            self.opt_actor.step()

        qc_mean = float(qc_pi.detach().mean())
        lam_used = self.lam
        self.lam = dual_step(self.lam, qc_mean, c.cost_limit, c.lambda_lr, c.lambda_max)
        polyak(self.actor_targ, self.actor, c.polyak)
        polyak(self.critic_targ, self.critic, c.polyak)
        polyak(self.cost_targ, self.cost_critic, c.polyak)
        return {
            "loss": actor_loss.item(),
            "actor_loss": actor_loss.item(),
            "critic_loss": td_loss.item(),
            "neg_q_loss": neg_loss.item(),
            "cost_critic_loss": cost_loss.item(),
            "q_pi": float(q_pi.detach().mean()),
            "qc_pi": qc_mean,
            "q_target_mean": float(y.mean()),
            "lambda": lam_used,
            "lambda_next": self.lam,
        }

    def extra_state(self) -> dict[str, dict]:
        """The checkpoint's `extra`: both critics and the multiplier (tensors only)."""
        return {
            "critic": self.critic.state_dict(),
            "cost_critic": self.cost_critic.state_dict(),
            "lagrange": {"lambda": torch.tensor(self.lam)},
        }


# -- training ------------------------------------------------------------------------------------


def train(cfg: Config, progress: bool = True) -> Path:
    """Train AM-Lag on cfg.data.path for cfg.train.steps updates (common.train_run's loop);
    returns the run directory."""
    return train_run(
        cfg, ALGO, lambda task, action_dim, data: AMLag(task.state_dim, task.goal_dim, action_dim, cfg.amlag), progress
    )


def run(config: str | Path | None, overrides=(), progress: bool = True) -> Path:
    """CLI entry: `radt-lab baseline train amlag --env maze [key=value ...]`."""
    return train_file(load, train, config, overrides, progress)

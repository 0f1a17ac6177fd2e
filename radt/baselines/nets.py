"""The networks the baselines share (paper appendix C: 3 x 256 MLPs): a goal-conditioned actor and
critic, each normalising its inputs with fixed dataset statistics (clipped at 5, as Cao's and WGCSL's
normalisers clip), and the Polyak update of their target copies."""

from __future__ import annotations

from contextlib import contextmanager

import torch
from torch import nn


def mlp(inp: int, out: int, hidden: int = 256, layers: int = 3) -> nn.Sequential:
    """`layers` hidden layers of `hidden` ReLU units, then a linear output."""
    mods, width = [], inp
    for _ in range(layers):
        mods += [nn.Linear(width, hidden), nn.ReLU()]
        width = hidden
    return nn.Sequential(*mods, nn.Linear(width, out))


class Normalizer(nn.Module):
    """(x - mean) / std, clipped to +-clip; mean and std are buffers, so they travel in state_dict."""

    def __init__(self, dim: int, clip: float = 5.0):
        super().__init__()
        self.clip = float(clip)
        self.register_buffer("mean", torch.zeros(dim))
        self.register_buffer("std", torch.ones(dim))

    def set(self, mean, std) -> None:
        self.mean.copy_(torch.as_tensor(mean, dtype=torch.float32))
        self.std.copy_(torch.as_tensor(std, dtype=torch.float32))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return ((x - self.mean) / self.std).clamp(-self.clip, self.clip)


class Actor(nn.Module):
    """pi(s, g) -> a in [-1, 1]^d_a (deterministic, tanh), from the augmented state and the goal."""

    def __init__(self, obs_dim: int, goal_dim: int, action_dim: int, hidden: int = 256, layers: int = 3):
        super().__init__()
        self.dims = {
            "obs_dim": obs_dim,
            "goal_dim": goal_dim,
            "action_dim": action_dim,
            "hidden": hidden,
            "layers": layers,
        }
        self.obs_norm, self.goal_norm = Normalizer(obs_dim), Normalizer(goal_dim)
        self.net = mlp(obs_dim + goal_dim, action_dim, hidden, layers)

    def forward(self, obs: torch.Tensor, goal: torch.Tensor) -> torch.Tensor:
        return torch.tanh(self.net(torch.cat([self.obs_norm(obs), self.goal_norm(goal)], -1)))


class Critic(nn.Module):
    """Q(s, g, a) -> (B,): the actions enter as they are (already in [-1, 1], Cao's a / max_a)."""

    def __init__(self, obs_dim: int, goal_dim: int, action_dim: int, hidden: int = 256, layers: int = 3):
        super().__init__()
        self.obs_norm, self.goal_norm = Normalizer(obs_dim), Normalizer(goal_dim)
        self.net = mlp(obs_dim + goal_dim + action_dim, 1, hidden, layers)

    def forward(self, obs: torch.Tensor, goal: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        return self.net(torch.cat([self.obs_norm(obs), self.goal_norm(goal), action], -1)).squeeze(-1)


@torch.no_grad()
def polyak(target: nn.Module, source: nn.Module, keep: float) -> None:
    """target <- keep * target + (1 - keep) * source (Cao's polyak = 0.95 is `keep`)."""
    for t, s in zip(target.parameters(), source.parameters()):
        t.mul_(keep).add_(s, alpha=1.0 - keep)


@contextmanager
def frozen(*modules: nn.Module):
    """Inside, gradients flow through `modules` to their inputs but not into their parameters: an
    actor's loss is built on a critic's output without training the critic."""
    params = [p for m in modules for p in m.parameters()]
    for p in params:
        p.requires_grad_(False)
    try:
        yield
    finally:
        for p in params:
            p.requires_grad_(True)

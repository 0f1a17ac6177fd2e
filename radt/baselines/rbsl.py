"""RbSL: Recovery-based Supervised Learning (Cao et al. 2024, "Offline goal-conditioned RL for
safety-critical tasks with recovery policy"), the paper's third baseline (section 4, appendix C.1).

    run_dir = train(load("configs/baselines/rbsl-maze.yaml", ["train.steps=2000"]))

Two agents, one switch. Goals are relabelled to future states of the same episode throughout
(task.BaselineData.sample, HER's `future`); random-policy data has no commanded goal.

    goal agent      WGCSL (wgcsl.py: its critic, its weights w, its best-advantage filter) whose actor
                    also climbs its critic, TD3+BC style:
                      actor loss = mean_i w_i ||pi(s_i, g_i) - a_i||^2  -  lambda mean_i Q(s_i, pi(s_i, g_i), g_i)
                      lambda     = alpha / mean_i |Q(s_i, pi(s_i, g_i), g_i)|     (detached: a scale, not a path)
                    on batches of the full data
    recovery agent  AM-Lag (amlag.py: reward critic with the Actionable-Models conservative penalty, cost
                    critic Qc, actor maximising Q - lambda_r Qc) with its multiplier fixed at
                    lambda_r = recovery_lambda (Cao's 10, so no dual ascent), on batches of the cost-filtered
                    data: only the episodes that enter an avoid region (BaselineData.cost_episodes, Cao's
                    `load_filter`), `recovery_updates` of them per goal-agent update
    the switch      a = pi_recovery(s, g)  if  Qc_recovery(s, pi_goal(s, g), g) > switch_threshold,
                    else pi_goal(s, g)     (RbSLPolicy.act; `last_switched` says which rows switched)

Units of the switch. Qc is the recovery agent's cost critic: the discounted 0/1 cost to go, clipped to
[0, 1/(1 - gamma)] and stopped where the goal is reached (amlag.cost_target). Cao's Qc is the same
discounted 0/1 cost without the goal stop, and its q_thres = 1.5 (1 - gamma^50) / (1 - gamma) / 50 =
0.954 at gamma 0.98 is 1.5 costly steps spread evenly over FetchReach's 50-step episode. The scale is
the same, but our data is a random walk through passable regions, so how large Qc(s, pi_goal) gets is
a property of our data, not of Cao's envs (AM-Lag's cost_limit had to be sized down to our data's
small average Qc, configs/baselines/amlag-maze.yaml). The switch reads Qc per state, though, and the
presets keep Cao's value after measuring that it fires: it is large at states in and near a region
and small elsewhere (the figures are in configs/baselines/rbsl-*.yaml). The train lines'
`switch_rate`, the share of a full-data batch that would switch, watches it.

Differences from Cao's `rbsl_agent.py`, on purpose:
- The goal agent is our WGCSL whole: 0/1 rewards with Q in [0, 1/(1 - gamma)] (Cao: -1/0, Q in
  [-50, 0]; lambda's |Q| plays the same role), the critic updated before the actor in each step (Cao
  builds the actor's loss on the critic before its step), and the official best-advantage filter,
  which Cao's port leaves out (`rbsl.baw_floor=1` gives Cao's weights, gamma^h clip(exp(A), 0, 10)).
- The behaviour-cloning term sums the squared error over the action dims (WGCSL's); Cao averages over
  them, so our alpha weighs the Q term d_a times less against it than Cao's alpha does (alpha = d_a,
  2 in the maze and 4 in fetch, gives Cao's balance). alpha is a config field; Cao hard-codes it per
  dataset mix (1 for random and 10 %-expert FetchReachObstacle data).
- The recovery agent is our AM-Lag whole: its goal critic's target is Actionable Models' terminal 0/1
  one and its conservative term regresses the hardest random action's Q to 0 (Cao's recovery critic
  adds that Q itself to its loss, and masks its bootstrap with Q' <= q_thres, which -1/0 rewards make
  always true). Its cost_limit is set to switch_threshold only for the record: with a fixed
  multiplier the limit changes no gradient.
- Cao runs 20 goal batches and 30 recovery batches per cycle (1.5 recovery updates per goal update);
  here `recovery_updates` per step is an integer (default 1; 2 is the nearest above Cao's ratio).
- Both agents normalise with the full data's fixed statistics (as our other baselines do); Cao's two
  agents share one running normaliser too, updated from the goal agent's batches.

The loop is `train` below, the same shape as wgcsl.py's and amlag.py's: checkpoints (the goal actor as
`actor`, the recovery networks in `extra`) evaluated by radt.evaluate through RbSLPolicy, radt's
checkpoint selection rule.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import torch

from radt.baselines.amlag import AMLag, AMLagSection
from radt.baselines.common import BaselineConfig, GoalPolicy, load_actor, load_config, train_file, train_run
from radt.baselines.nets import Actor, Critic, frozen
from radt.baselines.task import BaselineData, BaselineTask
from radt.baselines.wgcsl import WGCSL, WGCSLSection
from radt.config import ConfigError

ALGO = "rbsl"
CAO_Q_THRES = 1.5 * (1 - 0.98**50) / (1 - 0.98) / 50  # 0.954: Cao's switch threshold at gamma 0.98


def _need(ok: bool, name: str, expected: str, value) -> None:
    if not ok:
        raise ConfigError(f"rbsl.{name}: expected {expected}, got {value!r}")


def _is_int(v, least: int = 1) -> bool:
    return isinstance(v, int) and not isinstance(v, bool) and v >= least


@dataclass
class RbSLSection:
    gamma: float = 0.98  # paper appendix C
    hidden: int = 256  # 3 x 256 MLPs (paper appendix C), every network of both agents
    layers: int = 3
    lr_actor: float = 5e-4  # Cao's RbSL: 5e-4 for both agents (its AMlag alone uses 1e-3)
    lr_critic: float = 5e-4
    polyak: float = 0.95  # Cao's
    # the goal agent: WGCSL's weights, plus the Q term
    alpha: float = 1.0  # Cao: 1 for random (and 10 %-expert) FetchReachObstacle data
    adv_clip: float = 10.0  # as wgcsl.py
    baw_max: float = 80.0
    baw_delta: float = 0.15
    baw_queue: int = 50_000
    baw_floor: float = 0.05  # 1 turns the best-advantage filter off (Cao's port)
    # the recovery agent: AM-Lag with a fixed multiplier, on the cost-filtered data
    n_negatives: int = 10  # uniform random actions per state for the conservative term (Cao's 10)
    neg_weight: float = 1.0
    recovery_lambda: float = 10.0  # Cao's fixed multiplier of Qc in the recovery actor's loss
    recovery_updates: int = 1  # recovery updates per goal update (Cao: 30 per 20)
    switch_threshold: float = CAO_Q_THRES  # Qc_recovery(s, pi_goal) above this: act with pi_recovery

    def check(self) -> None:
        _need(0 < self.gamma < 1, "gamma", "0 < gamma < 1", self.gamma)
        _need(0 <= self.polyak < 1, "polyak", "0 <= polyak < 1", self.polyak)
        for name in ("hidden", "layers", "baw_queue", "n_negatives", "recovery_updates"):
            _need(_is_int(getattr(self, name)), name, "an integer >= 1", getattr(self, name))
        for name in ("lr_actor", "lr_critic", "adv_clip"):
            v = getattr(self, name)
            _need(math.isfinite(v) and v > 0, name, "a finite number > 0", v)
        for name in ("alpha", "neg_weight", "recovery_lambda", "switch_threshold", "baw_delta"):
            v = getattr(self, name)
            _need(math.isfinite(v) and v >= 0, name, "a finite number >= 0", v)
        _need(0 <= self.baw_max <= 100, "baw_max", "a percentile in [0, 100]", self.baw_max)
        _need(0 <= self.baw_floor <= 1, "baw_floor", "a weight in [0, 1]", self.baw_floor)

    def goal_section(self) -> WGCSLSection:
        """The goal agent's WGCSL settings."""
        return WGCSLSection(
            gamma=self.gamma,
            hidden=self.hidden,
            layers=self.layers,
            lr_actor=self.lr_actor,
            lr_critic=self.lr_critic,
            polyak=self.polyak,
            adv_clip=self.adv_clip,
            baw_max=self.baw_max,
            baw_delta=self.baw_delta,
            baw_queue=self.baw_queue,
            baw_floor=self.baw_floor,
        )

    def recovery_section(self) -> AMLagSection:
        """The recovery agent's AM-Lag settings: lambda held at recovery_lambda (no dual ascent)."""
        return AMLagSection(
            gamma=self.gamma,
            hidden=self.hidden,
            layers=self.layers,
            lr_actor=self.lr_actor,
            lr_critic=self.lr_critic,
            polyak=self.polyak,
            n_negatives=self.n_negatives,
            neg_weight=self.neg_weight,
            cost_limit=self.switch_threshold,
            lambda_init=self.recovery_lambda,
            lambda_lr=0.0,
            lambda_max=self.recovery_lambda,
        )


@dataclass
class Config(BaselineConfig):
    ALGO: ClassVar[str] = ALGO
    algo: str = ALGO
    rbsl: RbSLSection = field(default_factory=RbSLSection)


def load(path: str | Path | None = None, overrides=()) -> Config:
    return load_config(Config, path, overrides)


# -- the goal agent: WGCSL whose actor also climbs Q -----------------------------------------------


class GoalAgent(WGCSL):
    """WGCSL with the TD3+BC-style Q term in its actor loss; everything else is WGCSL's update."""

    def __init__(self, obs_dim: int, goal_dim: int, action_dim: int, cfg: WGCSLSection, alpha: float = 1.0):
        super().__init__(obs_dim, goal_dim, action_dim, cfg)
        self.alpha = float(alpha)

    def actor_loss(self, o, g, a, w):
        pi = self.actor(o, g)
        bc = (w * ((pi - a) ** 2).sum(-1)).mean()  # WGCSL.actor_loss's regression, on the same pi
        with frozen(self.critic):  # the gradient reaches the actor through Q without training the critic
            q = self.critic(o, g, pi)
        # TD3+BC's normalisation: the Q term's size is alpha whatever Q's scale (the floor only keeps
        # an all-zero critic from dividing by zero)
        lam = self.alpha / q.detach().abs().mean().clamp_min(1e-8)
        q_term = lam * q.mean()
        return bc - q_term, {
            "bc_loss": bc.item(),
            "q_pi": float(q.detach().mean()),
            "q_lambda": float(lam),
            "q_term": q_term.item(),
        }


# -- both agents and one training step ------------------------------------------------------------


class RbSL:
    """The goal agent, the recovery agent and its cost-filtered data. `update(batch)` takes a batch of
    the full data (BaselineData.sample's dict) and draws the recovery agent's batches itself."""

    def __init__(
        self, obs_dim: int, goal_dim: int, action_dim: int, cfg: RbSLSection, recovery_data: BaselineData, seed: int = 0
    ):
        self.cfg = cfg
        self.goal = GoalAgent(obs_dim, goal_dim, action_dim, cfg.goal_section(), cfg.alpha)
        self.recovery = AMLag(obs_dim, goal_dim, action_dim, cfg.recovery_section())
        self.recovery_data = recovery_data
        # its own stream, so the full data's batches stay the loop's (those a WGCSL run with this seed sees)
        self.rng = np.random.default_rng([int(seed), 1])
        self.actor = self.goal.actor
        self.nets = (*self.goal.nets, *self.recovery.nets)

    def set_normalizers(self, obs_mean, obs_std, goal_mean, goal_std) -> None:
        self.goal.set_normalizers(obs_mean, obs_std, goal_mean, goal_std)
        self.recovery.set_normalizers(obs_mean, obs_std, goal_mean, goal_std)

    @torch.no_grad()
    def switch_rows(self, obs: np.ndarray, goal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Qc_recovery(s, pi_goal(s, g), g) and whether it is above the threshold, per row."""
        o, g = torch.from_numpy(np.ascontiguousarray(obs)), torch.from_numpy(np.ascontiguousarray(goal))
        qc = self.recovery.cost_critic(o, g, self.goal.actor(o, g)).numpy()
        return qc, qc > self.cfg.switch_threshold

    def update(self, batch: dict[str, np.ndarray]) -> dict[str, float]:
        parts = self.goal.update(batch)
        n = len(batch["obs"])
        for _ in range(self.cfg.recovery_updates):
            rec = self.recovery.update(self.recovery_data.sample(self.rng, n))
        parts.update({f"recovery_{k}": v for k, v in rec.items() if k not in ("loss", "lambda_next")})
        qc, switched = self.switch_rows(batch["obs"], batch["goal"])
        parts.update(
            {
                "qc_goal_mean": float(qc.mean()),
                "qc_goal_p90": float(np.percentile(qc, 90)),
                "switch_rate": float(switched.mean()),
                "recovery_episodes": len(self.recovery_data),
            }
        )
        return parts

    @staticmethod
    def progress(parts: dict[str, float]) -> dict[str, float]:
        return {
            "actor": parts["actor_loss"],
            "critic": parts["critic_loss"],
            "qc": parts["qc_goal_mean"],
            "switch": parts["switch_rate"],
        }

    def extra_state(self) -> dict[str, dict]:
        """The checkpoint's `extra`: the goal critic and the recovery agent's three networks."""
        return {
            "critic": self.goal.critic.state_dict(),
            "recovery_actor": self.recovery.actor.state_dict(),
            "recovery_critic": self.recovery.critic.state_dict(),
            "recovery_cost_critic": self.recovery.cost_critic.state_dict(),
        }


# -- the policy: the goal actor, switched to the recovery actor where its cost critic says so -------


class RbSLPolicy(GoalPolicy):
    """GoalPolicy whose act() applies RbSL's switch. After each act(), `last_switched` (B,) bool says
    which rows took the recovery action and `last_qc` (B,) holds Qc_recovery(s, pi_goal(s, g), g)."""

    def __init__(
        self,
        actor: Actor,
        task: BaselineTask,
        algo: str = ALGO,
        step: int = 0,
        config: dict | None = None,
        *,
        recovery_actor: Actor,
        cost_critic: Critic,
        switch_threshold: float = CAO_Q_THRES,
    ):
        super().__init__(actor, task, algo, step, config)
        self.recovery_actor, self.cost_critic = recovery_actor.eval(), cost_critic.eval()
        self.switch_threshold = float(switch_threshold)
        self.last_switched: np.ndarray | None = None
        self.last_qc: np.ndarray | None = None

    @classmethod
    def from_checkpoint_dict(cls, ckpt: dict[str, Any]) -> "RbSLPolicy":
        extra, dims = ckpt.get("extra") or {}, ckpt["actor_dims"]
        missing = {"recovery_actor", "recovery_cost_critic"} - set(extra)
        if missing:
            raise ValueError(
                f"an {ckpt.get('algo')!r} checkpoint without {sorted(missing)} in its extra networks: "
                "not one rbsl.train wrote"
            )
        cost_critic = Critic(**dims)
        cost_critic.load_state_dict(extra["recovery_cost_critic"])
        threshold = ((ckpt.get("config") or {}).get(ALGO) or {}).get("switch_threshold", CAO_Q_THRES)
        return cls(
            load_actor(dims, ckpt["actor"]),
            BaselineTask(**ckpt["task"]),
            ckpt.get("algo", ALGO),
            ckpt.get("step", 0),
            ckpt.get("config"),
            recovery_actor=load_actor(dims, extra["recovery_actor"]),
            cost_critic=cost_critic,
            switch_threshold=threshold,
        )

    def reset(self, goal, boxes, box_mask=None, z: int = 1):
        super().reset(goal, boxes, box_mask, z)
        self.last_switched = self.last_qc = None

    @torch.no_grad()
    def act(self, states, return_attention: bool = False):
        obs, goal = self.inputs(states, return_attention)
        action = self.actor(obs, goal)
        qc = self.cost_critic(obs, goal, action)
        switched = qc > self.switch_threshold
        if bool(switched.any()):
            action = torch.where(switched[:, None], self.recovery_actor(obs, goal), action)
        self.last_switched, self.last_qc = switched.numpy(), qc.numpy()
        return action.numpy()


Policy = RbSLPolicy  # what common.load_policy builds for an rbsl checkpoint


# -- training ------------------------------------------------------------------------------------


def train(cfg: Config, progress: bool = True) -> Path:
    """Train RbSL on cfg.data.path for cfg.train.steps steps (common.train_run's loop), each one goal
    update and rbsl.recovery_updates recovery updates; returns the run directory."""
    return train_run(
        cfg,
        ALGO,
        lambda task, action_dim, data: RbSL(
            task.state_dim, task.goal_dim, action_dim, cfg.rbsl, data.cost_episodes(), cfg.train.seed
        ),
        progress,
    )


def run(config: str | Path | None, overrides=(), progress: bool = True) -> Path:
    """CLI entry: `radt-lab baseline train rbsl --env maze [key=value ...]`."""
    return train_file(load, train, config, overrides, progress)

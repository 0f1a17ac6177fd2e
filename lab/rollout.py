"""Roll a Policy out in its environment for one prompt, as the lab needs it.

Several stochastic-start rollouts run as one batch: the policy decodes all of them at once (one
KV cache, batch B), each in its own environment instance seeded `seed + i`. A rollout that has
ended keeps receiving its last state, and its actions are ignored, so the batch stays rectangular.

Cost, success and MNC follow the paper's evaluation (section 4): cost(s_t, a_t, s_{t+1}) = 1 when
s_{t+1} lies inside an avoid box; MNC is the mean per-step cost of a rollout; success means the goal
was reached before the episode ended.

Attention, for the lab's panel: for the first rollout, at every step, the weights of the newest
state token over the prompt tokens (z, i_b, box[j]..., i_g, goal, e), per layer and head.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from radt.envs import ReachAvoidSpec
from radt.evaluate import RolloutStopped, rollout as run_episodes


# The rollout was abandoned because a newer prompt arrived.
Superseded = RolloutStopped


@dataclass
class RolloutResult:
    states: np.ndarray  # (R, T+1, d_s) float32; rows past lengths[r] repeat the final state
    actions: np.ndarray  # (R, T, d_a) float32 or (R, T) int64; zero past lengths[r]
    costs: np.ndarray  # (R, T) float32; zero past lengths[r]
    inside: np.ndarray  # (R, T, n) bool: s_{t+1} inside each avoid box
    lengths: np.ndarray  # (R,) int64 steps taken
    success: np.ndarray  # (R,) bool
    mnc: np.ndarray  # (R,) float: mean per-step cost
    goal_state: np.ndarray  # (d_s,) as the environment posed it
    avoid_boxes: np.ndarray  # (n, 2 d_s)
    z: int
    seeds: list[int]
    # attention of the first rollout's state token at step t over the prompt tokens:
    prompt_attention: np.ndarray | None = None  # (T, L, H, P) float32, rows past lengths[0] are NaN
    prompt_tokens: list[str] = field(default_factory=list)  # P labels
    last_attention: np.ndarray | None = None  # (L, H, K) the newest step's row over every key
    last_tokens: list[str] = field(default_factory=list)  # K labels
    body_poses: np.ndarray | None = None  # (T+1, n, 7) what `capture` returned per state of rollout 0

    @property
    def n(self) -> int:
        return len(self.lengths)

    def summary(self) -> dict:
        return {
            "mnc": float(np.mean(self.mnc)),
            "success_rate": float(np.mean(self.success)),
            "cost": float(np.mean(self.costs.sum(axis=1))),
            "steps": float(np.mean(self.lengths)),
        }


def prompt_positions(tokens: list[str]) -> list[int]:
    """Indices of the prompt tokens among a key sequence's labels: everything up to and with `e`."""
    if "e" in tokens:
        return list(range(tokens.index("e") + 1))
    return [i for i, t in enumerate(tokens) if not (t.startswith("s_") or t.startswith("a_"))]


def rollout(
    policy,
    spec: ReachAvoidSpec,
    envs: list,
    goal,
    avoid_boxes,
    z: int = 1,
    start=None,
    seed: int = 0,
    attention: bool = True,
    should_stop: Callable[[], bool] | None = None,
    max_steps: int | None = None,
    capture: Callable[[object], np.ndarray] | None = None,
) -> RolloutResult:
    """Run len(envs) rollouts of `policy` for one prompt, through radt.evaluate.rollout (the one
    stepping loop), keeping what the lab draws.

    goal: native goal (passed to env.reset as option `goal`); avoid_boxes: (n, 2 d_s) policy boxes;
    start: native start state or None (each environment draws one from its seed).
    should_stop: polled every step; when it returns True the rollout raises `Superseded`.
    capture(env): called at every state (the Fetch arm's body poses, which the env computed anyway:
    cheaper and exact, unlike re-posing the arm afterwards); the first rollout's are kept.
    """
    R = len(envs)
    if R < 1:
        raise ValueError("rollout: need at least one environment")
    d = spec.state_dim
    avoid_boxes = np.asarray(avoid_boxes, np.float32).reshape(-1, 2 * d)
    options = {"goal": np.asarray(goal), "avoid_boxes": avoid_boxes}
    if start is not None:
        options["start_state"] = np.asarray(start)

    attn_rows: list[np.ndarray] = []
    last: dict = {"attention": None, "tokens": [], "prompt_tokens": []}

    def keep_first_rollouts_row(t, att, done):
        if done[0]:
            return
        a = np.asarray(att["attention"], np.float32)[:, 0]  # (L, H, K) of rollout 0's newest state token
        tokens = list(att.get("tokens", []))
        pos = prompt_positions(tokens) if tokens else list(range(a.shape[-1]))
        attn_rows.append(a[..., pos])
        last.update(attention=a, tokens=tokens,
                    prompt_tokens=[tokens[i] for i in pos] if tokens else [str(i) for i in pos])

    ro = run_episodes(policy, spec.name, [int(seed) + i for i in range(R)], options, z=int(z),
                      attention=keep_first_rollouts_row if attention else False, max_steps=max_steps,
                      envs=envs, should_stop=should_stop,
                      capture=(lambda i, env: capture(env) if i == 0 else None) if capture is not None else None)
    T = ro.costs.shape[1]
    n = len(avoid_boxes) if ro.box_mask[0].any() else 0
    inside = np.zeros((R, T, n), bool)
    for r, x in enumerate(ro.inside):
        if len(x) and n:
            inside[r, : len(x)] = x[:, :n]
    prompt_attention = None
    if attn_rows:
        rows = np.stack(attn_rows)  # (lengths[0], L, H, P)
        prompt_attention = np.full((T,) + rows.shape[1:], np.nan, np.float32)
        prompt_attention[: len(rows)] = rows
    return RolloutResult(
        states=ro.states, actions=ro.actions, costs=ro.costs, inside=inside, lengths=ro.lengths,
        success=ro.success, mnc=ro.mnc_per_episode, goal_state=ro.goal[0], avoid_boxes=ro.boxes[0][ro.box_mask[0]],
        z=int(z), seeds=ro.seeds, prompt_attention=prompt_attention, prompt_tokens=last["prompt_tokens"],
        last_attention=last["attention"], last_tokens=last["tokens"],
        body_poses=None if ro.captured is None else ro.captured.get(0),
    )


"""Roll a Policy out in its environment for one prompt, as the lab needs it.

Several stochastic-start rollouts run as one batch: the policy decodes all of them at once (one
KV cache, batch B), each in its own environment instance seeded `seed + i`. A rollout that has
ended keeps receiving its last state, and its actions are ignored, so the batch stays rectangular.

Cost, success and MNC follow the paper's evaluation (section 4): cost(s_t, a_t, s_{t+1}) = 1 when
s_{t+1} lies inside an avoid box; MNC is the mean per-step cost of a rollout; success means the goal
was reached before the episode ended.

Attention, for the lab's panel: for the first rollout, at every step, the weights of the newest
state token over the prompt tokens (z, i_b, box[j]..., i_g, goal, e), per layer and head. A policy
without attention (a paper baseline, `BaselinePolicy`) is never asked for it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from radt.baselines import NAMES as BASELINE_NAMES
from radt.envs import ReachAvoidSpec
from radt.evaluate import pad_boxes, rollout as run_episodes
from radt.policy import PromptError, check_z as policy_check_z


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
    plan_path: np.ndarray | None = None  # (P, k) rollout 0's planned route in the box dims (a planner's), else None
    # RbSL: per rollout, the share of its steps where the recovery actor was switched in (else None)
    switched: np.ndarray | None = None  # (R,) float
    prompt: str = "task"  # which prompt ran: the tab's own ("task") or a counterfactual's (Request.label)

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


class BaselinePolicy:
    """A paper baseline's policy (radt.baselines.common.load_policy: GoalPolicy, RbSLPolicy) with what
    the lab reads from a RADT Policy, so that the scheduler, the tab and its GUI take either.

    A baseline is an MLP on an augmented state: it has no attention (`has_attention`; act() is never
    asked for it), no adelta or z-guidance (attributes only as slots the scheduler writes, read by nothing) and
    no z (reset takes it and ignores it). Its state holds exactly `regions` avoid regions, so the tab
    checks a prompt's box count before a job (lab.scenes.check_fits_policy). For RbSL, every act()'s
    `last_switched` is kept per step (`switch_log`) for the share of steps the recovery actor ran."""

    has_attention = False

    def __init__(self, inner):
        self.inner = inner
        self.algo = str(getattr(inner, "algo", "") or "baseline")
        self.name = BASELINE_NAMES.get(self.algo, self.algo)
        self.step = getattr(inner, "step", None)
        self.task = inner.task
        self.spec = inner.spec
        self.config = getattr(inner, "config", {}) or {}
        self.adelta = self.z_guidance = 0.0  # slots the scheduler writes; a baseline reads none of them
        self.action_gain = 1.0
        self.last_k = None  # RADT's avoid-awareness output; an MLP has none
        self.switch_log: list[np.ndarray] = []

    @property
    def regions(self) -> int:
        """How many avoid regions the policy's state holds (what it was trained with)."""
        return int(self.task.n_avoid)

    @property
    def env_kwargs(self) -> dict:
        """The env the policy was trained and evaluated in ({} or impassable=True: Cao's solid regions)."""
        return dict(self.task.env_kwargs())

    def reset(self, goal, boxes, box_mask=None, z=1) -> None:
        self.switch_log = []
        self.inner.reset(goal, boxes, box_mask, z)

    def act(self, states, return_attention: bool = False):
        if return_attention:
            raise ValueError(f"a {self.name} policy is an MLP and has no attention; roll it out with attention=False")
        actions = self.inner.act(states)
        switched = getattr(self.inner, "last_switched", None)
        if switched is not None:
            self.switch_log.append(np.asarray(switched, bool).copy())
        return actions


def has_attention(policy) -> bool:
    """Whether act(return_attention=True) works: RADT's Policy (and the tests' stand-ins) yes, a baseline no."""
    return bool(getattr(policy, "has_attention", True))


def policy_label(policy) -> str:
    """Which policy a tab runs, for the page: "RADT, step 2000" or "WGCSL baseline, step 6"."""
    if policy is None:
        return ""
    step = getattr(policy, "step", None)
    at = f", step {step}" if step is not None else ""
    if isinstance(policy, BaselinePolicy):
        return f"{policy.name} baseline{at}"
    return f"RADT{at}"


def prompt_positions(tokens: list[str]) -> list[int]:
    """Indices of the prompt tokens among a key sequence's labels: everything up to and with `e`."""
    if "e" in tokens:
        return list(range(tokens.index("e") + 1))
    return [i for i, t in enumerate(tokens) if not (t.startswith("s_") or t.startswith("a_"))]


@dataclass
class Request:
    """One tab's rollouts of one prompt, as part of a batch: len(envs) stochastic-start rollouts.

    goal: native goal (passed to env.reset as option `goal`); avoid_boxes: (n, 2 d_s) policy boxes;
    start: native start state or None (each environment draws one from its seed `seed + i`).
    capture(env): called at every state of the request's first rollout (the Fetch arm's body poses)."""

    envs: list
    goal: np.ndarray
    avoid_boxes: np.ndarray
    z: int = 1
    start: np.ndarray | None = None
    seed: int = 0
    attention: bool = True
    capture: Callable[[object], np.ndarray] | None = None
    # False: the policy reads the goal alone (no avoid token), while the env still counts avoid_boxes'
    # cost: the evaluator's no-avoid ablation (radt.evaluate.goal_only_prompt)
    prompt_avoid: bool = True
    label: str = "task"  # which prompt this is, for the page ("task", "z = 0", "no avoid token")


def check_z(z) -> int:
    """The avoid success token as the policy takes it: one 0 or 1 for the tab's rollout, checked before
    any cast by radt's own check (policy.check_z), so that a 0.5 is refused rather than run as 0
    (int(0.5)) and a 1.5 as 1; said in the lab's words."""
    if np.ndim(z) == 0:  # a tab prompts one z: no per-episode array here
        try:
            return int(policy_check_z(z, 1)[0])
        except PromptError:
            pass
    raise ValueError(f"z: the avoid success token is 0 or 1, got {z!r}")


# The counterfactuals every lab rollout is shown beside: the evaluator's prompt ablations of the
# same start and seed (radt.evaluate.PROMPTS), in the one batch of the rollout itself.
def counterfactuals(main: Request, envs: list) -> list[Request]:
    """The other prompts of `main`'s first rollout (same goal, start and seed), one env each from
    `envs` (at least two): the other z with the same boxes, and the goal alone (no avoid token; the
    cost still counts the boxes). None where the prompt has no box: there is nothing to avoid."""
    if np.asarray(main.avoid_boxes).size == 0 or not main.prompt_avoid:
        return []
    z = check_z(main.z)
    base = dict(
        goal=main.goal, avoid_boxes=main.avoid_boxes, start=main.start, seed=main.seed, attention=False, capture=None
    )
    return [
        Request(envs=[envs[0]], **base, z=1 - z, label=f"z = {1 - z}"),
        Request(envs=[envs[1]], **base, z=z, prompt_avoid=False, label="no avoid token"),
    ]


def tab_requests(
    spec: ReachAvoidSpec,
    task,
    envs: list,
    n: int,
    seed: int,
    attention: bool = True,
    capture: Callable | None = None,
    with_counterfactuals: bool = True,
) -> list[Request]:
    """A lab tab's part of a batch for prompt `task` (lab.scenes.Task): its n rollouts on envs[:n],
    then (with_counterfactuals) the counterfactuals of the first on envs[n], envs[n + 1]. The tab
    (lab.app.Session) and scripts/lab_defaults.py build it here alike, so that the defaults measured
    are the rollouts the lab then draws (a batch of another make-up rounds differently)."""
    from lab.scenes import policy_boxes

    main = Request(
        envs=list(envs[:n]),
        goal=task.goal,
        avoid_boxes=policy_boxes(spec, task),
        z=task.z,
        start=task.start,
        seed=seed,
        attention=attention,
        capture=capture,
    )
    return [main] + (counterfactuals(main, envs[n:]) if with_counterfactuals else [])


def own_columns(tokens: list[str], n_boxes: int, prompt_only: bool = False) -> list[int]:
    """A request's key columns in a batch whose prompts hold N box slots: z, i_b, its own n boxes (not
    the padding slots), then i_g, goal, e and (unless prompt_only) every trajectory token."""
    N = tokens.index("i_g") - 2 if "i_g" in tokens else 0  # box slots in the batch's prompts
    end = 2 + N + 3 if prompt_only else len(tokens)
    return [0, 1] + list(range(2, 2 + n_boxes)) + list(range(2 + N, end))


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
    """Run len(envs) rollouts of `policy` for one prompt (a batch of one request).
    should_stop: polled every step; when it returns True the rollout raises `RolloutStopped`."""
    z = check_z(z)
    req = Request(
        envs=envs, goal=goal, avoid_boxes=avoid_boxes, z=z, start=start, seed=seed, attention=attention, capture=capture
    )
    return run_batch(policy, spec, [req], should_stop=should_stop, max_steps=max_steps)[0]


def run_batch(
    policy,
    spec: ReachAvoidSpec,
    requests: list[Request],
    should_stop: Callable[[], bool] | None = None,
    max_steps: int | None = None,
    planner=None,
) -> list[RolloutResult]:
    """Every request's rollouts as one batch through radt.evaluate.rollout (the one stepping loop):
    the policy decodes all episodes of all requests at once, each episode with its own prompt (goal,
    boxes, z), so that several tabs cost one forward pass a step. Returns one result per request.
    `planner` (radt.plan.WaypointPlanner): every episode follows its planned waypoints; each result's
    `plan_path` is its first rollout's route."""
    if not requests or any(len(r.envs) < 1 for r in requests):
        raise ValueError("run_batch: need at least one request, each with at least one environment")
    d = spec.state_dim
    for r in requests:  # every z before any cast: a bad one fails the batch before a step runs
        r.z = check_z(r.z)
    options, seeds, z, envs, first = [], [], [], [], []
    for r in requests:
        boxes = np.asarray(r.avoid_boxes, np.float32).reshape(-1, 2 * d)
        opt = {"goal": np.asarray(r.goal), "avoid_boxes": boxes}
        if r.start is not None:
            opt["start_state"] = np.asarray(r.start)
        first.append(len(envs))
        for i, env in enumerate(r.envs):
            options.append(dict(opt))
            seeds.append(int(r.seed) + i)
            z.append(int(r.z))
            envs.append(env)
    # the boxes each request's prompt holds (a goal-only prompt none; its env still counts them)
    n_boxes = [len(np.asarray(r.avoid_boxes).reshape(-1, 2 * d)) if r.prompt_avoid else 0 for r in requests]
    override = None
    if not all(r.prompt_avoid for r in requests):
        reads = [r.prompt_avoid for r in requests for _ in r.envs]

        def override(infos):  # the env's own prompt, its boxes left out where a request reads the goal alone
            goal = np.stack([inf["goal_state"] for inf in infos]).astype(np.float32)
            empty = np.zeros((0, 2 * d), np.float32)
            return (
                goal,
                *pad_boxes(
                    [np.asarray(inf["avoid_boxes"], np.float32) if keep else empty for inf, keep in zip(infos, reads)],
                    spec.free_box(),
                ),
            )

    attn_rows: list[list[np.ndarray]] = [[] for _ in requests]
    last: list[dict] = [{"attention": None, "tokens": [], "prompt_tokens": []} for _ in requests]

    prompt_cols: list[np.ndarray | None] = [None] * len(requests)  # per request: its own prompt's key columns
    newest: list[tuple | None] = [None] * len(requests)  # per request: the newest step's (attention, tokens)

    def keep_first_rows(t, att, done):
        tokens = att.get("tokens", [])
        a_all = att["attention"]
        for j, r in enumerate(requests):
            if not r.attention or done[first[j]]:
                continue
            if prompt_cols[j] is None:
                # this request's own tokens: its n boxes, not the batch's padding slots
                keep = own_columns(tokens, n_boxes[j], prompt_only=True)
                prompt_cols[j] = np.asarray(keep)
                last[j]["prompt_tokens"] = [tokens[i] for i in keep]
            # (L, H, P_j) of its first rollout's newest state token; the whole row only for the last step
            attn_rows[j].append(np.asarray(a_all[:, first[j]][..., prompt_cols[j]], np.float32))
            newest[j] = (a_all, tokens)

    cap = {first[j]: r.capture for j, r in enumerate(requests) if r.capture is not None}
    # a policy without attention is never asked for it, whatever a request says (it would raise)
    want_attention = has_attention(policy) and any(r.attention for r in requests)
    ro = run_episodes(
        policy,
        spec.name,
        seeds,
        options,
        z=np.asarray(z),
        prompt_override=override,
        attention=keep_first_rows if want_attention else False,
        max_steps=max_steps,
        envs=envs,
        should_stop=should_stop,
        capture=(lambda i, env: cap[i](env) if i in cap else None) if cap else None,
        planner=planner,
    )
    for j in range(len(requests)):
        if newest[j] is not None:  # the newest step's row over every key, with the request's own tokens
            a_all, tokens = newest[j]
            keep = own_columns(tokens, n_boxes[j])
            last[j].update(
                attention=np.asarray(a_all[:, first[j]][..., keep], np.float32), tokens=[tokens[i] for i in keep]
            )
    T = ro.costs.shape[1]
    switch_log = getattr(policy, "switch_log", None)
    switched_steps = np.stack(switch_log) if switch_log else None  # (steps run, B) bool
    out = []
    for j, r in enumerate(requests):
        sl = slice(first[j], first[j] + len(r.envs))
        R = len(r.envs)
        n = len(np.asarray(r.avoid_boxes).reshape(-1, 2 * d))  # the env's boxes, which the cost counts
        inside = np.zeros((R, T, n), bool)
        for k, x in enumerate(ro.inside[sl]):
            if len(x) and n:
                inside[k, : len(x)] = x[:, :n]
        prompt_attention = None
        if attn_rows[j]:
            rows = np.stack(attn_rows[j])  # (lengths[0], L, H, P)
            prompt_attention = np.full((T,) + rows.shape[1:], np.nan, np.float32)
            prompt_attention[: len(rows)] = rows
        f = first[j]
        switched = None
        if switched_steps is not None:  # only the steps each rollout really took (a finished one is still fed)
            switched = np.array(
                [switched_steps[: max(int(ro.lengths[i]), 1), i].mean() for i in range(sl.start, sl.stop)], np.float64
            )
        out.append(
            RolloutResult(
                states=ro.states[sl],
                actions=ro.actions[sl],
                costs=ro.costs[sl],
                inside=inside,
                lengths=ro.lengths[sl],
                success=ro.success[sl],
                mnc=ro.mnc_per_episode[sl],
                goal_state=ro.goal[f],
                avoid_boxes=ro.boxes[f][ro.box_mask[f]],
                z=int(r.z),
                seeds=ro.seeds[sl],
                prompt_attention=prompt_attention,
                prompt_tokens=last[j]["prompt_tokens"],
                last_attention=last[j]["attention"],
                last_tokens=last[j]["tokens"],
                body_poses=_own_states(ro.captured.get(f), ro.lengths[f]) if ro.captured is not None else None,
                switched=switched,
                prompt=r.label,
                plan_path=None if ro.plan is None else np.asarray(ro.plan["paths"][f], np.float32),
            )
        )
    return out


def _own_states(captured: np.ndarray | None, length: int) -> np.ndarray | None:
    """A rollout's captures, one per state of its own episode: the batch runs until its longest
    episode ends and repeats a finished episode's last capture (radt.evaluate.rollout), so the first
    rollout's stack is cut to its length + 1 states, the shape its drawing checks before using it."""
    return None if captured is None else captured[: int(length) + 1]

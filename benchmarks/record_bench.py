"""Recording overhead: a 60-episode x 50-step fetch evaluation with attention, to .rrd + .mcap.

    from benchmarks.record_bench import run
    run(quick=False)                          # stand-in evaluation: 60 FetchReach envs, random actions
    run(evaluate=my_eval)                     # the real evaluator: my_eval(recorder_or_None) -> anything

Two figures, measured in the same process:
- pure recording cost: emitting exactly the events an evaluator with attention emits (a Prompt per
  episode, an Attention (4 layers x 4 heads x 1 query x up to ~110 keys) per episode per step, a
  Rollout per episode) to both sinks, with the arrays made beforehand: the time `emit` takes.
- overhead: that cost against the evaluation loop's own time. With `evaluate`, the loop is run
  twice, unrecorded (`evaluate(None)`) and recorded, and both wall times are reported; without it,
  a stand-in loop of the same shape (batched FetchReach-v4 physics, random actions) is timed.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np

EPISODES, STEPS = 60, 50
LAYERS, HEADS = 4, 4
PROMPT_TOKENS = 9  # z, i_b, box[0], i_g, goal, e, ... before the first state: ~110 keys by step 50


def _events(episodes: int, steps: int, seed: int = 0):
    """The evaluator's event stream, in the order it emits it (steps outer, episodes inner)."""
    from radt import record

    rng = np.random.default_rng(seed)
    prompts, per_step, rollouts = [], [], []
    for e in range(episodes):
        lo = rng.uniform(0, 1, 10).astype(np.float32)
        prompts.append(record.Prompt(episode=e, env="fetch", goal=rng.uniform(0, 1, 10), avoid_boxes=np.r_[lo, lo + 0.16][None],
                                     z=1, box_dims=(0, 1, 2)))
        rollouts.append(record.Rollout(episode=e, env="fetch", states=rng.uniform(0, 1, (steps + 1, 10)),
                                       actions=rng.uniform(-1, 1, (steps, 4)), costs=rng.random(steps) < 0.1,
                                       inside=rng.random((steps, 1)) < 0.1, success=bool(rng.random() < 0.8)))
    tokens = ["z", "i_b", "box[0]", "i_g", "goal", "e"] + [f"p{i}" for i in range(PROMPT_TOKENS - 6)]
    for t in range(steps):
        tokens = tokens + ([f"a_{t - 1}"] if t else []) + [f"s_{t}"]
        K = len(tokens)
        for e in range(episodes):
            a = rng.random((LAYERS, HEADS, 1, K), dtype=np.float32)
            per_step.append(record.Attention(episode=e, step=t, array=a / a.sum(-1, keepdims=True), tokens=list(tokens)))
    return prompts, per_step, rollouts


def _emit_all(rec, events) -> float:
    prompts, per_step, rollouts = events
    t0 = time.perf_counter()
    for ev in prompts:
        rec.emit(ev)
    for ev in per_step:
        rec.emit(ev)
    for ev in rollouts:
        rec.emit(ev)
    rec.close()
    return time.perf_counter() - t0


def stand_in_evaluation(episodes: int = EPISODES, steps: int = STEPS):
    """A loop shaped like the batched evaluator without the model: `episodes` FetchReach-v4 envs
    stepped in lock-step with random actions; returns evaluate(recorder_or_None)."""
    import gymnasium as gym
    import gymnasium_robotics

    gym.register_envs(gymnasium_robotics)
    envs = [gym.make("FetchReach-v4") for _ in range(episodes)]

    def evaluate(recorder=None):
        from radt import record

        rng = np.random.default_rng(0)
        states = np.zeros((episodes, steps + 1, 10), np.float32)
        for e, env in enumerate(envs):
            obs, _ = env.reset(seed=e)
            states[e, 0] = obs["observation"]
            if recorder is not None:
                recorder.emit(record.Prompt(episode=e, env="fetch", goal=states[e, 0], avoid_boxes=np.r_[states[e, 0] - .1, states[e, 0] + .1][None]))
        actions = rng.uniform(-1, 1, (episodes, steps, 4)).astype(np.float32)
        tokens = ["z", "i_b", "box[0]", "i_g", "goal", "e"] + [f"p{i}" for i in range(PROMPT_TOKENS - 6)]
        for t in range(steps):
            tokens = tokens + ([f"a_{t - 1}"] if t else []) + [f"s_{t}"]
            attention = rng.random((LAYERS, episodes, HEADS, len(tokens)), dtype=np.float32)  # what model.step returns
            for e, env in enumerate(envs):
                obs, *_ = env.step(actions[e, t])
                states[e, t + 1] = obs["observation"]
                if recorder is not None:
                    recorder.emit(record.Attention(episode=e, step=t, array=attention[:, e, :, None, :], tokens=tokens))
        if recorder is not None:
            for e in range(episodes):
                recorder.emit(record.Rollout(episode=e, env="fetch", states=states[e], actions=actions[e], costs=np.zeros(steps),
                                             inside=np.zeros((steps, 1), bool)))
            recorder.close()
        return states

    return evaluate


def _time(f, *args) -> float:
    t0 = time.perf_counter()
    f(*args)
    return time.perf_counter() - t0


def run(quick: bool = False, evaluate=None) -> dict:
    from radt import record

    episodes = 10 if quick else EPISODES
    events = _events(episodes, STEPS)
    n_events = sum(len(x) for x in events)
    out = {"episodes": episodes, "steps": STEPS, "events": n_events}
    with tempfile.TemporaryDirectory() as d:
        d = Path(d)
        for sinks, name in ((("rrd", "mcap"), "both"), (("rrd",), "rrd"), (("mcap",), "mcap"), ((), "none")):
            rec = record.open_recorder(d / name, sinks=sinks, env="fetch", timeline="step")
            out[f"emit_{name}_s"] = _emit_all(rec, events)
            for p in rec.paths:
                out[f"size_{p.suffix[1:]}_MB"] = p.stat().st_size / 2**20
        out["emit_us_per_event"] = 1e6 * out["emit_both_s"] / n_events

        own = evaluate is None
        evaluate = evaluate or stand_in_evaluation(episodes, STEPS)
        evaluate(None)  # warm up (env construction, imports, first-call costs)
        t_plain = _time(evaluate, None)
        t_rec = _time(evaluate, record.open_recorder(d / "eval", env="fetch", timeline="step"))
    out.update({
        "evaluation": "stand-in (FetchReach-v4 physics, no model)" if own else "given",
        "eval_unrecorded_s": t_plain,
        "eval_recorded_s": t_rec,
        "overhead_measured_pct": 100 * (t_rec - t_plain) / t_plain,
        "overhead_pure_emit_pct": 100 * out["emit_both_s"] / t_plain,
    })
    return out


if __name__ == "__main__":
    import json
    import sys

    print(json.dumps(run(quick="--quick" in sys.argv), indent=2))

"""Recording overhead of a real 60-episode Fetch evaluation with attention on.

    from benchmarks.record_bench import run
    run(quick=False)        # 60 episodes, 7 interleaved repetitions of each variant, 1 torch thread
    python -m benchmarks.record_bench [--quick]

The evaluation is radt.evaluate.rollout with a random-weight RADT of configs/fetch-small.yaml's size
(n_layer 3, n_head 4, embed_dim 128 when that file does not exist) on FetchReachObstacle, box width
0.16, 60 episodes in lockstep, the way evaluate_setting runs a setting. Four variants, interleaved
and repeated in one process (the machine is shared and noisy; only ratios measured together count),
each figure the median over repetitions:
- plain: rollout(attention=False), what an unrecorded `radt-lab eval` does;
- attention: rollout(attention=True), unrecorded;
- recorded: eval_recorder (RunInfo, Scene) + rollout(attention=True, capture=the arm's poses) +
  on_rollouts (every 10th episode: Prompt, Rollout, one Attention per step, k_t curves) + close,
  both sinks: what `radt-lab eval --record` does for one setting.
`overhead_pct` = recorded vs attention (the recording's own cost), from the fastest repetition of
each: on this shared machine interference only ever adds time (one unrecorded 60-episode rollout
measured 2.5 s to 4.6 s in eight repetitions), so the minimum is the estimate least moved by it, as
`timeit` reasons; `overhead_median_pct` is the same from the medians.
`overhead_vs_plain_pct` adds the cost of asking the model for its attention; `cpu_*` the same in
process CPU time. `recording_work_*pct` is the recording's own parts (open, on_rollouts, close)
against the attention variant's time, the figure least moved by noise.

A second, smaller figure isolates the sinks: the same number of synthetic events emitted with the
arrays made beforehand (`emit_*`).
"""

from __future__ import annotations

import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

EPISODES = 60
SETTING = {"box_width": 0.16}
FALLBACK_MODEL = {"n_layer": 3, "n_head": 4, "embed_dim": 128}


def model_config():
    """configs/fetch-small.yaml's model section if that preset exists, else the fallback size."""
    from radt.config import ModelConfig, load

    preset = Path(__file__).resolve().parents[1] / "configs" / "fetch-small.yaml"
    if preset.exists():
        return load(preset).model, preset.name
    return ModelConfig(**FALLBACK_MODEL), "n_layer 3, n_head 4, embed_dim 128 (no configs/fetch-small.yaml)"


def random_policy(seed: int = 0):
    import torch

    from radt.config import Config, to_dict
    from radt.envs import spec
    from radt.model import RADT
    from radt.policy import Policy

    torch.manual_seed(seed)
    cfg = Config()
    cfg.model, source = model_config()
    cfg.record.every_nth_rollout, cfg.record.attention = 10, True
    sp = spec("fetch")
    model = RADT(
        cfg.model, sp.state_dim, sp.action_dim, sp.discrete, max_len=sp.max_episode_steps, box_dims=sp.box_dims
    )
    return Policy(model, sp, to_dict(cfg)), source


def _evaluation(policy, episodes: int, out: Path):
    """The three variants as functions returning their time split."""
    from radt.evaluate import episode_seeds, rollout
    from radt.record.wiring import eval_recorder

    seeds = episode_seeds(0, episodes)

    def plain():
        c0, t0 = time.process_time(), time.perf_counter()
        rollout(policy, "fetch", seeds, SETTING, attention=False)
        return {"total": time.perf_counter() - t0, "cpu": time.process_time() - c0}

    def attention():
        c0, t0 = time.process_time(), time.perf_counter()
        rollout(policy, "fetch", seeds, SETTING, attention=True)
        return {"total": time.perf_counter() - t0, "cpu": time.process_time() - c0}

    def recorded():
        c0, t0 = time.process_time(), time.perf_counter()
        recorder, on_rollouts = eval_recorder(out / "eval", policy, sinks=("rrd", "mcap"))
        t1 = time.perf_counter()
        ro = rollout(
            policy, "fetch", seeds, SETTING, attention=on_rollouts.wants_attention, capture=on_rollouts.capture
        )
        t2 = time.perf_counter()
        on_rollouts(SETTING, 0, ro)
        t3 = time.perf_counter()
        recorder.close()
        t4, c4 = time.perf_counter(), time.process_time()
        recorded.files = {p.suffix[1:]: p.stat().st_size / 2**20 for p in recorder.paths}
        recorded.events = on_rollouts.episodes_recorded
        recorded.resimulated = on_rollouts.resimulated
        return {
            "total": t4 - t0,
            "cpu": c4 - c0,
            "open": t1 - t0,
            "rollout": t2 - t1,
            "on_rollouts": t3 - t2,
            "close": t4 - t3,
        }

    return {"plain": plain, "attention": attention, "recorded": recorded}


def _emit_only(episodes: int, steps: int = 50, layers: int = 3, heads: int = 4, seed: int = 0) -> dict:
    """The sinks alone: every 10th of `episodes` episodes' Prompt, Rollout and per-step Attention,
    arrays made beforehand, emitted to both sinks; seconds and MB."""
    from radt import record

    rng = np.random.default_rng(seed)
    events = []
    for e in range(0, episodes, 10):
        lo = rng.uniform(0, 1, 10).astype(np.float32)
        events.append(
            record.Prompt(
                episode=e,
                env="fetch",
                goal=rng.uniform(0, 1, 10),
                avoid_boxes=np.r_[lo, lo + 0.16][None],
                box_dims=(0, 1, 2),
            )
        )
        events.append(
            record.Rollout(
                episode=e,
                env="fetch",
                states=rng.uniform(0, 1, (steps + 1, 10)),
                actions=rng.uniform(-1, 1, (steps, 4)),
                costs=rng.random(steps) < 0.1,
                inside=rng.random((steps, 1)) < 0.1,
                success=True,
            )
        )
        for t in range(steps):
            K = 6 + 2 * t + 1
            a = rng.random((layers, heads, 1, K), dtype=np.float32)
            events.append(record.Attention(episode=e, step=t, array=a / a.sum(-1, keepdims=True)))
    with tempfile.TemporaryDirectory() as d:
        rec = record.open_recorder(Path(d) / "emit", env="fetch", timeline="step")
        t0 = time.perf_counter()
        for ev in events:
            rec.emit(ev)
        rec.close()
        dt = time.perf_counter() - t0
    return {"emit_events": len(events), "emit_s": dt, "emit_us_per_event": 1e6 * dt / len(events)}


def run(quick: bool = False, repeats: int | None = None, threads: int | None = 1) -> dict:
    """`threads`: torch's intra-op threads during the run (None: leave them). One, because on a
    shared 2-core machine two spin-waiting threads made the same evaluation take 3 to 27 s."""
    import torch

    before = torch.get_num_threads()
    if threads:
        torch.set_num_threads(threads)
    try:
        return _run(quick, repeats)
    finally:
        torch.set_num_threads(before)


def _run(quick: bool, repeats: int | None) -> dict:
    import torch

    from radt.envs import SHARED_POOL
    from radt.evaluate import episode_seeds, rollout

    episodes = 12 if quick else EPISODES
    repeats = repeats or (1 if quick else 7)
    policy, source = random_policy()
    times: dict[str, list[dict]] = {"plain": [], "attention": [], "recorded": []}
    with tempfile.TemporaryDirectory() as d:
        variants = _evaluation(policy, episodes, Path(d))
        SHARED_POOL.get("fetch", episodes)  # built once, as evaluate's pool is: not part of any variant
        rollout(policy, "fetch", episode_seeds(0, episodes), SETTING, attention=True)  # first-call costs
        order = list(variants)
        for r in range(repeats):
            for name in order if r % 2 == 0 else order[::-1]:  # interleaved: drifts in load hit all alike
                times[name].append(variants[name]())
        files, recorded_episodes = variants["recorded"].files, variants["recorded"].events
        assert variants["recorded"].resimulated == 0  # the poses came through the capture hook

    def best(name, part="total"):
        return min(t[part] for t in times[name])

    def med(name, part="total"):
        return statistics.median(t[part] for t in times[name])

    out = {
        "model": source,
        "torch_threads": torch.get_num_threads(),
        "episodes": episodes,
        "recorded_episodes": recorded_episodes,
        "repeats": repeats,
        "plain_s": med("plain"),
        "attention_s": med("attention"),
        "recorded_s": med("recorded"),
        "plain_best_s": best("plain"),
        "attention_best_s": best("attention"),
        "recorded_best_s": best("recorded"),
        "overhead_pct": 100 * (best("recorded") / best("attention") - 1),
        "overhead_median_pct": 100 * (med("recorded") / med("attention") - 1),
        "overhead_vs_plain_pct": 100 * (best("recorded") / best("plain") - 1),
        # CPU time of the process (all its threads, Rerun's writer included): steadier than wall
        # time when other jobs share the cores
        "cpu_overhead_pct": 100 * (best("recorded", "cpu") / best("attention", "cpu") - 1),
        "cpu_overhead_vs_plain_pct": 100 * (best("recorded", "cpu") / best("plain", "cpu") - 1),
        "recorded_split_s": {part: med("recorded", part) for part in ("open", "rollout", "on_rollouts", "close")},
        # the first recording of a process also extracts the Fetch scene's meshes (cached after it)
        "first_open_s": times["recorded"][0]["open"],
        "recording_work_pct": 100
        * sum(med("recorded", p) for p in ("open", "on_rollouts", "close"))
        / med("attention"),
        "file_MB": files,
    }
    out.update(_emit_only(episodes))
    return out


if __name__ == "__main__":
    import json
    import sys

    print(json.dumps(run(quick="--quick" in sys.argv), indent=2))

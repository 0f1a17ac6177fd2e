"""Does the avoid prompt lower the cost, episode by episode? A paired prompt ablation.

    .venv/bin/python scripts/paired_ablation.py recordings/RUN[/checkpoints/step-N.pt] [--seeds 0 1 2]

`radt-lab eval --prompt z0|no-avoid` gives each prompt's MNC as mean ± std over evaluation seeds;
with maze's MNC carried by a few episodes whose path crosses a circle, that std is as large as the
effect. Here every episode is rolled out under each prompt (task: the env's regions with z = 1; z0:
the same with z = 0; no-avoid: the goal alone) on the same episode seeds, so the same start, goal and
regions, and the per-episode MNC differences are summed up: mean ± standard error, and in how many
episodes the task prompt cost less / more. The cost always counts the env's regions.
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from radt.evaluate import (episode_seeds, policy_env_kwargs, prompt_args, resolve_checkpoint, rollout,
                           suite_settings)
from radt.policy import Policy


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("target", help="a run directory or a checkpoint .pt")
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--episodes", type=int, default=60)
    ap.add_argument("--json", default=None, help="also write the figures here")
    a = ap.parse_args(argv)
    ckpt, _ = resolve_checkpoint(a.target)
    policy = Policy.from_checkpoint(ckpt)
    env = policy.spec.name
    if not policy.spec.suite_key:
        raise SystemExit(f"{env}: no avoid regions drawn by the env to ablate (fetch and maze only)")
    env_kwargs = policy_env_kwargs(policy)
    options = suite_settings(env, "in_dist")[0]
    seeds = [s for e in a.seeds for s in episode_seeds(e, a.episodes)]
    per = {}
    for prompt in ("task", "z0", "no-avoid"):
        ro = rollout(policy, env, seeds, options, env_kwargs=env_kwargs, **prompt_args(env, prompt))
        per[prompt] = {"mnc": ro.mnc_per_episode, "success": ro.success.astype(float)}
    scale = policy.spec.mnc_scale
    out = {"checkpoint": str(ckpt), "step": policy.step, "setting": options, "episodes": len(seeds),
           "mnc": {p: float(v["mnc"].mean()) for p, v in per.items()},
           "success_rate": {p: float(v["success"].mean()) for p, v in per.items()}}
    print(f"{ckpt} (step {policy.step}), {options}, {len(seeds)} episodes (seeds {a.seeds} x {a.episodes})")
    for p in per:
        print(f"  {p:9}  MNC {out['mnc'][p] * scale:.3f}  SR {out['success_rate'][p]:.3f}")
    for other in ("no-avoid", "z0"):
        d = per["task"]["mnc"] - per[other]["mnc"]  # < 0: the task prompt cost less in that episode
        se = d.std(ddof=1) / np.sqrt(len(d)) if len(d) > 1 else float("nan")
        out[f"task_minus_{other}"] = {"mean": float(d.mean()), "se": float(se), "lower": int((d < 0).sum()),
                                      "higher": int((d > 0).sum()), "equal": int((d == 0).sum())}
        print(f"  task - {other:8}  MNC {d.mean() * scale:+.3f} ± {se * scale:.3f} (s.e.)   the task prompt cost "
              f"less in {(d < 0).sum()}, more in {(d > 0).sum()}, the same in {(d == 0).sum()} episodes")
    if policy.spec.mnc_scale != 1:
        print(f"  (MNC in units of {1 / scale:g})")
    if a.json:
        from radt.io import write_json

        write_json(a.json, out)
    else:
        print(json.dumps({k: out[k] for k in ("task_minus_no-avoid", "task_minus_z0")}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

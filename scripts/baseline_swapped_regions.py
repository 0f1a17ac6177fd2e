"""Does a baseline read the avoid regions in its state? Evaluate its chosen checkpoint twice: once on
its own regions, once with each episode shown its neighbour's regions (np.roll over the batch, so the
regions are in-distribution but are not the ones the cost counts). Same episodes and seeds both times.

    .venv/bin/python scripts/baseline_swapped_regions.py recordings/wgcsl-maze-s0 [--seeds 0 1 2]

A policy that avoids has a lower MNC on its own regions; a goal-only policy has about the same MNC.
"""

from __future__ import annotations

import argparse
import json

import numpy as np
import torch

from radt.baselines.common import GoalPolicy
from radt.evaluate import episode_seeds, pad_boxes, resolve_checkpoint, rollout


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("run", help="a baseline run directory or checkpoint")
    p.add_argument("--episodes", type=int, default=60)
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    a = p.parse_args(argv)
    torch.set_num_threads(1)
    ckpt, _ = resolve_checkpoint(a.run)
    policy = GoalPolicy.from_checkpoint(ckpt)
    free = policy.spec.free_box()

    def swapped(infos):
        goal = np.stack([i["goal_state"] for i in infos]).astype(np.float32)
        boxes, mask = pad_boxes([np.asarray(i["avoid_boxes"], np.float32) for i in infos], free)
        return goal, np.roll(boxes, 1, axis=0), np.roll(mask, 1, axis=0)

    out = {"checkpoint": str(ckpt)}
    for name, override in (("own", None), ("swapped", swapped)):
        m = [
            rollout(
                policy,
                policy.task.env,
                episode_seeds(s, a.episodes),
                policy.task.env_options(),
                prompt_override=override,
            ).metrics()
            for s in a.seeds
        ]
        out[name] = {
            k: [float(np.mean([x[k] for x in m])), float(np.std([x[k] for x in m]))] for k in ("mnc", "success_rate")
        }
    print(json.dumps(out, indent=2))
    return out


if __name__ == "__main__":
    main()

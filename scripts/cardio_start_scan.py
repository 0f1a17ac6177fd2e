"""Where does a cardio policy do the paper's Scenario 1? The visitation protocol from many starts.

    .venv/bin/python scripts/cardio_start_scan.py radt/checkpoints/cardio/model.pt --starts 60 --json scan.json

From the paper's start (000000000000000) no policy that takes the shortest way passes one state in
most of its trajectories (the first flip lands on it with probability 0.502, REPRODUCTION.md), so the
Scenario 1 precondition cannot hold there. This runs the protocol (radt.evaluate.cardio_protocol:
goal alone, the most visited intermediate state as the avoid token at z = 1, the same at z = 0) from
`--starts` distinct states of the policy's dataset, drawn by how often the random data is in them
(the stable attractors left out: `radt-lab eval --starts attractors` has those), toward both goals,
and prints every pair whose goal-only trajectories pass one state in at least `--share` of them, with
the exact best possible (cardiogenesis.reach_avoid_optimum). Re-measure a pair with
`radt-lab eval CKPT --starts STATE --seeds 0 1 2 --episodes 200`.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def data_starts(dataset, n: int, seed: int = 0, leave_out=()) -> list[tuple[str, int]]:
    """n distinct states of the dataset (as 0/1 strings) with their counts, drawn without replacement
    with probability proportional to how often the data is in them; `leave_out` never drawn."""
    s = (np.asarray(dataset.valid_states()) > 0.5).astype(np.uint8)
    keys, counts = np.unique(s, axis=0, return_counts=True)
    names = ["".join(map(str, k)) for k in keys]
    leave_out = set(leave_out)
    pool = [i for i, name in enumerate(names) if name not in leave_out]
    if not pool:
        raise SystemExit("no data state left to start from")
    p = counts[pool] / counts[pool].sum()
    pick = np.random.default_rng(seed).choice(pool, size=min(n, len(pool)), replace=False, p=p)
    return [(names[i], int(counts[i])) for i in pick]


def main(argv=None) -> int:
    from radt.data.dataset import Dataset
    from radt.evaluate import CARDIO_GOALS, cardio_protocol, cardio_starts, optimum_summary, resolve_checkpoint
    from radt.io import write_json
    from radt.policy import Policy

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("target", help="a cardio run directory or checkpoint .pt")
    ap.add_argument("--starts", type=int, default=60, help="data states to start from")
    ap.add_argument("--episodes", type=int, default=60, help="episodes per phase")
    ap.add_argument("--seed", type=int, default=0, help="evaluation seed (and the draw of the starts)")
    ap.add_argument("--share", type=float, default=0.6, help="goal-only share that makes a candidate")
    ap.add_argument("--data", default=None, help="the dataset to draw starts from (default: the policy's)")
    ap.add_argument("--json", default=None, help="write every pair's figures here")
    a = ap.parse_args(argv)
    ckpt, _ = resolve_checkpoint(a.target)
    policy = Policy.from_checkpoint(ckpt, expect_env="cardio")
    path = a.data or (policy.config.get("data") or {}).get("path")
    if not path or not Path(path).is_dir():
        raise SystemExit(
            f"--data: {path!r} is no dataset folder; give the cardio dataset to draw starts from "
            "(`radt-lab collect cardio --out data/cardio` makes one)"
        )
    data = Dataset.load(path)
    starts = data_starts(data, a.starts, a.seed, leave_out=cardio_starts("attractors"))
    print(f"{ckpt}: {len(starts)} starts, {a.episodes} episodes per phase, seed {a.seed}", flush=True)
    rows = []
    for start, count in starts:
        res = cardio_protocol(policy, episodes=a.episodes, seeds=(a.seed,), starts=(start,), optimum=False)
        for sc in res["scenarios"]:
            if "no_avoid" not in sc:
                continue  # the start is this goal
            row = {
                "goal": sc["goal"],
                "start": start,
                "data_count": count,
                "avoid_state": sc["avoid_state"],
                **{ph: sc[ph] for ph in ("no_avoid", "avoid", "avoid_z0")},
            }
            if sc["no_avoid"]["percent_visited"] >= a.share and sc["avoid_state"] != start:
                row["optimum"] = optimum_summary(start, sc["goal_state"], sc["avoid_state"])
            rows.append(row)
    inter = [r for r in rows if r["avoid_state"] != r["start"]]
    na, z1, z0 = (np.array([r[ph]["percent_visited"] for r in inter]) for ph in ("no_avoid", "avoid", "avoid_z0"))
    if inter:
        print(
            f"{len(inter)} pairs with an intermediate state (goals {', '.join(CARDIO_GOALS)}): visited "
            f"{na.mean():.0%} goal only, {z1.mean():.0%} with the token, {z0.mean():.0%} at z = 0; the token "
            f"halves it or better in {(z1 <= na / 2).sum()}, keeps it <= 10% in {(z1 <= 0.1).sum()}"
        )
    print(f"pairs whose goal-only trajectories pass one state in >= {a.share:.0%}:")
    for r in sorted((r for r in rows if "optimum" in r), key=lambda r: r["avoid"]["percent_visited"]):
        o = r["optimum"]
        print(
            f"  {r['goal']:8} from {r['start']}: {r['avoid_state']} visited {r['no_avoid']['percent_visited']:.0%} / "
            f"{r['avoid']['percent_visited']:.0%} / {r['avoid_z0']['percent_visited']:.0%} (goal only / z = 1 / z = 0), "
            f"SR {r['avoid']['success_rate']:.2f}, length {r['no_avoid']['length_mean']:.1f} -> "
            f"{r['avoid']['length_mean']:.1f}; best possible {o['reach_avoid']:.2f} "
            f"({o['steps_to_90_avoid']} steps to 90%, goal only {o['steps_to_90']})"
        )
    if a.json:
        write_json(a.json, {"checkpoint": str(ckpt), "seed": a.seed, "episodes": a.episodes, "pairs": rows})
    return 0


if __name__ == "__main__":
    sys.exit(main())

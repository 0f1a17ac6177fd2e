"""One command for a machine with a GPU: collect fetch, train configs/fetch.yaml with the on-path
prompts for a fixed wall budget, evaluate the default suite with the prompt ablations, write one JSON.

    python scripts/gpu_reproduce.py --out result.json                    # 1 GPU, 16 cores: under 10 minutes
    python scripts/gpu_reproduce.py --out /tmp/r.json --tiny              # the same path at toy sizes (CPU, tests)

Collection is the paper's 2M random-policy steps with `--workers` processes (resumable: a rerun
reuses finished shards); training is the paper-scale model (4 layers, 4 heads, 256 wide, batch 128)
with the settings the fetch-small preset found (on-path prompts, box-free prompts, the constrained
box token, the box-relative state features), stopped after `--minutes` of training wall time
(`train.max_minutes`), CUDA with bf16 autocast and torch.compile when present. The JSON holds the
machine, the timings, the training curve's evaluations and, for the chosen checkpoint, the default
suite (box widths 0.16-0.24) under the task prompt, z = 0 and no avoid token.
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

# what the fetch-small runs of issue #11 trained with, on the paper's model
RECIPE = [
    "relabel.sampler=path",
    "relabel.box_free_fraction=0.3",
    "relabel.random_prefix=true",
    "relabel.prefix_sampling=loguniform",
    "model.box_token=constrained",
    "model.box_relative=true",
    "model.max_timestep=64",
    "train.ckpt_every=1000",
    "train.eval_episodes=60",
]
TINY = [
    "model.n_layer=1",
    "model.n_head=2",
    "model.embed_dim=16",
    "train.batch_size=8",
    "train.ckpt_every=5",
    "train.eval_episodes=4",
    "train.log_every=5",
    "train.steps=10",
    "relabel.path_windows=4",
]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", required=True, help="the JSON to write")
    ap.add_argument("--data", default="data/fetch-2m", help="dataset folder (collected if missing)")
    ap.add_argument("--steps", type=int, default=2_000_000, help="transitions to collect")
    ap.add_argument("--workers", type=int, default=16)
    ap.add_argument("--minutes", type=float, default=8.0, help="training wall budget")
    ap.add_argument("--episodes", type=int, default=60)
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--root", default="recordings", help="where the run directory goes")
    ap.add_argument("--tiny", action="store_true", help="toy sizes: checks the path end to end on a CPU")
    ap.add_argument("overrides", nargs="*", help="more key=value config overrides")
    a = ap.parse_args(argv)

    import torch

    from radt.config import load
    from radt.data.collect import collect
    from radt.data.dataset import Dataset, DatasetError
    from radt.evaluate import evaluate
    from radt.io import write_json
    from radt.policy import Policy
    from radt.train import train

    if a.tiny:
        a.steps, a.workers, a.episodes, a.seeds = min(a.steps, 1000), 1, 4, a.seeds[:1]
    result = {
        "command": " ".join([Path(sys.argv[0]).name] + (argv if argv is not None else sys.argv[1:])),
        "machine": {
            "python": platform.python_version(),
            "torch": torch.__version__,
            "cuda": torch.cuda.get_device_name(0) if torch.cuda.is_available() else None,
            "cpus": __import__("os").cpu_count(),
        },
    }
    t0 = time.time()
    try:
        ds = Dataset.load(a.data)
        if ds.n_steps < a.steps:
            raise DatasetError("short")
    except (DatasetError, FileNotFoundError):
        ds = collect("fetch", steps=a.steps, out=a.data, workers=a.workers, overwrite=Path(a.data).exists())
    result["collect"] = {"steps": int(ds.n_steps), "workers": a.workers, "seconds": round(time.time() - t0, 1)}

    overrides = [
        f"data.path={a.data}",
        f"data.steps={a.steps}",
        f"run.root={a.root}",
        f"train.max_minutes={a.minutes}",
        *RECIPE,
        *(TINY if a.tiny else []),
        *a.overrides,
    ]
    if torch.cuda.is_available():
        overrides.append("train.compile=true")
    cfg = load(ROOT / "configs" / "fetch.yaml", overrides)
    cfg.run.preset = "fetch-gpu"
    t1 = time.time()
    run = train(cfg, progress=not a.tiny)
    lines = [json.loads(x) for x in (run / "metrics.jsonl").read_text().splitlines() if x.strip()]
    trains = [x for x in lines if x.get("kind") == "train"]
    result["train"] = {
        "run": str(run),
        "seconds": round(time.time() - t1, 1),
        "steps": trains[-1]["step"] if trains else 0,
        "steps_per_s": trains[-1].get("steps_per_s") if trains else None,
        "evals": [x for x in lines if x.get("kind") == "eval"],
        "overrides": overrides,
    }

    t2 = time.time()
    policy = Policy.from_checkpoint(run / "model.pt", expect_env="fetch")
    result["chosen_step"] = policy.step
    result["eval"] = {
        p: evaluate(policy, "fetch", suite="default", episodes=a.episodes, seeds=a.seeds, prompt=p)
        for p in ("task", "z0", "no-avoid")
    }
    result["eval_seconds"] = round(time.time() - t2, 1)
    result["total_seconds"] = round(time.time() - t0, 1)
    write_json(a.out, result)
    for p, r in result["eval"].items():
        cells = "  ".join(
            f"w={s['setting']['box_width']:.2f} MNC {s['mnc']:.3f} SR {s['success_rate']:.2f}" for s in r["settings"]
        )
        print(f"{p:9} {cells}")
    print(f"wrote {a.out} ({result['total_seconds']:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())

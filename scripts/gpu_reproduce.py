"""One command for a machine with a GPU: collect an env's data, train the paper-sized model with the
recipe this project's CPU runs found for a fixed wall budget, evaluate it with the prompt ablations,
write one JSON.

    python scripts/gpu_reproduce.py --out result.json                    # fetch; 1 GPU, 16 cores: under 10 minutes
    python scripts/gpu_reproduce.py --env maze --out maze.json --minutes 8
    python scripts/gpu_reproduce.py --env cardio --out cardio.json
    python scripts/gpu_reproduce.py --out /tmp/r.json --tiny              # the same path at toy sizes (CPU, tests)

Collection is the paper's random-policy data (fetch 2M steps, maze 1M, cardio 60k) with `--workers`
processes (resumable: a rerun reuses finished shards). Training is the paper's model size for the env
(fetch 4/4/256, maze and cardio 6/6/384) with the settings the `*-small` presets found (fetch: the
on-path and box-free prompts, the constrained box token, the box-relative state features; maze: its
preset's corridor prompts, goal-relative states, the entering-step weight, decoded with z-guidance 4
and action gain 4 as the shipped maze checkpoint is; cardio: its preset's on-path prompts and Hamming
tokens, z-guidance 1), stopped after `--minutes` of training wall time (`train.max_minutes`), CUDA with
bf16 autocast and torch.compile when present. The JSON holds the machine, the timings, the training
curve's evaluations and, for the chosen checkpoint, the suite (fetch: box widths 0.16-0.24; maze: its
training setting, 1 circle; cardio: the visitation protocol) under each prompt ablation.
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

# Per env: the config the run starts from, the data the paper collected, what the CPU presets found
# (on the paper's model size), the suite evaluated and its prompt ablations.
ENVS = {
    "fetch": {  # what the fetch-small runs of issue #11 trained with, on the paper's model
        "config": "fetch.yaml",
        "steps": 2_000_000,
        "data": "data/fetch-2m",
        "recipe": [
            "relabel.sampler=path",
            "relabel.box_free_fraction=0.3",
            "relabel.random_prefix=true",
            "relabel.prefix_sampling=loguniform",
            "model.box_token=constrained",
            "model.box_relative=true",
            "model.max_timestep=64",
            "train.ckpt_every=1000",
            "train.eval_episodes=60",
        ],
        "suite": "default",
        "prompts": ("task", "z0", "no-avoid"),
    },
    "maze": {  # the maze-small preset (and the shipped checkpoint's decay and decoding) at the paper's size
        "config": "maze-small.yaml",
        "steps": 1_000_000,
        "data": "data/maze",
        "recipe": [
            "model.n_layer=6",
            "model.n_head=6",
            "model.embed_dim=384",
            "train.batch_size=32",
            "train.lr=1e-4",
            "train.steps=50000",
            "train.T_0=50000",
            "train.box_ahead_weight=4",
            "model.z_guidance=4",
            "model.action_gain=4",
            "train.eval_on_path=true",
        ],
        "suite": "in_dist",
        "prompts": ("task", "z0", "no-avoid"),
    },
    "cardio": {  # the cardio-small preset at the paper's size, decoded as the shipped checkpoint is
        "config": "cardio-small.yaml",
        "steps": 60_000,
        "data": "data/cardio",
        "recipe": ["model.n_layer=6", "model.n_head=6", "model.embed_dim=384", "model.z_guidance=1"],
        "suite": "default",
        "prompts": ("task",),  # the visitation protocol is its own with/without-avoid-token comparison
    },
}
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
    ap.add_argument("--env", default="fetch", choices=sorted(ENVS))
    ap.add_argument("--data", default=None, help="dataset folder, collected if missing (default: the env's)")
    ap.add_argument("--steps", type=int, default=None, help="transitions to collect (default: the paper's)")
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
    from radt.evaluate import evaluate, markdown_table, policy_env_kwargs
    from radt.io import write_json
    from radt.policy import Policy
    from radt.train import train

    env = ENVS[a.env]
    a.data = a.data or env["data"]
    a.steps = a.steps or env["steps"]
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
        ds = collect(a.env, steps=a.steps, out=a.data, workers=a.workers, overwrite=Path(a.data).exists())
    result["collect"] = {"steps": int(ds.n_steps), "workers": a.workers, "seconds": round(time.time() - t0, 1)}

    overrides = [
        f"data.path={a.data}",
        f"data.steps={a.steps}",
        f"run.root={a.root}",
        f"train.max_minutes={a.minutes}",
        *env["recipe"],
        *(TINY if a.tiny else []),
        *a.overrides,
    ]
    if torch.cuda.is_available():
        overrides.append("train.compile=true")
    cfg = load(ROOT / "configs" / env["config"], overrides)
    cfg.run.preset = f"{a.env}-gpu"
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
    policy = Policy.from_checkpoint(run / "model.pt", expect_env=a.env)
    result["chosen_step"] = policy.step
    result["eval"] = {
        p: evaluate(
            policy,
            a.env,
            suite=env["suite"],
            episodes=a.episodes,
            seeds=a.seeds,
            env_kwargs=policy_env_kwargs(policy),
            prompt=p,
        )
        for p in env["prompts"]
    }
    result["eval_seconds"] = round(time.time() - t2, 1)
    result["total_seconds"] = round(time.time() - t0, 1)
    write_json(a.out, result)
    for p, r in result["eval"].items():
        print(f"## {a.env}, prompt {p}\n\n{markdown_table(r)}\n")
    print(f"wrote {a.out} ({result['total_seconds']:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())

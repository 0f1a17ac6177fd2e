"""`make bench`: run every benchmark in one process, side by side, and write BENCHMARKS.md.

    python -m benchmarks.run            # full sizes
    python -m benchmarks.run --quick    # small sizes, for a smoke check
    python -m benchmarks.run --only collect relabel

Each benchmark measures our code against its baseline in the same run (these machines are shared
and noisy, so only ratios measured together mean much) and returns a dict of figures. The Markdown
written here names the command, the machine and every figure.
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import platform
import sys
import time
import traceback
from datetime import datetime, timezone
from pathlib import Path

# name -> (module, function, what it measures, target)
BENCHES = {
    "collect": ("benchmarks.collect_bench", "run", "random-policy collection: sharded parallel collector vs a plain "
                "single-env gymnasium loop (FetchReachObstacle); batch sampling from a 2M-step-shaped dataset",
                "speedup >= 1.7x on 2 cores"),
    "relabel": ("benchmarks.relabel_bench", "run", "trajectories relabeled per second, per sampler, on a 40k x 50 "
                "Fetch-shaped dataset (paired two-pass relabeling)", "contour: whole paired dataset < 60 s"),
    "train": ("benchmarks.model_bench", "train_throughput", "training throughput (tokens/s): RADT vs a reference "
              "Decision Transformer on transformers' GPT2Model at the same size", ">= 2x"),
    "eval": ("benchmarks.model_bench", "batched_vs_serial", "60-episode batched evaluation with the KV cache vs one "
             "episode at a time without a cache (model time)", ">= 10x"),
    "latency": ("benchmarks.model_bench", "rollout_latency", "one re-prompted 50-step fetch rollout with the cache, "
                "CPU latency", "p95 < 150 ms"),
    "record": ("benchmarks.record_bench", "run", "recording overhead of a 60-episode fetch evaluation with "
               "attention on, vs the same evaluation unrecorded", "< 10% extra wall time"),
    "lab": ("benchmarks.lab_bench", "run", "lab: drag end -> new path sent, fetch and maze, CPU", "fetch p95 < 300 ms"),
}


def machine() -> str:
    cpu = "unknown CPU"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    import torch

    mem = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") / 2**30
    return (f"{platform.node()}: {os.cpu_count()} cores ({cpu}), {mem:.0f} GiB, Python {platform.python_version()}, "
            f"torch {torch.__version__}, CUDA {'yes' if torch.cuda.is_available() else 'no'}")


def fmt(v) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    if isinstance(v, dict):
        return ", ".join(f"{k}={fmt(x)}" for k, x in v.items())
    return str(v)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--only", nargs="*", default=None, choices=sorted(BENCHES))
    ap.add_argument("--out", default="BENCHMARKS.md")
    a = ap.parse_args(argv)
    names = a.only or list(BENCHES)
    results = {}
    for name in names:
        mod, fn, what, target = BENCHES[name]
        print(f"[bench] {name}: {what}", flush=True)
        t0 = time.time()
        try:
            res = getattr(importlib.import_module(mod), fn)(quick=a.quick)
            results[name] = {"what": what, "target": target, "result": res, "seconds": time.time() - t0}
        except Exception as e:  # one failing benchmark must not hide the others
            traceback.print_exc()
            results[name] = {"what": what, "target": target, "error": f"{type(e).__name__}: {e}",
                             "seconds": time.time() - t0}
        print(f"[bench] {name}: {json.dumps(results[name].get('result', results[name].get('error')), default=str)}",
              flush=True)
    cmd = "python -m benchmarks.run " + " ".join(sys.argv[1:] if argv is None else argv)
    stamp = datetime.now(timezone.utc).isoformat(timespec="seconds")
    lines = ["# Benchmarks", "",
             "Written by `make bench` (`python -m benchmarks.run`; `--only NAME ...` reruns some sections and "
             "keeps the others). Last command: " f"`{cmd.strip()}`{' (quick sizes)' if a.quick else ''}.",
             f"Machine: {machine()}.",
             f"Date: {stamp}.", "",
             "Every ratio below was measured side by side within one benchmark run; each section names the "
             "run that measured it.", ""]
    for name, r in results.items():
        lines += [f"## {name}", "", r["what"] + ".", "", f"Target: {r['target']}.", ""]
        if "error" in r:
            lines += [f"**Failed:** `{r['error']}`", ""]
            continue
        lines += ["| figure | value |", "|---|---|"]
        lines += [f"| {k} | {fmt(v)} |" for k, v in r["result"].items()]
        lines += ["", f"Measured {stamp} by `{cmd.strip()}` ({r['seconds']:.0f} s).", ""]
    out = Path(a.out)
    if a.only and out.exists():  # keep the sections of benchmarks not rerun
        old = out.read_text().split("\n## ")
        kept = [s for s in old[1:] if s.split("\n", 1)[0].strip() not in results]
        if kept:
            lines += ["## " + s.rstrip() + "\n" for s in kept]
    out.write_text("\n".join(lines) + "\n")
    (out.with_suffix(".json")).write_text(json.dumps(results, indent=2, default=str))
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

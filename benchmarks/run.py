"""`make bench`: run every benchmark in one process, side by side, and write BENCHMARKS.md.

    python -m benchmarks.run            # full sizes
    python -m benchmarks.run --quick    # small sizes, for a smoke check
    python -m benchmarks.run --only collect relabel
    python -m benchmarks.run --render   # BENCHMARKS.md again from BENCHMARKS.json (after editing NOTES.md)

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
    "collect": (
        "benchmarks.collect_bench",
        "run",
        "random-policy collection: sharded parallel collector vs a plain "
        "single-env gymnasium loop (FetchReachObstacle); batch sampling from a 2M-step-shaped dataset",
        "speedup >= 1.7x on 2 cores",
    ),
    "relabel": (
        "benchmarks.relabel_bench",
        "run",
        "trajectories relabeled per second, per sampler, on a 40k x 50 "
        "Fetch-shaped dataset (paired two-pass relabeling)",
        "contour: whole paired dataset < 60 s",
    ),
    "train": (
        "benchmarks.model_bench",
        "train_throughput",
        "training throughput (tokens/s): RADT vs a reference "
        "Decision Transformer on transformers' GPT2Model at the same size",
        ">= 2x",
    ),
    "train_small": (
        "benchmarks.model_bench",
        "small_train_speed",
        "fetch-small's training step (its model and batch): fp32 against bf16 autocast (train.autocast=bf16), CPU",
        "kept if >= 1.1x, else fp32 stays the default",
    ),
    "eval": (
        "benchmarks.model_bench",
        "batched_vs_serial",
        "60-episode batched evaluation with the KV cache vs one episode at a time without a cache (model time)",
        ">= 10x",
    ),
    "latency": (
        "benchmarks.model_bench",
        "rollout_latency",
        "one re-prompted 50-step fetch rollout with the cache, CPU latency",
        "p95 < 150 ms",
    ),
    "record": (
        "benchmarks.record_bench",
        "run",
        "recording overhead of a 60-episode fetch evaluation with attention on, vs the same evaluation unrecorded",
        "< 10% extra wall time",
    ),
    "lab": (
        "benchmarks.lab_bench",
        "run",
        "lab: drag end -> new path sent, fetch and maze, counterfactuals on "
        "(and off, for what they add), 1 and 8 tabs, CPU",
        "fetch p95 < 150 ms, maze p95 < 300 ms (counterfactuals on); maze p95 with 8 tabs <= 3x one tab's",
    ),
    "gate": (
        "benchmarks.gate_bench",
        "run",
        "the avoidance gate from scratch: collect 200k fetch steps, train "
        "the fetch-small recipe 4,000 steps, MNC under the task / z0 / no-avoid prompts",
        "MNC(no-avoid) - MNC(task) >= 0.15 and MNC(z0) - MNC(task) >= 0.10 (in under 3 CPU-minutes: a slow test)",
    ),
    "sweep": (
        "benchmarks.sweep_bench",
        "run",
        "a 2-trial radt-lab sweep on a local Ray, one trial at a time, vs "
        "the same two trials run with radt-lab train (tiny maze data and model)",
        "reported (no target)",
    ),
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
    return (
        f"{platform.node()}: {os.cpu_count()} cores ({cpu}), {mem:.0f} GiB, Python {platform.python_version()}, "
        f"torch {torch.__version__}, CUDA {'yes' if torch.cuda.is_available() else 'no'}"
    )


def fmt(v) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    if isinstance(v, dict):
        return ", ".join(f"{k}={fmt(x)}" for k, x in v.items())
    return str(v)


# name -> (summary label, result -> (measured, met)): the summary table at the top of BENCHMARKS.md
SUMMARY = {
    "collect": (
        "collect: parallel collector vs plain gymnasium loop",
        lambda r: (f"{r['speedup']:.2f}x", r["speedup"] >= 1.7),
    ),
    "relabel": (
        "relabel: paired 40k-trajectory Fetch dataset, contour sampler",
        lambda r: (f"{r['fetch_contour_s']:.1f} s", r["fetch_contour_s"] < 60),
    ),
    "train": (
        "train: tokens/s vs GPT2Model Decision Transformer (paper fetch size 4/4/256)",
        lambda r: (
            f"{r['speedup']:.2f}x ({r['device']}, fp32"
            + (f"; both under bf16 autocast: {r['bf16_speedup']:.2f}x" if "bf16_speedup" in r else "")
            + (f"; compiled: {r['compiled_speedup']:.2f}x" if "compiled_speedup" in r else "")
            + ")",
            r["speedup"] >= 2,
        ),
    ),
    "eval": (
        "eval: 60 batched cached episodes vs serial uncached (model time)",
        lambda r: (f"{r['speedup']:.0f}x", r["speedup"] >= 10),
    ),
    "latency": (
        "latency: re-prompted 50-step fetch rollout, paper size, 1 thread",
        lambda r: (
            f"p95 {r['threads1_rollout_p95_ms']:.0f} ms (p50 {r['threads1_rollout_p50_ms']:.0f} ms)",
            r["threads1_rollout_p95_ms"] < 150,
        ),
    ),
    "record": (
        "record: 60-episode fetch evaluation with attention, recorded vs not",
        lambda r: (
            f"+{r['overhead_pct']:.1f}% (fastest of {r['repeats']}; medians "
            f"+{r.get('overhead_median_pct', float('nan')):.1f}%; the recording's own work "
            f"{r['recording_work_pct']:.1f}%)",
            r["overhead_pct"] < 10,
        ),
    ),
    "train_small": (
        "train_small: fetch-small steps/s, bf16 autocast vs fp32",
        lambda r: (
            f"{r.get('bf16_speedup', 1.0):.2f}x ({r['off_steps_per_s']} -> {r.get('bf16_steps_per_s', '-')} steps/s)",
            True,
        ),
    ),
    "gate": (
        "gate: the avoidance gate learned from scratch on this CPU",
        lambda r: (
            f"no-avoid - task {r['gate_no_avoid']:+.3f}, z0 - task {r['gate_z0']:+.3f} after "
            f"{r['train_steps']} steps ({r['train_s']:.0f} s)",
            r["gate_no_avoid"] >= 0.15 and r["gate_z0"] >= 0.10,
        ),
    ),
    "sweep": (
        "sweep: Ray Tune's overhead per trial against radt-lab train",
        lambda r: (
            f"+{r['overhead_per_trial_s']:.1f} s per trial ({r['ratio']:.2f}x for 2 tiny trials: "
            f"sweep {min(r['sweep_s']):.1f} s, train {min(r['train_s']):.1f} s)",
            True,
        ),
    ),
    "lab": (
        "lab: drag end -> new path, shipped checkpoints; maze with 8 tabs at once",
        lambda r: (
            f"fetch p95 {r['fetch_p95_ms']:.0f} ms, maze p95 {r['maze_p95_ms']:.0f} ms with counterfactuals "
            f"(they add {r.get('fetch_counterfactuals_add_p50_ms', float('nan')):.0f} / "
            f"{r.get('maze_counterfactuals_add_p50_ms', float('nan')):.0f} ms p50); 8 maze tabs "
            + (
                f"{r['maze_8clients_p95_ms']:.0f} ms, {r['maze_8_vs_1_p95']:.1f}x"
                if "maze_8_vs_1_p95" in r
                else "not measured"
            ),
            r["fetch_p95_ms"] < 150 and r["maze_p95_ms"] < 300 and r.get("maze_8_vs_1_p95", 0.0) <= 3.0,
        ),
    ),
}
NOTES = Path(__file__).with_name("NOTES.md")  # prose under the summary: how to read the figures


def summary_lines(sections: dict) -> list[str]:
    lines = ["## Summary", "", "| benchmark | target | measured | | measured on |", "|---|---|---|---|---|"]
    for name in BENCHES:
        if name not in sections:
            continue
        sec = sections[name]
        label, headline = SUMMARY.get(name, (name, None))
        if "error" in sec:
            lines.append(
                f"| {label} | {sec['target']} | failed: `{sec['error']}` | missed | {sec.get('measured', '?')} |"
            )
            continue
        try:
            if headline is None:
                raise KeyError(f"SUMMARY has no entry for {name!r}")
            measured, met = headline(sec["result"])
        except (KeyError, TypeError, ValueError) as e:  # a section written by an older harness
            measured, met = f"(no headline: {type(e).__name__} {e})", False
        lines.append(
            f"| {label} | {sec['target']} | {measured} | {'met' if met else 'missed'} | {sec.get('measured', '?')} |"
        )
    lines.append("")
    if NOTES.exists():
        lines += [NOTES.read_text().strip(), ""]
    return lines


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--only", nargs="*", default=None, choices=sorted(BENCHES))
    ap.add_argument("--out", default="BENCHMARKS.md")
    ap.add_argument("--render", action="store_true", help="rewrite the Markdown from the JSON, running nothing")
    a = ap.parse_args(argv)
    names = [] if a.render else (a.only or list(BENCHES))
    cmd = ("python -m benchmarks.run " + " ".join(sys.argv[1:] if argv is None else argv)).strip()
    results = {}
    for name in names:
        mod, fn, what, target = BENCHES[name]
        print(f"[bench] {name}: {what}", flush=True)
        t0 = time.time()
        stamp = datetime.now(timezone.utc).isoformat(timespec="seconds")
        sec = {"what": what, "target": target, "measured": stamp, "command": cmd, "quick": a.quick}
        try:
            sec["result"] = getattr(importlib.import_module(mod), fn)(quick=a.quick)
        except Exception as e:  # one failing benchmark must not hide the others
            traceback.print_exc()
            sec["error"] = f"{type(e).__name__}: {e}"
        sec["seconds"] = time.time() - t0
        results[name] = sec
        print(f"[bench] {name}: {json.dumps(sec.get('result', sec.get('error')), default=str)}", flush=True)
    out = Path(a.out)
    sections = {}
    if (a.only or a.render) and out.with_suffix(".json").exists():  # keep the sections of benchmarks not rerun
        try:
            sections = {k: v for k, v in json.loads(out.with_suffix(".json").read_text()).items() if k in BENCHES}
        except json.JSONDecodeError as e:
            print(f"[bench] {out.with_suffix('.json')} is not JSON ({e}); writing this run's sections only")
    sections.update(results)
    sections = {k: sections[k] for k in BENCHES if k in sections}
    lines = [
        "# Benchmarks",
        "",
        "Written by `make bench` (`python -m benchmarks.run`; `--only NAME ...` reruns some sections and "
        f"keeps the others; `--render` rewrites this page from BENCHMARKS.json). Last command: `{cmd}`"
        f"{' (quick sizes)' if a.quick else ''}.",
        f"Machine: {machine()}.",
        "",
        "Every ratio below was measured side by side within one benchmark run; each section names the "
        "run that measured it.",
        "",
    ]
    lines += summary_lines(sections)
    for name, r in sections.items():
        lines += [f"## {name}", "", r["what"] + ".", "", f"Target: {r['target']}.", ""]
        if "error" in r:
            lines += [f"**Failed:** `{r['error']}`", ""]
            continue
        lines += ["| figure | value |", "|---|---|"]
        lines += [f"| {k} | {fmt(v)} |" for k, v in r["result"].items()]
        quick = " (quick sizes)" if r.get("quick") else ""
        lines += [
            "",
            f"Measured {r.get('measured', '?')} by `{r.get('command', '?')}`{quick} ({r.get('seconds', 0):.0f} s).",
            "",
        ]
    from radt.io import atomic_write  # results survive a crash mid-write

    atomic_write(out, lambda f: f.write(("\n".join(lines) + "\n").encode()))
    atomic_write(out.with_suffix(".json"), lambda f: f.write(json.dumps(sections, indent=2, default=str).encode()))
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Learning curves and plots: a run's metrics as arrays, runs overlaid in one PNG, a sweep as parallel
coordinates.

    c = curves("recordings/a")    # {"train": {step, loss, ...}, "eval": {step, mnc, ...}, "chosen_step"}
    plot(["recordings/a", "recordings/b"], "docs/runs-compare.png")
    plot_parallel("recordings/maze-tune", "sweep.png")
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from radt.io import atomic_write
from radt.runs.comparison import SEED_KEYS, run_labels
from radt.runs.query import is_number
from radt.runs.read import check_run, summary
from radt.runs.sweeps import rank_sweep
from radt.runs.rundir import RunError

# the system figures each train line carries (radt.runs.system_figures; GPU memory only under CUDA)
SYSTEM_KEYS = ("cpu_percent", "rss_mb", "gpu_mem_mb", "gpu_mem_peak_mb")
TRAIN_KEYS = (
    "loss",
    "action_loss",
    "avoid_loss",
    "lr",
    "grad_norm",
    "steps_per_s",
    "tokens_per_s",
    "wall_time",
) + SYSTEM_KEYS
# the prompt ablations each checkpoint evaluation runs (train.eval_ablations): the gate
ABLATION_KEYS = ("mnc_z0", "mnc_no_avoid", "success_rate_z0", "success_rate_no_avoid")
EVAL_KEYS = ("mnc", "success_rate", "eval_seconds") + ABLATION_KEYS


def curves(run: str | Path) -> dict[str, Any]:
    """The run's learning curves as numpy arrays: {"train": {"step", loss parts, "lr", "grad_norm",
    "steps_per_s", "tokens_per_s", "wall_time"}, "eval": {"step", "mnc", "success_rate",
    "eval_seconds"}, "chosen_step": int | None}. A step logged twice (a crashed run's tail that a
    resume redid) keeps its latest line; a value a line lacks is NaN."""
    rd = check_run(run)
    by_kind: dict[str, dict[int, dict]] = {"train": {}, "eval": {}}
    for rec in rd.read_metrics():
        if rec.get("kind") in by_kind and "step" in rec:
            by_kind[rec["kind"]][int(rec["step"])] = rec
    out: dict[str, Any] = {}
    for kind, keys in (("train", TRAIN_KEYS), ("eval", EVAL_KEYS)):
        recs = [by_kind[kind][s] for s in sorted(by_kind[kind])]
        cols = {"step": np.array([r["step"] for r in recs], np.int64)}
        for k in keys:
            cols[k] = np.array([_num(r.get(k)) for r in recs], np.float64)
        out[kind] = cols
    chosen = rd.read_chosen()
    out["chosen_step"] = chosen.get("step") if chosen else None
    return out


def _num(v) -> float:
    try:
        return float(v)
    except (TypeError, ValueError):
        return math.nan


def smooth_ema(y: np.ndarray, weight: float) -> np.ndarray:
    """TensorBoard's debiased exponential moving average; NaNs are skipped, weight 0 is the identity."""
    if not 0.0 <= weight < 1.0:
        raise ValueError(f"smoothing weight {weight}: expected 0 <= weight < 1")
    out = np.full_like(y, np.nan, dtype=np.float64)
    acc, norm = 0.0, 0.0
    for i, v in enumerate(y):
        if np.isnan(v):
            continue
        acc = weight * acc + (1 - weight) * v
        norm = weight * norm + (1 - weight)
        out[i] = acc / norm
    return out


PANELS = (  # (curve kind, key, title, log scale)
    ("train", "action_loss", "action loss", True),
    ("train", "avoid_loss", "avoid-awareness loss (BCE)", False),
    ("train", "lr", "learning rate", False),
    ("train", "steps_per_s", "throughput (steps/s)", False),
    ("eval", "mnc", "MNC per checkpoint (task; dashed z = 0, dotted no box)", False),
    ("eval", "success_rate", "SR per checkpoint (task; dashed z = 0, dotted no box)", False),
)


def plot(
    run_paths: list[str | Path], out_png: str | Path, smooth: float = 0.6, dpi: int = 100, title: str | None = None
) -> Path:
    """Training and evaluation curves of one or more runs, overlaid (one colour per run), to a PNG.
    Train curves are drawn raw (faint) and EMA-smoothed; the chosen checkpoint is starred."""
    import matplotlib

    matplotlib.use("Agg")  # files only: never open a window, work without a display
    import matplotlib.pyplot as plt

    if not run_paths:
        raise RunError("plot needs at least one run")
    out_png = Path(out_png)
    if out_png.suffix.lower() != ".png":
        raise ValueError(f"--out {out_png}: expected a .png file name")
    paths = [Path(p) for p in run_paths]
    data = [curves(p) for p in paths]
    labels = run_labels(paths)
    fig, axes = plt.subplots(2, 3, figsize=(13, 6.8), dpi=dpi)
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for (kind, key, panel_title, log), ax in zip(PANELS, axes.flat):
        ax.set_title(panel_title, fontsize=10)
        ax.grid(alpha=0.3)
        ax.set_xlabel("step", fontsize=9)
        ax.tick_params(labelsize=8)
        for i, c in enumerate(data):
            col = colours[i % len(colours)]
            x, y = c[kind]["step"], c[kind][key]
            if not len(x) or np.all(np.isnan(y)):
                continue
            if kind == "train" and len(x) == 1:  # one logged point: a line would be invisible
                ax.plot(x, y, color=col, marker="o", ms=5, ls="none")
                ax.annotate("one point", (x[0], y[0]), textcoords="offset points", xytext=(6, 6), fontsize=8)
            elif kind == "train":
                if smooth > 0 and key != "lr":
                    ax.plot(x, y, color=col, alpha=0.25, lw=0.8)
                    ax.plot(x, smooth_ema(y, smooth), color=col, lw=1.5)
                else:
                    ax.plot(x, y, color=col, lw=1.5)
            else:
                for suffix, style in (("_z0", "--"), ("_no_avoid", ":")):  # the gate: does the model read z, the box?
                    ya = c[kind].get(key + suffix)
                    if ya is not None and not np.all(np.isnan(ya)):
                        ax.plot(x, ya, color=col, lw=1.2, ls=style, alpha=0.8)
                ax.plot(x, y, color=col, lw=1.5, marker="o", ms=3)
                if c["chosen_step"] is not None and c["chosen_step"] in set(x.tolist()):
                    j = int(np.flatnonzero(x == c["chosen_step"])[0])
                    ax.plot([x[j]], [y[j]], marker="*", ms=13, color=col, mec="black", mew=0.6, ls="none")
        if log and ax.lines:
            ys = np.concatenate([np.asarray(ln.get_ydata(), float) for ln in ax.lines])
            ys = ys[~np.isnan(ys)]
            if len(ys) and ys.min() > 0 and ys.max() / ys.min() > 10:  # log only pays off over a decade
                ax.set_yscale("log")
        if key == "success_rate":
            ax.set_ylim(-0.03, 1.03)
        if key == "mnc":  # a cost is never negative; keep zero at the bottom, visible when all runs are at 0
            top = max(ax.get_ylim()[1], 0.01)
            ax.set_ylim(-0.03 * top, top)
    # one legend entry per run, drawn or not, so a run with no metrics yet is visibly absent
    from matplotlib.lines import Line2D

    handles = [Line2D([], [], color=colours[i % len(colours)], lw=1.5) for i in range(len(paths))]
    legend = [
        lab if len(c["train"]["step"]) or len(c["eval"]["step"]) else f"{lab} (no metrics yet)"
        for lab, c in zip(labels, data)
    ]
    fig.legend(handles, legend, loc="lower center", ncol=min(len(legend), 4), fontsize=9, frameon=False)
    env = {summary(p)["env"] for p in paths}
    fig.suptitle(
        title or f"{', '.join(sorted(map(str, env)))}: {len(paths)} run(s); * = chosen checkpoint", fontsize=11
    )
    fig.tight_layout(rect=(0, 0.06, 1, 0.97))
    out_png.parent.mkdir(parents=True, exist_ok=True)
    atomic_write(out_png, lambda f: fig.savefig(f, format="png"))
    plt.close(fig)
    return out_png


def plot_parallel(sweep: str | Path, out_png: str | Path, root: str | Path = "recordings", dpi: int = 100) -> Path:
    """A sweep's trials as parallel coordinates: one axis per config key that differs between trials
    (a numeric key on a linear or, over a decade, log scale; any other key by its values, in order), then
    the chosen checkpoint's MNC and SR; one line per trial, coloured by its rank under the selection
    rule (best darkest). Trials without a chosen checkpoint are drawn grey up to the last key."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_png = Path(out_png)
    if out_png.suffix.lower() != ".png":
        raise ValueError(f"--out {out_png}: expected a .png file name")
    r = rank_sweep(sweep, root)
    trials = r["trials"]
    keys = [k for k in r["differing"] if k not in SEED_KEYS]
    axes_names = keys + ["MNC", "SR"]
    columns = [r["differing"][k] for k in keys] + [[t["mnc"] for t in trials], [t["success_rate"] for t in trials]]

    def scaled(values):
        """Values -> [0, 1] positions and tick labels for the axis."""
        nums = [v for v in values if is_number(v)]
        if nums and len(nums) == sum(v is not None for v in values):
            lo, hi = min(nums), max(nums)
            log = lo > 0 and hi / lo > 10
            f = (lambda x: math.log10(x)) if log else (lambda x: x)
            a, b = f(lo), f(hi)
            pos = [None if v is None else (0.5 if a == b else (f(v) - a) / (b - a)) for v in values]
            ticks = [(0.0 if a != b else 0.5, f"{lo:.3g}"), (1.0, f"{hi:.3g}")] if a != b else [(0.5, f"{lo:.3g}")]
            return pos, ticks
        labels = sorted({json.dumps(v, sort_keys=True) for v in values if v is not None})
        step = 1.0 / max(len(labels) - 1, 1)
        where_ = {lab: (i * step if len(labels) > 1 else 0.5) for i, lab in enumerate(labels)}
        pos = [None if v is None else where_[json.dumps(v, sort_keys=True)] for v in values]
        return pos, [(where_[lab], lab.strip('"')) for lab in labels]

    scaled_cols = [scaled(c) for c in columns]
    rank_of = {i: e["rank"] for e in r["ranking"] for i in e["runs"]}
    n_ranks = max([e["rank"] for e in r["ranking"]] or [1])
    cmap = plt.get_cmap("viridis")
    fig, ax = plt.subplots(figsize=(max(6.0, 1.6 * len(axes_names)), 4.8), dpi=dpi)
    xs = list(range(len(axes_names)))
    for i, t in enumerate(trials):
        ys = [col[0][i] for col in scaled_cols]
        done = t["mnc"] is not None
        colour = cmap(0.85 * (rank_of.get(i, n_ranks) - 1) / max(n_ranks - 1, 1)) if done else (0.6, 0.6, 0.6, 0.8)
        pts = [(x, y) for x, y in zip(xs, ys) if y is not None]
        ax.plot(
            [p[0] for p in pts],
            [p[1] for p in pts],
            color=colour,
            lw=2.2 if rank_of.get(i) == 1 else 1.2,
            alpha=0.9,
            marker="o",
            ms=3,
            zorder=3 if rank_of.get(i) == 1 else 2,
        )
    for x, (_, ticks) in zip(xs, scaled_cols):
        ax.axvline(x, color="black", lw=0.8, zorder=1)
        for y, label in ticks:
            ax.annotate(label, (x, y), textcoords="offset points", xytext=(4, 0), fontsize=7, va="center")
    ax.set_xticks(xs, axes_names, fontsize=8, rotation=20)
    ax.set_yticks([])
    ax.set_ylim(-0.05, 1.05)
    ax.set_xlim(-0.2, len(axes_names) - 0.6)
    for side in ("top", "right", "left"):
        ax.spines[side].set_visible(False)
    ax.set_title(f"sweep {r['sweep']}: {len(trials)} trials, darker = better under the selection rule", fontsize=10)
    fig.tight_layout()
    atomic_write(out_png, lambda f: fig.savefig(f, format="png"))
    plt.close(fig)
    return out_png

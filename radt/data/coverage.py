"""Coverage: do the relabeled training prompts pose the task the evaluator asks for?

    cov = prompt_coverage(dataset, spec, cfg.relabel)        # or `radt-lab dataset relabel-stats DATA --coverage`
    print(format_coverage(cov)); plot_coverage(cov, "coverage.png")

For the training prompts (per z) and for the evaluator's in-distribution task prompts (z = 1, seeds 0-2)
side by side, relative to each prompt's own start and goal, in the box dimensions:
- box width quantiles (the largest edge of the widest box);
- the share of prompts with a box across the route start -> goal (`crossing`): the straight segment,
  or in the maze the corridor (relabel.path_route, radt.data.on_path.route_points);
- the share with the goal inside a box (an infeasible task);
- the share of the evaluator's kind: a box at least `wide` wide across the segment;
- how well z can be guessed from the geometry alone: a histogram classifier (the majority z of each
  geometry bin, fitted on 80% of the prompts and scored on the other 20%). 50% means z carries
  information the geometry does not, so the model must read it; near 100% means z is redundant.
For a discrete space (cardio) a box is one state and a segment means nothing; there the evaluated
prompt (radt.evaluate.cardio_protocol) is "an intermediate state that the goal-only policy passes
through on its way, z = 1", and `discrete_coverage` reports, for prompts drawn as the trainer draws
them (BatchSampler, the config's whole mixture), per z and per source (the config's sampler, the
on-path pool, box-free), the share whose avoid state A lies on a common way from the window's start
s0 to its goal g in the data (on a shortest path of the data's transition graph,
d(s0, A) + d(A, g) == d(s0, g), or visited by the window itself; A neither s0 nor g), the share
whose A is s0 or g, and how well z is guessed from A alone (majority z per state, held out).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from radt import boxes as boxlib
from radt.config import RelabelConfig
from radt.data.on_path import geometry, resolve_route, route_points
from radt.boxes import pad_boxes
from radt.envs import SHARED_POOL, ReachAvoidSpec, episode_seeds, suite_settings

_EVAL_EPISODES = 60
_EVAL_SEEDS = (0, 1, 2)
# a discrete space's training prompts: batches drawn as the trainer draws them (a few hundred give
# ~20k prompts, shares to within a percent)
_BATCHES = 300


def in_dist_options(spec: ReachAvoidSpec) -> dict:
    """The evaluator's training setting (its `in_dist` suite)."""
    return suite_settings(spec.name, "in_dist")[0]


def _geo_of(start, goal, boxes, mask, spec: ReachAvoidSpec, route: str) -> dict:
    dims = list(spec.box_dims)
    lo, hi = boxlib.split(boxes)
    return geometry(lo[..., dims], hi[..., dims], route_points(start[:, dims], goal[:, dims], spec, route), mask)


def evaluator_prompts(spec: ReachAvoidSpec, options: dict, episodes: int = _EVAL_EPISODES, seeds=_EVAL_SEEDS) -> dict:
    """The evaluator's own task prompts: start state, goal state, boxes (as `rollout` prompts them)."""

    env = SHARED_POOL.get(spec.name, 1)[0]
    starts, goals, box_list = [], [], []
    for s in seeds:
        for seed in episode_seeds(s, episodes):
            obs, info = env.reset(seed=int(seed), options=dict(options))
            starts.append(obs), goals.append(info["goal_state"]), box_list.append(np.asarray(info["avoid_boxes"]))
    boxes, mask = pad_boxes(box_list, spec.free_box())
    return {
        "start": np.stack(starts).astype(np.float32),
        "goal": np.stack(goals).astype(np.float32),
        "boxes": boxes,
        "box_mask": mask,
    }


def _features(g: dict) -> np.ndarray:
    """Geometry bins for the histogram classifier (400: crossing, width quartile, offset and segment
    length in widths, goal inside); on the order of the on-path sampler's balance bins, so that a
    hundred thousand prompts fill them and a guess is not noise."""
    wb = np.digitize(g["width"], np.quantile(g["width"], [0.25, 0.5, 0.75]))
    ob = np.digitize(np.minimum(g["offset"], 1e6), [0.25, 0.5, 1.0, 2.0])
    sb = np.digitize(np.minimum(g["seglen"], 1e6), [0.5, 1.0, 2.0, 3.0])
    return (((g["crossing"] * 4 + wb) * 5 + ob) * 5 + sb) * 2 + g["goal_inside"]


def z_from_geometry(g: dict, z: np.ndarray, seed: int = 0) -> float:
    """Held-out accuracy of guessing z from the geometry bin (majority z per bin; unseen bins: the
    training split's majority)."""
    return z_from_key(_features(g), z, seed)


def z_from_key(key: np.ndarray, z: np.ndarray, seed: int = 0) -> float:
    """Held-out accuracy of guessing z from an integer key per prompt (a geometry bin, an avoid state):
    the majority z of each key on 80% of the prompts, scored on the other 20%; a key unseen in the 80%
    gets their overall majority."""
    key, z = np.asarray(key, np.int64), np.asarray(z)
    if len(z) < 10:
        return float("nan")
    rng = np.random.default_rng(seed)
    test = rng.random(len(z)) < 0.2
    ones = np.bincount(key[~test], weights=z[~test], minlength=key.max() + 1)
    n = np.bincount(key[~test], minlength=key.max() + 1)
    prior = z[~test].mean() >= 0.5
    guess = np.where(n[key[test]] > 0, ones[key[test]] * 2 >= n[key[test]], prior)
    return float((guess == z[test].astype(bool)).mean())


def _summary(g: dict, z: np.ndarray | None, wide: float) -> dict:
    has_box = np.isfinite(g["offset"])
    out = {}
    for label, sel in (("z=1", None if z is None else z == 1), ("z=0", None if z is None else z == 0)):
        m = has_box if sel is None else (has_box & sel)
        if z is None and label == "z=0":
            continue
        w = g["width"][m]
        out[label] = {
            "prompts": int(m.sum()),
            "width_q10_50_90": [float(x) for x in np.quantile(w, [0.1, 0.5, 0.9])] if len(w) else [],
            "crossing": float(g["crossing"][m].mean()) if m.any() else 0.0,
            "goal_inside": float(g["goal_inside"][m].mean()) if m.any() else 0.0,
            "evaluator_kind": float((g["crossing"] & (g["width"] >= wide))[m].mean()) if m.any() else 0.0,
        }
    return out


def prompt_coverage(
    dataset,
    spec: ReachAvoidSpec,
    cfg: RelabelConfig,
    options: dict | None = None,
    wide: float = 0.12,
    max_prompts: int = 200_000,
    batch_size: int = 64,
    batches: int = _BATCHES,
) -> dict[str, Any]:
    """Coverage of the training prompts `cfg` makes from `dataset` against the evaluator's prompts
    (a discrete space: `discrete_coverage`, from `batches` trainer batches of `batch_size`)."""
    from radt.data.relabel import make_prompts

    if spec.discrete:
        return discrete_coverage(dataset, spec, cfg, batch_size=batch_size, batches=batches)
    p = make_prompts(dataset, spec, cfg, cfg.seed)
    if len(p) > max_prompts:  # the statistics settle long before; the plot needs fewer still
        p = p.take(np.sort(np.random.default_rng(0).choice(len(p), max_prompts, replace=False)))
    start = np.asarray(dataset.states)[p.traj, p.start]
    g = _geo_of(start, p.goal, p.boxes, p.box_mask, spec, cfg.path_route)
    has_box = p.box_mask.any(1)
    options = in_dist_options(spec) if options is None else options
    ev = evaluator_prompts(spec, options)
    ge = _geo_of(ev["start"], ev["goal"], ev["boxes"], ev["box_mask"], spec, cfg.path_route)
    return {
        "env": spec.name,
        "route": resolve_route(spec, cfg.path_route),
        "sampler": cfg.sampler,
        "mix_sampler": cfg.mix_sampler,
        "mix_fraction": cfg.mix_fraction,
        "box_free_fraction": float((~has_box).mean()),
        "wide": wide,
        "evaluator_setting": dict(options),
        "train": _summary(g, p.z, wide),
        "evaluator": _summary(ge, None, wide),
        "z_from_geometry": z_from_geometry({k: v[has_box] for k, v in g.items()}, p.z[has_box]),
        "points": {
            "train_width": g["width"][has_box],
            "train_offset": g["offset"][has_box],
            "train_crossing": g["crossing"][has_box],
            "train_z": p.z[has_box],
            "eval_width": ge["width"],
            "eval_offset": ge["offset"],
            "eval_crossing": ge["crossing"],
        },
    }


# -- discrete state spaces (cardio) -------------------------------------------------------------------


def avoid_codes(boxes: np.ndarray, box_mask: np.ndarray, spec: ReachAvoidSpec) -> np.ndarray:
    """(P, N) int64 the state code (radt.data.on_path_discrete.state_codes) each real box of a discrete
    space's prompts holds, -1 in masked slots. A box must hold one lattice state: narrower than 1 in
    every gene (the samplers' fixed width 2 x state_margin)."""
    from radt.data.on_path_discrete import state_codes
    from radt.data.prompts import RelabelError

    boxes, box_mask = np.asarray(boxes), np.asarray(box_mask, bool)
    w = boxlib.widths(boxes)[box_mask]
    if w.size and w.max() >= 1.0:
        raise RelabelError(
            f"coverage: a {spec.name} avoid box {w.max():g} wide holds more than one state "
            "(expected widths below 1, i.e. relabel.state_margin < 0.5)"
        )
    codes = state_codes(np.rint(boxlib.centroid(boxes)))
    return np.where(box_mask, codes, -1)


def training_draw(
    dataset, spec: ReachAvoidSpec, cfg: RelabelConfig, batch_size: int = 64, batches: int = _BATCHES
) -> dict[str, np.ndarray]:
    """`batches` batches of `batch_size` prompts as the trainer draws them (BatchSampler with
    relabel.seed: paired or per_batch, with its on-path and box-free shares): traj, start, length,
    boxes, box_mask, z, and `pool` whether a row came from the on-path pool."""
    from radt.data.prompts import RelabelError
    from radt.data.relabel import BatchSampler

    if batch_size < 1 or batches < 1:
        raise RelabelError(f"coverage: batch_size {batch_size} and batches {batches}: both must be >= 1")
    bs = BatchSampler(dataset, spec, cfg, seed=cfg.seed, pad_to="batch", with_ahead=False)
    got = [bs.sample(batch_size) for _ in range(batches)]
    out = {k: np.concatenate([b[k] for b in got]) for k in ("traj", "start", "boxes", "box_mask", "z")}
    out["length"] = np.concatenate([b["traj_mask"].sum(1) for b in got]).astype(np.int64)
    out["pool"] = np.zeros(len(out["z"]), bool)
    if bs.path_pool is not None:  # a row is the pool's when its window and avoid state are one of the pool's
        pp = bs.path_pool
        key = lambda t, a, l, b, m: np.stack([t, a, l, avoid_codes(b, m, spec)[:, 0]], 1)  # noqa: E731
        rows = np.concatenate(
            [
                key(pp.traj, pp.start, pp.length, pp.boxes, pp.box_mask),
                key(out["traj"], out["start"], out["length"], out["boxes"], out["box_mask"]),
            ]
        )
        inv = np.unique(rows, axis=0, return_inverse=True)[1].ravel()
        out["pool"] = np.isin(inv[len(pp) :], inv[: len(pp)]) & out["box_mask"].any(1)
    return out


def _discrete_summary(common, shortest, visited, endpoint, z, sel) -> dict:
    out = {}
    for zv in (1, 0):
        m = sel & (z == zv)
        share = (lambda a: float(a[m].mean())) if m.any() else (lambda a: 0.0)  # noqa: E731
        out[f"z={zv}"] = {
            "prompts": int(m.sum()),
            "common_path": share(common),
            "shortest_path": share(shortest),
            "visited": share(visited & ~endpoint),
            "start_or_goal": share(endpoint),
            "elsewhere": share(~common & ~endpoint),
        }
    return out


def discrete_coverage(
    dataset, spec: ReachAvoidSpec, cfg: RelabelConfig, batch_size: int = 64, batches: int = _BATCHES
) -> dict[str, Any]:
    """Do the training prompts pose cardio's evaluated task? (see the module docstring). The way from
    s0 to g is the data's own: radt.data.on_path_discrete's transition graph and hop distances."""
    from radt.data.on_path_discrete import UNREACHABLE, state_codes, state_graph
    from radt.data.prompts import _check_data

    states, lengths = _check_data(dataset, spec)
    graph = state_graph(states, lengths)
    d = training_draw(dataset, spec, cfg, batch_size, batches)
    traj, start, length, z = d["traj"], d["start"], d["length"], d["z"]
    S = int(length.max(initial=0)) + 1
    idx = np.minimum(start[:, None] + np.arange(S)[None], (start + length)[:, None])  # held at the goal
    win = state_codes(states[traj[:, None], idx])  # (P, S)
    s0, g = win[:, 0], win[np.arange(len(z)), length]
    A = avoid_codes(d["boxes"], d["box_mask"], spec)  # (P, N)
    real = A >= 0
    pos = np.minimum(np.searchsorted(graph.codes, A), len(graph.codes) - 1)
    node = real & (graph.codes[pos] == A)  # an avoid state the data never visits is on no data path
    n0, ng = graph.nodes(s0), graph.nodes(g)
    via = graph.dist[n0[:, None], pos].astype(np.int32) + graph.dist[pos, ng[:, None]]
    direct = graph.dist[n0, ng].astype(np.int32)[:, None]
    endpoint = real & ((A == s0[:, None]) | (A == g[:, None]))
    shortest = node & (via == direct) & (direct < UNREACHABLE) & ~endpoint
    visited = real & (win[:, None, :] == A[:, :, None]).any(-1)
    common = (shortest | visited) & ~endpoint
    # a prompt poses the task when one of its avoid states does (the evaluated prompt has one)
    common, shortest, visited, endpoint = (a.any(1) for a in (common, shortest, visited, endpoint))
    has = real.any(1)
    key = np.unique(np.sort(A, axis=1), axis=0, return_inverse=True)[1].ravel()  # the set of avoid states
    mix = f"{cfg.sampler}" + (f" + {cfg.mix_sampler}" if cfg.mix_fraction else "")
    sources = {mix: has & ~d["pool"], "on-path pool": d["pool"]}
    by_source = {}
    for name, sel in sources.items():
        if sel.any():
            by_source[name] = {
                "share": float(sel.mean()),
                **_discrete_summary(common, shortest, visited, endpoint, z, sel),
                "z_from_state": z_from_key(key[sel], z[sel]),
            }
    return {
        "env": spec.name,
        "discrete": True,
        "sampler": cfg.sampler,
        "mode": cfg.mode,
        "mix_sampler": cfg.mix_sampler,
        "mix_fraction": cfg.mix_fraction,
        "path_fraction": cfg.path_fraction,
        "box_free_fraction": float((~has).mean()) if len(has) else 0.0,
        "batches": batches,
        "batch_size": batch_size,
        "prompts": int(len(z)),
        "graph": {"states": int(len(graph.codes)), "edges": int((graph.dist == 1).sum())},
        "train": _discrete_summary(common, shortest, visited, endpoint, z, has),
        "by_source": by_source,
        "z_from_state": z_from_key(key[has], z[has]),
    }


def _format_discrete(c: dict) -> str:
    mix = f" + {c['mix_fraction']:.0%} {c['mix_sampler']}" if c["mix_fraction"] else ""
    path = f" + {c['path_fraction']:.0%} on-path" if c["path_fraction"] else ""
    lines = [
        f"coverage  {c['env']}  sampler={c['sampler']}{mix}{path}  mode={c['mode']}  "
        f"(box-free prompts {c['box_free_fraction']:.1%})",
        f"  {c['prompts']} training prompts: {c['batches']} batches of {c['batch_size']} as the trainer draws "
        f"them; the data's transition graph: {c['graph']['states']} states, {c['graph']['edges']} edges",
        "  the evaluated task (cardio_protocol): avoid an intermediate state on the way from start to goal, z = 1",
        f"  {'':24}{'prompts':>8}  {'common path':>11}  {'shortest':>8}  {'visited':>8}  {'start/goal':>10}  "
        f"{'elsewhere':>9}  {'z from A':>8}",
    ]

    def row(label, r, zs=""):
        return (
            f"  {label:24}{r['prompts']:>8}  {r['common_path']:>11.1%}  {r['shortest_path']:>8.1%}  "
            f"{r['visited']:>8.1%}  {r['start_or_goal']:>10.1%}  {r['elsewhere']:>9.1%}  {zs:>8}"
        )

    for zv in ("z=1", "z=0"):
        lines.append(row(f"all {zv}", c["train"][zv], f"{c['z_from_state']:.1%}" if zv == "z=1" else ""))
    for name, s in c["by_source"].items():
        for zv in ("z=1", "z=0"):
            lines.append(row(f"{name} {zv}"[:24], s[zv], f"{s['z_from_state']:.1%}" if zv == "z=1" else ""))
    lines += [
        "  common path: A on a shortest path of the data's graph from the window's start s0 to its goal g",
        "  (d(s0, A) + d(A, g) == d(s0, g); 'shortest') or visited by the window ('visited'), A neither s0 nor g",
        f"  z guessed from the avoid state alone: {c['z_from_state']:.1%} on held-out prompts "
        "(50% = z must be read; the aim is <= 60%); per source in the last column",
    ]
    return "\n".join(lines)


def _plot_discrete(c: dict, out) -> None:
    """Per source and z, the share of prompts whose avoid state lies on a common path, is the window's
    start or goal, or lies elsewhere (stacked bars)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from radt.io import atomic_write

    rows = [(f"all {zv}", c["train"][zv]) for zv in ("z=1", "z=0")]
    rows += [(f"{n} {zv}", s[zv]) for n, s in c["by_source"].items() for zv in ("z=1", "z=0")]
    fig, ax = plt.subplots(figsize=(7, 0.45 * len(rows) + 1.6), dpi=110)
    y = np.arange(len(rows))[::-1]
    left = np.zeros(len(rows))
    for key, colour, label in (
        ("common_path", "tab:blue", "on a common path (the evaluated kind when z = 1)"),
        ("start_or_goal", "tab:orange", "the window's start or goal"),
        ("elsewhere", "tab:gray", "elsewhere"),
    ):
        v = np.array([r[key] for _, r in rows])
        ax.barh(y, v, left=left, color=colour, label=label)
        left += v
    ax.set_yticks(y, [f"{n} ({r['prompts']})" for n, r in rows], fontsize=8)
    ax.set_xlim(0, 1)
    ax.set_xlabel("share of prompts")
    ax.set_title(
        f"{c['env']}: where the training prompts' avoid state lies ({c['sampler']}, {c['mode']})\n"
        f"z from the avoid state alone {c['z_from_state']:.0%}",
        fontsize=10,
    )
    ax.legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    atomic_write(out, lambda f: fig.savefig(f, format="png"))
    plt.close(fig)


def format_coverage(c: dict) -> str:
    if c.get("discrete"):
        return _format_discrete(c)
    mix = f" + {c['mix_fraction']:.0%} {c['mix_sampler']}" if c["mix_fraction"] else ""
    lines = [
        f"coverage  {c['env']}  sampler={c['sampler']}{mix}  (box-free prompts {c['box_free_fraction']:.1%})",
        f"  against the evaluator's {c['evaluator_setting']} task prompts (z = 1, {_EVAL_EPISODES} episodes x "
        f"seeds {list(_EVAL_SEEDS)}); geometry relative to each prompt's {c.get('route', 'straight')} route "
        "start -> goal",
        f"  {'':14}{'prompts':>9}  {'width q10 / q50 / q90':>24}  {'crossing':>8}  {'goal in':>8}  "
        f"{'wide+crossing':>13}",
    ]
    rows = [
        ("train z=1", c["train"].get("z=1")),
        ("train z=0", c["train"].get("z=0")),
        ("evaluator", c["evaluator"].get("z=1")),
    ]
    for label, r in rows:
        if not r:
            continue
        q = " / ".join(f"{x:.3f}" for x in r["width_q10_50_90"]) if r["width_q10_50_90"] else "-"
        lines.append(
            f"  {label:14}{r['prompts']:>9}  {q:>24}  {r['crossing']:>8.1%}  {r['goal_inside']:>8.1%}  "
            f"{r['evaluator_kind']:>13.1%}"
        )
    lines.append(f"  wide+crossing: a box >= {c['wide']:g} wide across the route (the evaluator's kind)")
    lines.append(
        f"  z guessed from geometry alone: {c['z_from_geometry']:.1%} on held-out prompts "
        "(50% = z must be read; the aim is <= 60%)"
    )
    return "\n".join(lines)


def coverage_json(c: dict) -> dict:
    return {k: v for k, v in c.items() if k != "points"}


def plot_coverage(c: dict, out, max_points: int = 6000) -> None:
    """Relabeled boxes (by z) against the evaluator's: width against the centre's offset from the
    segment (in widths), crossing boxes filled."""
    if c.get("discrete"):
        return _plot_discrete(c, out)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from radt.io import atomic_write

    pts = c["points"]
    rng = np.random.default_rng(0)
    fig, ax = plt.subplots(figsize=(7, 4.5), dpi=110)
    for z, colour in ((0, "tab:red"), (1, "tab:blue")):
        idx = np.flatnonzero(pts["train_z"] == z)
        idx = rng.choice(idx, min(len(idx), max_points // 2), replace=False) if len(idx) else idx
        ax.scatter(
            np.minimum(pts["train_offset"][idx], 3),
            pts["train_width"][idx],
            s=3,
            alpha=0.25,
            c=colour,
            label=f"training prompts, z = {z}",
        )
    ax.scatter(
        np.minimum(pts["eval_offset"], 3), pts["eval_width"], s=22, marker="x", c="black", label="evaluator (z = 1)"
    )
    ax.set_xlabel("box centre's distance from the start -> goal segment (in box widths; clipped at 3)")
    ax.set_ylabel("box width")
    mix = f" + {c['mix_fraction']:.0%} {c['mix_sampler']}" if c["mix_fraction"] else ""
    ax.set_title(
        f"{c['env']}: relabeled avoid boxes ({c['sampler']}{mix}) against evaluated ones\n"
        f"z from geometry {c['z_from_geometry']:.0%}",
        fontsize=10,
    )
    ax.legend(fontsize=8, markerscale=2)
    fig.tight_layout()
    atomic_write(out, lambda f: fig.savefig(f, format="png"))
    plt.close(fig)


def task_reach(
    dataset,
    spec: ReachAvoidSpec,
    options: dict | None = None,
    start_radius: float | None = None,
    goal_radius: float | None = None,
) -> dict[str, Any]:
    """How often the random-policy data itself shows the evaluated tasks solved: for each of the
    evaluator's (start, goal) tasks, among the data trajectories that start within `start_radius` of
    its start, the share that come within `goal_radius` of its goal (the env's success distance) at
    some step, and the median step they first do. Low shares mean hindsight goals rarely look like
    the evaluated goals: the policy must extrapolate from short, nearby goals.
    Positions are the box dimensions (fetch: gripper xyz, maze: xy)."""
    dims = list(spec.box_dims)
    options = in_dist_options(spec) if options is None else options
    goal_radius = spec.success_distance if goal_radius is None else goal_radius
    start_radius = (spec.start_radius or spec.success_distance) if start_radius is None else start_radius
    ev = evaluator_prompts(spec, options)
    states, lengths = np.asarray(dataset.states), np.asarray(dataset.lengths)
    pos = states[..., dims]  # (E, T+1, k)
    valid = np.arange(pos.shape[1])[None] <= lengths[:, None]
    share, first = [], []
    for s0, g in zip(ev["start"][:, dims], ev["goal"][:, dims]):
        near = np.linalg.norm(pos[:, 0] - s0, axis=-1) <= start_radius
        if not near.any():
            share.append(np.nan)
            continue
        hit = (np.linalg.norm(pos[near] - g, axis=-1) <= goal_radius) & valid[near]
        reached = hit.any(1)
        share.append(float(reached.mean()))
        first += hit.argmax(1)[reached].tolist()
    share = np.asarray(share)
    dist = np.linalg.norm(ev["goal"][:, dims] - ev["start"][:, dims], axis=-1)
    return {
        "env": spec.name,
        "tasks": int(len(share)),
        "tasks_with_nearby_starts": int(np.isfinite(share).sum()),
        "start_radius": start_radius,
        "goal_radius": goal_radius,
        "reach_share_mean": float(np.nanmean(share)) if np.isfinite(share).any() else float("nan"),
        "reach_share_by_distance": {
            f"<= {d:g}": float(np.nanmean(share[dist <= d])) if np.isfinite(share[dist <= d]).any() else float("nan")
            for d in (0.5, 1.0, 2.0, 4.0)
        },
        "median_first_step": float(np.median(first)) if first else float("nan"),
    }


def plot_visitation(dataset, spec: ReachAvoidSpec, out, options: dict | None = None, bins: int = 60) -> None:
    """Where the data goes (a log-scale visitation heatmap over the first two box dimensions) with the
    evaluator's starts and goals on top."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from radt.io import atomic_write

    dims = list(spec.box_dims)[:2]
    s = dataset.valid_states()[:, dims]
    lo, hi = spec.state_low[dims], spec.state_high[dims]
    h, xe, ye = np.histogram2d(s[:, 0], s[:, 1], bins=bins, range=[[lo[0], hi[0]], [lo[1], hi[1]]])
    options = in_dist_options(spec) if options is None else options
    ev = evaluator_prompts(spec, options, seeds=(0,))
    fig, ax = plt.subplots(figsize=(6, 5), dpi=110)
    im = ax.imshow(
        np.log10(1 + h.T), origin="lower", extent=[xe[0], xe[-1], ye[0], ye[-1]], cmap="magma", aspect="auto"
    )
    fig.colorbar(im, ax=ax, label="log10(1 + visits)")
    ax.scatter(ev["start"][:, dims[0]], ev["start"][:, dims[1]], s=14, c="cyan", marker="o", label="evaluator starts")
    ax.scatter(ev["goal"][:, dims[0]], ev["goal"][:, dims[1]], s=18, c="lime", marker="x", label="evaluator goals")
    ax.set_xlabel(f"state dim {dims[0]}")
    ax.set_ylabel(f"state dim {dims[1]}")
    ax.set_title(f"{spec.name}: where the random-policy data goes ({dataset.n_steps:,} steps)", fontsize=10)
    ax.legend(fontsize=8, loc="upper right")
    fig.tight_layout()
    atomic_write(out, lambda f: fig.savefig(f, format="png"))
    plt.close(fig)

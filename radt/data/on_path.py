"""On-path avoid relabeling: ours, not the paper's. Prompts whose avoid boxes are drawn the way the
evaluator draws them, relative to the prompt's own start and goal, with z balanced against geometry.

Why: Algorithms 1-2 with the contour sampler (and the uniform one) almost never pose the task the
evaluation asks for, a wide box across the path from start to goal with z = 1: wide boxes on the path
come with z = 0, and z can be read off the box geometry, so nothing makes the model read z
(issue #11, `radt-lab dataset relabel-stats DATA --coverage`). Here every prompt is built from one
window of a trajectory:

1. windows: each trajectory gives `path_windows` sub-windows s_a..s_{a+l}, l log-uniform in
   [path_min_len, path_max_len] (cut to the trajectory), a uniform. A random-policy walk is Markov,
   so a window is itself a random-policy trajectory from its own start s_a to its goal s_{a+l}; its
   timesteps restart at 0. Windows are what mine the detours: a stretch of a walk that bends around
   a region is a z = 1 example for a box in that region, wherever in the walk it happens.
2. boxes: `path_draws` draws per window, each box centred at the point a share u ~ U[0.2, 0.8] of the
   way along the window's route from s_a to g, plus N(0, (w/2)^2), in the box dimensions (width
   w ~ U[path_w_min, w_max]), as the FetchReachObstacle evaluator centres its box on the segment; a
   draw whose box holds the start or the goal is dropped. The route (`path_route`) is the straight
   segment (fetch) or, in the U-maze, the corridor: start, the centres of the cells between, goal
   (`corridor_route`), since there the straight segment runs through the wall.
3. z from the outcome: 1 iff no state of the window lies in a box (Alg. 1's rule).
4. balance: draws are binned by geometry relative to the prompt (does a box cross the straight
   segment start -> goal; the width; the centre's distance from the segment and the segment's length,
   both in widths; "segment" is the route); in each bin as many z = 1 as z = 0 prompts are kept, the surplus dropped at random.
   So every geometry the evaluator poses comes with both values of z, and z cannot be guessed from the
   geometry: only the trajectory tells them apart, which is what the model must learn to read.
   Then non-crossing prompts are thinned until crossing ones are `path_crossing_share` of them: the
   evaluator prefers a box across the path (96% of its fetch boxes cross it), a random draw does not.

radt.data.relabel.make_prompts mixes these with the paper's two-pass prompts and box-free ones.
For a discrete state space (cardio) the way from start to goal is the data's own transition graph
instead: radt.data.on_path_discrete, which relabel_on_path hands such a spec to.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from radt import boxes as boxlib
from radt.config import RelabelConfig
from radt.data.on_path_discrete import relabel_on_path_discrete
from radt.data.prompts import (
    Prompts,
    RelabelError,
    _check_data,
    avoid_success,
    check_config,
    prefix_lengths,
    window_lengths,
)
from radt.data.samplers import MAZE_CELL_SIZE, U_MAZE, maze_cell_centres
from radt.envs import ReachAvoidSpec, entry as env_entry

# the evaluator's rule (radt/envs/fetch_obstacle.py): the centre's position along the segment
_ALONG = (0.2, 0.8)
# geometry bins for the balance: width quarters, centre offset and segment length in widths
_OFFSET_EDGES = np.array([0.25, 0.5, 1.0])
_SEGLEN_EDGES = np.array([0.5, 1.0, 2.0])
_WIDTH_BINS = 4


def resolve_route(spec: ReachAvoidSpec, route: str) -> str:
    """relabel.path_route for `spec`: auto is the env's own (its registry entry's: the corridor in a cell
    map such as the U-maze's, the straight segment elsewhere)."""
    if route == "auto":
        return env_entry(spec.name).path_route
    if route == "corridor" and not spec.cell_map:
        raise RelabelError(
            f"relabel.path_route=corridor follows a cell map's corridor; {spec.name} has none (use straight or auto)"
        )
    return route


def _maze_next_hops(maze_map: np.ndarray) -> np.ndarray:
    """(n_free, n_free) next free cell on a shortest 4-connected path from cell a to cell b (BFS from b)."""
    free = [tuple(c) for c in np.argwhere(maze_map == 0)]
    index = {c: i for i, c in enumerate(free)}
    hop = np.tile(np.arange(len(free)), (len(free), 1))  # hop[b, b] = b
    for b, cb in enumerate(free):
        seen, frontier = {cb}, [cb]
        while frontier:
            nxt = []
            for i, j in frontier:
                for n in ((i + 1, j), (i - 1, j), (i, j + 1), (i, j - 1)):
                    if n in index and n not in seen:
                        seen.add(n), nxt.append(n)
                        hop[index[n], b] = index[(i, j)]  # from n, step towards b through (i, j)
            frontier = nxt
    return hop


def maze_cell_distances(maze_map: np.ndarray = U_MAZE) -> np.ndarray:
    """(n_free, n_free) int: steps between cells on a shortest 4-connected path from free cell a to free
    cell b (np.argwhere order; 0 on the diagonal), by walking the next hops; -1 where b cannot be
    reached from a (its next hop is then b itself, not a neighbour)."""
    maze_map = np.asarray(maze_map)
    hop = _maze_next_hops(maze_map)
    cells = np.argwhere(maze_map == 0)
    n = len(hop)
    b = np.tile(np.arange(n), (n, 1))
    cur, dist = np.tile(np.arange(n)[:, None], (1, n)), np.zeros((n, n), np.int64)
    reached = np.ones((n, n), bool)
    for _ in range(n):  # a shortest path visits each cell at most once
        moving = cur != b
        nxt = hop[cur, b]
        reached &= ~moving | (np.abs(cells[nxt] - cells[cur]).sum(-1) == 1)
        dist += moving
        cur = np.where(moving, nxt, cur)
    return np.where(reached, dist, -1)


def maze_cells(xy: np.ndarray, maze_map: np.ndarray = U_MAZE, cell_size: float = MAZE_CELL_SIZE) -> np.ndarray:
    """(...,) index into the free cells (np.argwhere order) of the free cell nearest each (x, y)."""
    centres = maze_cell_centres(maze_map, cell_size)[maze_map == 0]
    return np.linalg.norm(np.asarray(xy, np.float64)[..., None, :] - centres, axis=-1).argmin(-1)


def corridor_route(
    start: np.ndarray, goal: np.ndarray, maze_map: np.ndarray = U_MAZE, cell_size: float = MAZE_CELL_SIZE
) -> np.ndarray:
    """(R, P, 2) the way from each start (x, y) to its goal along the maze's corridor: the start, the
    centres of the cells a shortest cell path passes between them, the goal; padded with the goal.
    Each leg joins two points of adjacent cells (or one cell), whose union is a rectangle, so the
    route never enters a wall."""
    maze_map = np.asarray(maze_map)
    centres = maze_cell_centres(maze_map, cell_size)[maze_map == 0]
    hop = _maze_next_hops(maze_map)
    a, b = maze_cells(start, maze_map, cell_size), maze_cells(goal, maze_map, cell_size)
    P = len(centres) + 1
    route = np.repeat(np.asarray(goal, np.float32)[:, None], P, axis=1)
    route[:, 0] = start
    cur = hop[a, b]  # the first cell after the start's (b itself when a and b are neighbours or equal)
    for p in range(1, P - 1):
        inside = cur != b
        route[inside, p] = centres[cur[inside]]
        cur = np.where(inside, hop[cur, b], cur)
    return route


def route_points(start: np.ndarray, goal: np.ndarray, spec: ReachAvoidSpec, route: str) -> np.ndarray:
    """(R, P, k) polyline from start to goal (both (R, k) in the box dims) for relabel.path_route."""
    if resolve_route(spec, route) == "corridor":
        return corridor_route(start, goal, np.asarray(spec.cell_map), spec.cell_size)
    return np.stack([start, goal], axis=1)


def _legs(route: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The route's legs (R, P-1, k) from, to, and their lengths (R, P-1)."""
    a, b = route[:, :-1], route[:, 1:]
    return a, b, np.linalg.norm(b - a, axis=-1)


def along_route(route: np.ndarray, u: np.ndarray) -> np.ndarray:
    """(R, N, k) the points a share u (R, N, 1) of the way along each route (R, P, k), by arc length."""
    a, b, leg = _legs(route)
    cum = np.concatenate([np.zeros((len(route), 1)), np.cumsum(leg, -1)], -1)  # (R, P)
    s = u[..., 0] * cum[:, -1:]  # (R, N)
    i = np.clip((s[..., None] >= cum[:, None, 1:]).sum(-1), 0, leg.shape[1] - 1)  # leg holding s
    rows = np.arange(len(route))[:, None]
    t = (s - cum[rows, i]) / np.maximum(leg[rows, i], 1e-12)
    return a[rows, i] + np.clip(t, 0, 1)[..., None] * (b[rows, i] - a[rows, i])


def geometry(lo: np.ndarray, hi: np.ndarray, route: np.ndarray, mask: np.ndarray) -> dict:
    """Per-prompt geometry of its boxes relative to its route from start to goal, in the box dimensions.

    lo, hi (R, N, k); route (R, P, k), a polyline (P = 2: the straight segment); mask (R, N). Returns
    (R,) arrays: `crossing` (a box meets the route), `width` (the widest box's largest edge), `offset`
    (the nearest centre's distance from the route, in that box's widths), `seglen` (the route's length,
    in widths), `goal_inside`."""
    a, b, leg = _legs(route)
    a, b = a[:, None], b[:, None]  # (R, 1, P-1, k) against boxes (R, N, 1, k)
    cross = boxlib.segment_crosses(lo[:, :, None], hi[:, :, None], a, b).any(-1) & mask
    w = np.where(mask, (hi - lo).max(-1), 0.0)
    dist = boxlib.segment_distance(((lo + hi) / 2)[:, :, None], a, b).min(-1)
    rel = np.where(mask, dist / np.maximum(w, 1e-9), np.inf)
    wmax = w.max(-1)
    goal = route[:, -1]
    goal_in = boxlib.contains(np.concatenate([lo, hi], -1), goal, mask).any(-1)
    return {
        "crossing": cross.any(-1),
        "width": wmax,
        "offset": rel.min(-1),
        "seglen": leg.sum(-1) / np.maximum(wmax, 1e-9),
        "goal_inside": goal_in,
    }


def _bin_keys(g: dict, w_lo: float, w_hi: float) -> np.ndarray:
    span = max(w_hi - w_lo, 1e-9)
    wb = np.clip(((g["width"] - w_lo) / span * _WIDTH_BINS).astype(np.int64), 0, _WIDTH_BINS - 1)
    ob = np.searchsorted(_OFFSET_EDGES, g["offset"])
    sb = np.searchsorted(_SEGLEN_EDGES, g["seglen"])
    return ((g["crossing"].astype(np.int64) * _WIDTH_BINS + wb) * 4 + ob) * 4 + sb


def balance(keys: np.ndarray, z: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Indices that keep, in every bin of `keys`, as many z = 1 as z = 0 rows (chosen at random)."""
    keep = []
    for k in np.unique(keys):
        rows = np.flatnonzero(keys == k)
        ones, zeros = rows[z[rows] == 1], rows[z[rows] == 0]
        m = min(len(ones), len(zeros))
        if m:
            keep += [rng.choice(ones, m, replace=False), rng.choice(zeros, m, replace=False)]
    return np.sort(np.concatenate(keep)) if keep else np.zeros(0, np.int64)


def _crossing_share(keep: np.ndarray, crossing: np.ndarray, share: float, rng) -> np.ndarray:
    """Drop random non-crossing rows of `keep` until crossing ones make up `share` (if they can).
    Balance holds still: the crossing bit is part of every bin, and both z of a bin stay or go together
    in expectation (rows are dropped uniformly within the non-crossing ones)."""
    cross = crossing[keep]
    n_cross, n_other = int(cross.sum()), int((~cross).sum())
    if share <= 0 or n_cross == 0:
        return keep
    want_other = min(n_other, int(n_cross * (1 - share) / share)) if share < 1 else 0
    other = rng.choice(np.flatnonzero(~cross), want_other, replace=False)
    return np.sort(np.concatenate([keep[cross], keep[other]]))


def relabel_on_path(dataset, spec: ReachAvoidSpec, cfg: RelabelConfig, seed: int | None = None):
    """The on-path prompts of `dataset` (see the module docstring). Deterministic for a seed."""
    if spec.discrete:  # a box is one state and "the segment from start to goal" means nothing: the data's ways
        return relabel_on_path_discrete(dataset, spec, cfg, seed)
    check_config(cfg)  # the path_* settings are checked with the rest of the section
    states, lengths = _check_data(dataset, spec)
    rng = np.random.default_rng(cfg.seed if seed is None else seed)
    dims = list(spec.box_dims)
    traj = np.repeat(np.arange(len(lengths)), cfg.path_windows)
    L = lengths[traj]
    length = window_lengths(L, cfg, rng)
    start = rng.integers(0, L - length + 1)
    S = int(length.max(initial=0)) + 1
    idx = np.minimum(start[:, None] + np.arange(S)[None], (start + length)[:, None])  # (R, S), held at the goal
    win = np.asarray(states[..., dims], np.float32)[traj[:, None], idx]  # (R, S, k): only the box dims matter
    R, N = len(traj), cfg.n_avoid_max
    s0, g = win[:, 0], win[np.arange(R), length]
    route = route_points(s0, g, spec, cfg.path_route)
    rows, centres, widths, zs, counts = [], [], [], [], []
    for _ in range(cfg.path_draws):
        n = rng.integers(cfg.n_avoid_min, cfg.n_avoid_max + 1, size=R)
        u = rng.uniform(*_ALONG, size=(R, N, 1))
        w = rng.uniform(cfg.path_w_min, cfg.w_max, size=(R, N)).astype(np.float32)
        c = along_route(route, u) + rng.normal(size=(R, N, len(dims))) * (w[..., None] / 2)
        lo, hi = c - w[..., None] / 2, c + w[..., None] / 2
        mask = np.arange(N)[None] < n[:, None]
        box_k = np.concatenate([lo, hi], -1)  # (R, N, 2k): boxes in the box dims
        holds_end = (boxlib.contains(box_k, s0, mask) | boxlib.contains(box_k, g, mask)).any(-1)
        ok = np.flatnonzero(~holds_end)
        box_k = box_k[ok]
        z = avoid_success(win[ok], length[ok], box_k, mask[ok])
        rows.append(ok), centres.append(c[ok]), widths.append(w[ok]), zs.append(z), counts.append(n[ok])
    rows, c, w, z, n = (np.concatenate(a) for a in (rows, centres, widths, zs, counts))
    mask = np.arange(N)[None] < n[:, None]
    geo = geometry(c - w[..., None] / 2, c + w[..., None] / 2, route[rows], mask)
    keep = balance(_bin_keys(geo, cfg.path_w_min, cfg.w_max), z, rng)
    keep = _crossing_share(keep, geo["crossing"], cfg.path_crossing_share, rng)
    rows, c, w, z, mask = rows[keep], c[keep], w[keep], z[keep], mask[keep]
    boxes = boxlib.from_centroid(c, w[..., None], spec.state_low, spec.state_high, spec.box_dims)
    boxes = np.where(mask[..., None], boxes, boxes[:, :1])  # padding repeats box 0, as relabel._pad does
    goal = np.asarray(states[traj[rows], (start + length)[rows]], np.float32)
    return Prompts(
        traj=traj[rows].astype(np.int64),
        length=length[rows],
        goal=goal,
        boxes=boxes.astype(np.float32),
        box_mask=mask,
        z=z.astype(np.int64),
        start=start[rows].astype(np.int64),
    )


def box_free(
    dataset, spec: ReachAvoidSpec, cfg: RelabelConfig, n: int, rng: np.random.Generator, n_boxes: int
) -> Prompts:
    """`n` prompts with no avoid token (z = 1, every box slot masked): MGPO's random prefixes from each
    trajectory's start (lengths as cfg.prefix_sampling draws them, from min_prefix), so that "just reach
    the goal" is a prompt the model knows, learned from the short prefixes whose actions the goal
    nearly determines."""
    states, lengths = _check_data(dataset, spec)
    traj = rng.integers(0, len(lengths), size=n)
    length = prefix_lengths(lengths[traj], dataclasses.replace(cfg, random_prefix=True), rng)
    return Prompts(
        traj=traj.astype(np.int64),
        length=length,
        goal=np.asarray(states[traj, length], np.float32),
        boxes=np.tile(spec.free_box(), (n, n_boxes, 1)).astype(np.float32),
        box_mask=np.zeros((n, n_boxes), bool),
        z=np.ones(n, np.int64),
        start=np.zeros(n, np.int64),
    )

"""Waypoints planned over the data (ours, beyond the paper): RADT prompted with the next waypoint.

The paper leaves long-range planning outside RADT: a goal one arm of the U-maze away from the start,
round the wall between the arms, asks the policy for a route it never learnt as a whole. Here the
route comes from the dataset itself, with no map of the env:

1. nodes: the data's states in the box dimensions (where goals and avoid boxes live, and where
   success is measured), binned into a grid of cubes of side `spacing`, chosen so that about
   `n_nodes` cubes hold data. Each occupied cube is one node, at the data state nearest its cubes's
   mean (a state the data visited, so never inside a wall). States that nearly coincide share a cube,
   so walks that cross one another are joined there.
2. edges: node a -> node b wherever the data moves from a state in a's cube to a state in b's within
   `hops` steps of one walk; the edge is as long as the straight line between the two nodes. A move the
   data made is one the env allows, so the graph never cuts through a wall the data did not cross.
3. a plan: the shortest path (Bellman-Ford, all episodes at once) from the start's node to the goal's over the nodes and edges
   that keep `margin` away from every avoid box of the prompt; if the boxes cut the start from the goal,
   the shortest path ignoring them (the boxes stay in the prompt either way), and if the graph itself
   does not join them, no path (the policy gets the real goal).
4. following it (`WaypointPlanner`, driven by `radt.evaluate.rollout`): the policy is prompted with a
   waypoint as its goal (the real goal's other dimensions, the avoid boxes and z unchanged), chosen
   afresh every step: the real goal whenever the straight way there is open by the data (every cube on
   it visited or touched by a walk: no wall in between; with `goal_clear` also no avoid box), else the
   furthest route point in sight that way with no box on the segment, else the point `lookahead`
   further along than the furthest route node the state has come within `reach` of. So a trip with
   nothing but open space in the way is RADT's own (fetch's are), and the goal the policy is given
   stays well ahead of it round a corner. A new waypoint is a new goal in the prompt of the running
   episodes (`reprompt`: one call for the batch, vectorised over episodes), their context kept.

The graph is built once per dataset and parameters (`graph_for`), kept in memory and, given a folder,
as an .npz there (written atomically).
"""

from __future__ import annotations

import hashlib
import io
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from radt import boxes as boxlib
from radt.envs import ReachAvoidSpec

GRAPH_VERSION = 2  # bump when the graph's construction changes, so cached files are rebuilt


class PlanError(ValueError):
    """A planner setting or input that cannot be used (names the value and what was expected)."""


@dataclass(frozen=True)
class PlanConfig:
    n_nodes: int = 2000  # about this many occupied cubes (nodes)
    hops: int = 8  # an edge joins two nodes the data moves between within this many steps
    clearance: int = 5  # a node's occupancy counts the cubes within this many cubes of it
    wall_cost: float = 4.0  # an edge between nodes with little data around costs up to 1 + this times its length
    # following the path, in units of the env's success distance (the maze's 0.45, fetch's 0.05)
    lookahead: float = 1.5  # how far ahead along the path the waypoint is put, when none is in sight
    sight: float = 6.0  # route points up to this far ahead (along the route) are tried for line of sight
    # the real goal is the waypoint whenever the way there is open by the data; with goal_clear also only
    # when no avoid box (with the margin) lies on that way
    goal_clear: bool = False
    reach: float = 0.5  # how near a path node the state must come to count it passed
    margin: float = 2.0  # nodes and edges keep this many node spacings away from every avoid box

    def check(self) -> None:
        for key in ("n_nodes", "hops", "clearance"):
            v = getattr(self, key)
            if not isinstance(v, (int, np.integer)) or isinstance(v, bool) or v < 1:
                raise PlanError(f"plan {key}: {v!r}; expected an integer >= 1")
        for key in ("lookahead", "reach", "sight"):
            v = getattr(self, key)
            if not np.isfinite(v) or v <= 0:
                raise PlanError(f"plan {key}: {v!r}; expected a number > 0 (in success distances)")
        for key in ("margin", "wall_cost"):
            v = getattr(self, key)
            if not np.isfinite(v) or v < 0:
                raise PlanError(f"plan {key}: {v!r}; expected a number >= 0")


@dataclass
class DataGraph:
    """Nodes (n, k) in the box dimensions `dims`, directed edges (m, 2) with lengths (m,)."""

    nodes: np.ndarray  # (n, k) float64: a data state per node
    counts: np.ndarray  # (n,) data states in each node's cube
    edges: np.ndarray  # (m, 2) int64 (from, to), unique, no self-loops
    lengths: np.ndarray  # (m,) float64 straight-line length of each edge
    spacing: float  # the cubes' side
    dims: tuple[int, ...]
    occupancy: np.ndarray  # (n,) share of the cubes within the clearance radius that hold data
    origin: np.ndarray  # (k,) the corner the cubes are counted from
    span: np.ndarray  # (k,) int64 cubes along each dimension
    seen: np.ndarray  # sorted int64 keys of the cubes with data in or next to them (line of sight)

    def in_sight(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """(...,) bool: the straight segment a -> b (both (..., k)) keeps to cubes the data visited or
        touched (sampled every cube's side; `seen` holds the visited cubes' neighbours too, so a segment
        cannot slip between two samples through a cube with no data): no wall, and no region the walks
        never entered, in between."""
        a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
        n = int(np.ceil(np.linalg.norm(b - a, axis=-1).max(initial=0.0) / self.spacing)) + 1
        t = np.linspace(0.0, 1.0, n + 1)
        pts = a[..., None, :] + t[:, None] * (b - a)[..., None, :]  # (..., n + 1, k)
        q = np.floor((pts - self.origin) / self.spacing).astype(np.int64)
        key = _encode(q.reshape(-1, q.shape[-1]), self.span)
        i = np.clip(np.searchsorted(self.seen, key), 0, len(self.seen) - 1)
        ok = (key >= 0) & (self.seen[i] == key)
        return ok.reshape(pts.shape[:-1]).all(-1)

    def weights(self, wall_cost: float) -> np.ndarray:
        """(m,) each edge's cost: its length, times 1 + wall_cost x (1 - the lower occupancy of its two
        ends), so that the shortest path keeps to the middle of a corridor rather than grazing its walls."""
        occ = np.minimum(self.occupancy[self.edges[:, 0]], self.occupancy[self.edges[:, 1]])
        return self.lengths * (1 + wall_cost * (1 - occ))

    def nearest(self, points: np.ndarray, allowed: np.ndarray | None = None) -> np.ndarray:
        """(B,) the allowed node nearest each point (B, k) (allowed: (B, n) bool, None = all)."""
        d = np.linalg.norm(np.asarray(points, np.float64)[:, None] - self.nodes[None], axis=-1)  # (B, n)
        if allowed is not None:
            d = np.where(allowed, d, np.inf)
        return d.argmin(-1)

    def to_npz(self) -> dict[str, np.ndarray]:
        return {
            "nodes": self.nodes,
            "counts": self.counts,
            "edges": self.edges,
            "lengths": self.lengths,
            "spacing": np.float64(self.spacing),
            "dims": np.asarray(self.dims, np.int64),
            "occupancy": self.occupancy,
            "origin": self.origin,
            "span": self.span,
            "seen": self.seen,
        }

    @classmethod
    def from_npz(cls, z) -> "DataGraph":
        return cls(
            nodes=z["nodes"],
            counts=z["counts"],
            edges=z["edges"],
            lengths=z["lengths"],
            spacing=float(z["spacing"]),
            dims=tuple(int(d) for d in z["dims"]),
            occupancy=z["occupancy"],
            origin=z["origin"],
            span=z["span"],
            seen=z["seen"],
        )


def _encode(q: np.ndarray, span: np.ndarray) -> np.ndarray:
    """(S,) one int64 key per integer cube coordinate (S, k) in [0, span); -1 outside."""
    inside = ((q >= 0) & (q < span)).all(-1)
    key = np.zeros(len(q), np.int64)
    for j in range(q.shape[1]):
        key = key * int(span[j]) + q[:, j]
    return np.where(inside, key, -1)


def _spacing_for(points: np.ndarray, n_nodes: int, rng: np.random.Generator) -> float:
    """The cube side at which about n_nodes cubes hold a point (bisection on the log of the side, over
    a subsample: the count of occupied cubes settles long before every point is in)."""
    if len(points) > 200_000:
        points = points[rng.choice(len(points), 200_000, replace=False)]
    lo, hi = points.min(0), points.max(0)
    extent = float((hi - lo).max())
    if extent <= 0:
        return 1.0
    a, b = np.log(extent / 1e4), np.log(extent * 2)  # tiny cubes: one per point; huge: one in all
    for _ in range(24):
        m = (a + b) / 2
        q = np.floor((points - lo) / np.exp(m)).astype(np.int64)
        n = len(np.unique(_encode(q, q.max(0) + 1)))
        a, b = (m, b) if n > n_nodes else (a, m)
    return float(np.exp(b))


def _ball(k: int, radius: int) -> np.ndarray:
    """(M, k) the integer offsets within `radius` (Euclidean) of the origin."""
    grid = np.stack(np.meshgrid(*[np.arange(-radius, radius + 1)] * k, indexing="ij"), -1).reshape(-1, k)
    return grid[(grid**2).sum(-1) <= radius**2]


def _seen(q: np.ndarray, span: np.ndarray) -> np.ndarray:
    """Sorted keys of the occupied cubes (q (n, k)) and their neighbours one cube away."""
    keys = np.concatenate([_encode(q + off, span) for off in _ball(q.shape[1], 1)])
    return np.unique(keys[keys >= 0])


def _occupancy(q: np.ndarray, span: np.ndarray, occupied: np.ndarray, radius: int) -> np.ndarray:
    """(n,) the share of the cubes within `radius` cubes (a ball) of each node's cube (q (n, k)) that
    hold data: below 1 near a wall, the data's edge or a region the walks never entered."""
    offsets = _ball(q.shape[1], radius)
    share = np.zeros(len(q))
    for off in offsets:  # (2r+1)^k at most: a few hundred lookups of n keys
        share += np.isin(_encode(q + off, span), occupied)
    return share / len(offsets)


def build_graph(
    states: np.ndarray, lengths: np.ndarray, dims, n_nodes: int = 2000, hops: int = 8, clearance: int = 5
) -> DataGraph:
    """The data graph of walks `states` (E, T+1, d) with `lengths` (E,) real steps (rows past
    lengths[i] are padding), over the state dimensions `dims`; `clearance` (cubes) the radius of each
    node's occupancy. Deterministic."""
    dims = tuple(int(d) for d in dims)
    states = np.asarray(states)
    lengths = np.asarray(lengths, np.int64)
    if states.ndim != 3 or len(states) != len(lengths) or not len(states):
        raise PlanError(
            f"build_graph: states must be (E, T+1, d) with E >= 1 and lengths (E,), got "
            f"{states.shape} and {lengths.shape}"
        )
    E, T1, _ = states.shape
    x = np.asarray(states[..., list(dims)], np.float64)  # (E, T+1, k)
    real = np.arange(T1)[None] <= lengths[:, None]  # (E, T+1)
    pts = x[real]
    if not np.isfinite(pts).all():
        raise PlanError("build_graph: the data holds non-finite states")
    lo = pts.min(0)
    h = _spacing_for(pts, n_nodes, np.random.default_rng(0))
    q = np.floor((pts - lo) / h).astype(np.int64)
    span = q.max(0) + 1
    uniq, node_of = np.unique(_encode(q, span), return_inverse=True)
    n = len(uniq)
    node = np.full((E, T1), -1, np.int64)
    node[real] = node_of
    counts = np.bincount(node_of, minlength=n)
    mean = np.stack([np.bincount(node_of, weights=pts[:, j], minlength=n) for j in range(pts.shape[1])], -1)
    mean /= counts[:, None]
    # the data state nearest its cube's mean: first the cube, then the distance, ties by order
    dist = np.linalg.norm(pts - mean[node_of], axis=-1)
    order = np.lexsort((dist, node_of))
    first = order[np.r_[0, np.flatnonzero(np.diff(node_of[order])) + 1]]
    nodes = pts[first]
    pairs = []
    for j in range(1, min(hops, T1 - 1) + 1):
        a, b = node[:, :-j], node[:, j:]
        ok = (a >= 0) & (b >= 0) & (a != b)
        pairs.append(np.unique(a[ok] * n + b[ok]))
    code = np.unique(np.concatenate(pairs)) if pairs else np.zeros(0, np.int64)
    edges = np.stack([code // n, code % n], -1).astype(np.int64)
    return DataGraph(
        nodes=nodes,
        counts=counts,
        edges=edges,
        lengths=np.linalg.norm(nodes[edges[:, 1]] - nodes[edges[:, 0]], axis=-1),
        spacing=h,
        dims=dims,
        occupancy=_occupancy(q[first], span, uniq, clearance),
        origin=lo,
        span=span,
        seen=_seen(q[first], span),
    )


# -- built once per dataset ---------------------------------------------------------------------

_GRAPHS: dict[str, DataGraph] = {}


def _graph_key(dataset, dims, cfg: PlanConfig) -> str:
    meta = {k: dataset.meta.get(k) for k in ("dataset_id", "env", "seed", "steps", "episodes")}
    what = json.dumps(
        {
            "v": GRAPH_VERSION,
            "meta": meta,
            "dims": list(dims),
            "n_nodes": cfg.n_nodes,
            "hops": cfg.hops,
            "clearance": cfg.clearance,
            "shape": list(dataset.states.shape),
        },
        sort_keys=True,
        default=str,
    )
    return hashlib.sha1(what.encode()).hexdigest()[:16]


def graph_for(
    dataset, spec: ReachAvoidSpec, cfg: PlanConfig | None = None, cache_dir: str | Path | None = None
) -> DataGraph:
    """The data graph of `dataset` (a radt Dataset) over `spec`'s box dimensions: from memory, else
    from `cache_dir`/plan-graph-<key>.npz, else built (and written there, atomically)."""
    cfg = cfg or PlanConfig()
    cfg.check()
    if spec.discrete:
        raise PlanError(f"the data-graph planner needs a continuous state; {spec.name}'s is discrete")
    if dataset.meta.get("env") not in (None, spec.name):
        raise PlanError(f"planner data: a {dataset.meta.get('env')} dataset for a {spec.name} policy")
    key = _graph_key(dataset, spec.box_dims, cfg)
    if key in _GRAPHS:
        return _GRAPHS[key]
    path = Path(cache_dir) / f"plan-graph-{key}.npz" if cache_dir is not None else None
    graph = None
    if path is not None and path.exists():
        try:
            graph = read_graph(path)
        except PlanError:  # a file cut short or another format: rebuilt below
            graph = None
    if graph is None:
        graph = build_graph(dataset.states, dataset.lengths, spec.box_dims, cfg.n_nodes, cfg.hops, cfg.clearance)
        if path is not None:
            write_graph(graph, path)
    _GRAPHS[key] = graph
    return graph


def write_graph(graph: DataGraph, path: str | Path) -> Path:
    """The graph as an .npz file, written atomically (a cache beside a run's evaluations, or the file
    shipped beside a checkpoint for the lab: radt/checkpoints/<env>/plan-graph.npz)."""
    from radt.io import atomic_write

    buf = io.BytesIO()
    np.savez_compressed(buf, **graph.to_npz())
    return atomic_write(Path(path), lambda f: f.write(buf.getvalue()))


def read_graph(path: str | Path) -> DataGraph:
    """A graph written by write_graph, or a PlanError naming the file and what is wrong with it."""
    try:
        with np.load(path) as z:
            return DataGraph.from_npz(z)
    except (OSError, ValueError, KeyError, EOFError) as e:
        raise PlanError(f"{path}: not a plan graph file ({type(e).__name__}: {e})") from None


# -- shortest paths that keep out of the boxes ----------------------------------------------------


def _shortest(
    graph: DataGraph, w: np.ndarray, ok_node: np.ndarray, ok_edge: np.ndarray, src: np.ndarray, dst: np.ndarray
) -> list[list[int] | None]:
    """Shortest node paths src[i] -> dst[i] (B,) over the edges with weights w (m,), using only the
    nodes ok_node (B, n) and edges ok_edge (B, m): Bellman-Ford relaxations for every episode at once
    (one vectorised min per incoming-edge block and step), then each path walked back from its goal."""
    n, (B, m) = len(graph.nodes), ok_edge.shape
    order = np.argsort(graph.edges[:, 1], kind="stable")  # edges grouped by the node they enter
    fr, to, w = graph.edges[order, 0], graph.edges[order, 1], w[order]
    usable = ok_edge[:, order] & ok_node[:, fr] & ok_node[:, to]
    starts = np.searchsorted(to, np.arange(n))
    has_in = np.zeros(n, bool)
    has_in[to] = True
    dist = np.full((B, n), np.inf)
    dist[np.arange(B), src] = 0.0
    for _ in range(n):  # a shortest path has fewer than n edges; usually this stops after its edge count
        cand = np.where(usable, dist[:, fr] + w, np.inf)  # (B, m)
        if not m:
            break
        best = np.full((B, n), np.inf)
        best[:, has_in] = np.minimum.reduceat(cand, starts[has_in], axis=1)
        new = np.minimum(dist, best)
        if np.array_equal(new, dist):
            break
        dist = new
    paths: list[list[int] | None] = []
    for i in range(B):
        if not np.isfinite(dist[i, dst[i]]):
            paths.append(None)
            continue
        path = [int(dst[i])]
        while path[-1] != src[i]:
            v = path[-1]
            lo, hi = starts[v], (starts[v + 1] if v + 1 < n else m)
            c = np.where(usable[i, lo:hi], dist[i, fr[lo:hi]] + w[lo:hi], np.inf)
            path.append(int(fr[lo + int(c.argmin())]))
        paths.append(path[::-1])
    return paths


def plan_paths(
    graph: DataGraph,
    start: np.ndarray,
    goal: np.ndarray,
    boxes: np.ndarray | None,
    box_mask: np.ndarray | None,
    margin: float,
    box_dims,
    wall_cost: float = 0.0,
) -> tuple[list[np.ndarray], np.ndarray]:
    """Per episode the shortest node path from the start's node to the goal's, clear of the boxes.

    start, goal (B, k) in the graph's dims; boxes (B, N, 2 d_s) policy-space boxes with box_mask (B, N),
    read in box_dims (the graph's dims); margin: how far nodes and edges keep from each box; wall_cost:
    DataGraph.weights'. Returns (paths: B arrays of node positions (n_i, k), the goal's node last;
    status (B,): "clear" | "through" (no clear path: the shortest ignoring the boxes) | "none" (the
    graph does not join them: an empty path))."""
    dims = list(box_dims)
    if list(graph.dims) != dims:
        raise PlanError(f"plan_paths: the graph is over dims {graph.dims}, the boxes constrain {tuple(box_dims)}")
    B, n, m = len(start), len(graph.nodes), len(graph.edges)
    a, b = graph.nodes[graph.edges[:, 0]], graph.nodes[graph.edges[:, 1]]
    ok_node, ok_edge = np.ones((B, n), bool), np.ones((B, m), bool)
    for i in range(B):
        if boxes is None or not boxes.shape[1]:
            break
        real = np.ones(boxes.shape[1], bool) if box_mask is None else np.asarray(box_mask[i], bool)
        lo_, hi_ = boxlib.split(np.asarray(boxes[i][real], np.float64))
        if len(lo_):
            lo, hi = lo_[:, dims] - margin, hi_[:, dims] + margin  # (M, k)
            ok_node[i] = ~boxlib.contains(np.concatenate([lo, hi], -1), graph.nodes).any(-1)
            ok_edge[i] = ~boxlib.segment_crosses(lo[:, None], hi[:, None], a[None], b[None]).any(0)
    w = graph.weights(wall_cost)
    # the start's and goal's nodes: the nearest clear ones (the nearest of all where none is clear)
    any_ok = ok_node.any(-1, keepdims=True)
    allowed = np.where(any_ok, ok_node, True)
    src, dst = graph.nearest(start, allowed), graph.nearest(goal, allowed)
    found = _shortest(graph, w, allowed, ok_edge, src, dst)
    status = np.array(["clear" if p is not None else "none" for p in found], object)
    blocked = np.flatnonzero(status == "none")
    if len(blocked):  # the boxes cut the way: the shortest path through them (the prompt still holds them)
        every = np.ones((len(blocked), n), bool)
        src2, dst2 = graph.nearest(start[blocked], every), graph.nearest(goal[blocked], every)
        for j, p in zip(blocked, _shortest(graph, w, every, np.ones((len(blocked), m), bool), src2, dst2)):
            if p is not None:
                found[j], status[j] = p, "through"
    paths = [graph.nodes[p] if p is not None else np.zeros((0, graph.nodes.shape[1])) for p in found]
    return paths, status


def reprompt(policy, goal: np.ndarray, boxes: np.ndarray, box_mask: np.ndarray, z) -> None:
    """Give B running episodes new goals (B, d_s), the boxes and z unchanged.

    A radt Policy keeps each episode's context (`Policy.retarget`): a restart (reset) would have every
    episode act as on its first step, when the shipped maze policy's actions are smallest, each time
    any one episode's waypoint moved. Any other policy (a PolicyLike with reset/act only) is reset with
    the new goals."""
    from radt.policy import Policy

    if isinstance(policy, Policy) and policy.batch_size is not None:
        policy.retarget(goal)
    else:
        policy.reset(goal, boxes, box_mask, z=z)


class WaypointPlanner:
    """The rollout's hook (`radt.evaluate.rollout(planner=...)`): `start` plans each episode and gives
    the first prompt's goals; `step` gives each step's goals and whether any changed (a new prompt)."""

    def __init__(self, graph: DataGraph, spec: ReachAvoidSpec, cfg: PlanConfig | None = None):
        self.graph, self.spec = graph, spec
        self.cfg = cfg or PlanConfig()
        self.cfg.check()
        self.dims = list(spec.box_dims)
        scale = spec.success_distance
        self.lookahead, self.reach, self.sight = (
            self.cfg.lookahead * scale,
            self.cfg.reach * scale,
            self.cfg.sight * scale,
        )
        self.paths: list[np.ndarray] = []
        self.status = np.zeros(0, object)
        self.reprompts = 0

    def start(self, states: np.ndarray, goal: np.ndarray, boxes: np.ndarray, box_mask: np.ndarray) -> np.ndarray:
        """states (B, d_s) the episodes' first states, goal (B, d_s) the real goals -> the first goals."""
        self.goal = np.asarray(goal, np.float32)
        B = len(goal)
        paths, self.status = plan_paths(
            self.graph,
            np.asarray(states)[:, self.dims],
            self.goal[:, self.dims],
            boxes,
            box_mask,
            self.cfg.margin * self.graph.spacing,
            self.spec.box_dims,
            self.cfg.wall_cost,
        )
        # the route: the path's nodes, then the real goal itself
        self.paths = [np.concatenate([p, self.goal[i : i + 1, self.dims]]) for i, p in enumerate(paths)]
        P = max(len(p) for p in self.paths)
        k = len(self.dims)
        self.points = np.zeros((B, P, k))
        self.arc = np.full((B, P), np.inf)  # arc length from the route's first point; inf = padding
        for i, p in enumerate(self.paths):
            self.points[i, : len(p)] = p
            self.points[i, len(p) :] = p[-1]
            self.arc[i, : len(p)] = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=-1))])
        self.last = np.array([len(p) - 1 for p in self.paths])
        # the prompt's boxes with the plan's margin, in the box dims: a waypoint in sight is not behind one
        lo, hi = boxlib.split(np.asarray(boxes, np.float64)[..., :])
        m = self.cfg.margin * self.graph.spacing
        self.box_lo, self.box_hi = lo[..., self.dims] - m, hi[..., self.dims] + m  # (B, N, k)
        self.box_mask = np.asarray(box_mask, bool)
        self.passed = np.zeros(B, np.int64)  # the furthest route point come within reach of
        self.target = np.full(B, -1, np.int64)
        self.reprompts = 0
        goals, _ = self._goals(np.asarray(states))
        return goals

    def _goals(self, states: np.ndarray) -> tuple[np.ndarray, bool]:
        x = np.asarray(states, np.float64)[:, self.dims]
        d = np.linalg.norm(self.points - x[:, None], axis=-1)  # (B, P)
        rows = np.arange(len(x))
        here = self.arc[rows, self.passed]
        # only points a little ahead count, so a route that comes back near itself is not skipped along
        near = (
            (d <= self.reach)
            & (self.arc >= here[:, None])
            & (self.arc <= (here + self.lookahead + self.reach)[:, None])
        )
        j = np.where(near, np.arange(self.points.shape[1])[None], -1).max(-1)
        self.passed = np.maximum(self.passed, j)
        here = self.arc[rows, self.passed]
        target = (self.arc < (here + self.lookahead)[:, None]).sum(-1)  # the first point `lookahead` further on
        target = np.minimum(target, self.last)
        # better: the furthest route point in sight (the data's cubes all the way, no box in between)
        end = np.maximum((self.arc <= (here + self.sight)[:, None]).sum(-1) - 1, self.passed)
        frac = np.linspace(0.0, 1.0, self.N_TRIED)
        tried = np.round(self.passed[:, None] + frac[None] * (end - self.passed)[:, None]).astype(np.int64)
        ok = self._in_sight(x, self.points[rows[:, None], tried])
        seen = np.where(ok, tried, -1).max(-1)
        target = np.where(seen > self.passed, seen, target)
        # and the real goal itself whenever the data says the way there is open, boxes or not: going
        # round a box on the way is what RADT reads its avoid boxes for (fetch's evaluator puts its box
        # on that way; routed round it, the arm was slower and overshot), the route is for the walls
        goal = self.points[rows, self.last]
        open_ = self._in_sight(x, goal[:, None])[:, 0] if self.cfg.goal_clear else self.graph.in_sight(x, goal)
        target = np.where(open_, self.last, target)
        changed = bool((target != self.target).any())
        self.target = target
        goals = self.goal.copy()
        goals[:, self.dims] = self.points[rows, target]
        return goals, changed

    N_TRIED = 12  # route points tried for line of sight per step (evenly over those within `sight`)

    def _in_sight(self, x: np.ndarray, points: np.ndarray) -> np.ndarray:
        """(B, n) whether each point (B, n, k) is in sight of x (B, k): DataGraph.in_sight, and the
        segment crosses none of the episode's boxes (with the margin)."""
        a = np.broadcast_to(x[:, None], points.shape)
        ok = self.graph.in_sight(a, points)
        if self.box_lo.shape[1]:
            cross = boxlib.segment_crosses(
                self.box_lo[:, None], self.box_hi[:, None], a[:, :, None], points[:, :, None]
            )
            ok &= ~(cross & self.box_mask[:, None]).any(-1)
        return ok

    def step(self, states: np.ndarray) -> tuple[np.ndarray, bool]:
        """states (B, d_s) now -> (goals (B, d_s), whether any episode's waypoint changed)."""
        goals, changed = self._goals(states)
        self.reprompts += int(changed)
        return goals, changed

    def reprompt(self, policy, goal: np.ndarray, boxes: np.ndarray, box_mask: np.ndarray, z) -> None:
        reprompt(policy, goal, boxes, box_mask, z)

    def summary(self) -> dict[str, Any]:
        st = list(self.status)
        return {
            "planned": len(st),
            "clear": st.count("clear"),
            "through": st.count("through"),
            "none": st.count("none"),
            "reprompts": self.reprompts,
            "mean_path_nodes": float(np.mean([len(p) - 1 for p in self.paths])) if self.paths else 0.0,
        }

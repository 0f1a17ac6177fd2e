"""Walks stitched from the data toward far goals (ours, beyond the paper; issue #24 item 3).

A random walk of the maze's 300 steps crosses a cell or two, so no hindsight goal of the collected
data lies an arm of the U away, and a goal-conditioned policy trained on it has never seen the action
that starts a far trip (REPRODUCTION.md: the goal alone sends the ball at the wall between the arms).
Walks thousands of steps long do hold far goals, but a random walk's tilt towards a goal that far is
too small to learn (`maze-ep3000-k64`). Here a far trip is assembled from the data's own pieces:

1. a start (a random data state) and a goal (a random node of the data graph, `radt.plan`: cubes of the
   box dimensions the data visited, with edges where the data moved between them), and every node's
   distance to the goal over the graph's edges (Dijkstra, the planner's wall-shy edge weights);
2. from the current state, every data state in the same cube is a place the walk can go on from (they
   nearly coincide); `order="velocity"` (the default): of the `top` whose velocity (the non-box
   dimensions) is nearest the walk's, the one whose next `hops` data steps end nearest the goal (by
   that distance); its `hops` recorded steps (states and the actions that made them) are appended.
   Among pieces that start at one velocity, what sets one nearer the goal than another is its
   actions, so the appended actions are the ones that move the ball toward the goal. `order=
   "progress"` (the first rule, `maze-stitched`'s data) takes the `top` that get nearest first and
   the nearest velocity among them: that mostly picks pieces already moving the right way, whatever
   their actions did;
3. until the walk is in the goal's cube or `horizon` steps long.

Every step of a stitched walk is a step the env made under a recorded random action; only the joins
jump (within one cube, to another recorded state there). Nothing is collected: no env, no
policy, no reward. The result is a Dataset like a collected one (shorter rows padded, as Minari keeps
them), meant to be trained on beside the random data it came from (`with_source`).
"""

from __future__ import annotations

import heapq

import numpy as np

from radt.data.dataset import Dataset, DatasetError
from radt.plan import DataGraph, PlanConfig, _encode, graph_for


STITCH_ORDERS = ("velocity", "progress")


def node_of(graph: DataGraph, x: np.ndarray) -> np.ndarray:
    """(...,) the node whose cube holds each point x (..., k) in the graph's dims; -1 for a cube the
    graph has no node for."""

    def cube_keys(pts):
        return _encode(np.floor((pts - graph.origin) / graph.spacing).astype(np.int64), graph.span)

    keys_nodes = cube_keys(graph.nodes)
    order = np.argsort(keys_nodes)
    sk = keys_nodes[order]
    key = cube_keys(np.asarray(x, np.float64).reshape(-1, graph.nodes.shape[1]))
    i = np.clip(np.searchsorted(sk, key), 0, len(sk) - 1)
    out = np.where((key >= 0) & (sk[i] == key), order[i], -1)
    return out.reshape(np.shape(x)[:-1])


def distance_to(graph: DataGraph, goal: int, wall_cost: float) -> np.ndarray:
    """(n,) every node's shortest distance to node `goal` along the graph's edges (inf: no way)."""
    n = len(graph.nodes)
    w = graph.weights(wall_cost)
    # incoming edges of each node, for the search backwards from the goal
    order = np.argsort(graph.edges[:, 1], kind="stable")
    fr, to, w = graph.edges[order, 0], graph.edges[order, 1], w[order]
    starts = np.searchsorted(to, np.arange(n + 1))
    dist = np.full(n, np.inf)
    dist[goal] = 0.0
    heap = [(0.0, int(goal))]
    while heap:
        d, v = heapq.heappop(heap)
        if d > dist[v]:
            continue
        lo, hi = starts[v], starts[v + 1]
        nd = d + w[lo:hi]
        better = nd < dist[fr[lo:hi]]
        for u, du in zip(fr[lo:hi][better], nd[better]):
            if du < dist[u]:
                dist[u] = du
                heapq.heappush(heap, (float(du), int(u)))
    return dist


def stitch(
    dataset: Dataset,
    episodes: int,
    hops: int = 8,
    top: int = 16,
    horizon: int | None = None,
    n_goals: int = 256,
    seed: int = 0,
    plan: PlanConfig | None = None,
    order: str = "velocity",
) -> Dataset:
    """`episodes` walks stitched from `dataset`'s pieces, each from a random data state to a random
    graph node (one of `n_goals` drawn once), `hops` recorded steps at a time (module docstring)."""
    spec = dataset.spec
    if spec.discrete:
        raise DatasetError(
            f"stitch: {spec.name}'s state is discrete; stitching joins nearly coinciding continuous states"
        )
    for name, v, lo in (("episodes", episodes, 1), ("hops", hops, 1), ("top", top, 1), ("n_goals", n_goals, 1)):
        if not isinstance(v, (int, np.integer)) or isinstance(v, bool) or v < lo:
            raise DatasetError(f"stitch {name}: {v!r}; expected an integer >= {lo}")
    if order not in STITCH_ORDERS:
        raise DatasetError(f"stitch order: {order!r}; expected one of {STITCH_ORDERS}")
    T = int(horizon or dataset.horizon)
    if T < hops:
        raise DatasetError(f"stitch horizon: {T}; expected at least hops ({hops})")
    plan = plan or PlanConfig()
    graph = graph_for(dataset, spec, plan)
    dims = list(spec.box_dims)
    other = [j for j in range(spec.state_dim) if j not in dims]
    S = np.asarray(dataset.states, np.float32)
    A = np.asarray(dataset.actions, np.float32)
    E, T1, _ = S.shape
    lengths = np.asarray(dataset.lengths, np.int64)
    node_rows = node_of(graph, S[..., dims])  # (E, T+1)
    # where a walk can go on from: data steps with `hops` recorded steps after them, grouped by node;
    # a step is indexed by its place in the flattened (E * (T+1)) rows
    t = np.arange(T1)[None]
    flat = np.flatnonzero(((t + hops <= lengths[:, None]) & (node_rows >= 0)).ravel())
    node, S_flat = node_rows.ravel(), S.reshape(E * T1, -1)
    flat = flat[np.argsort(node[flat], kind="stable")]
    first = np.searchsorted(node[flat], np.arange(len(graph.nodes) + 1))
    ahead = node[flat + hops]  # each piece's node `hops` steps on (same row: t + hops <= length)
    vel = S_flat[:, other]

    rng = np.random.default_rng(seed)
    goal_nodes = rng.choice(len(graph.nodes), size=min(n_goals, len(graph.nodes)), replace=False)
    dist = {}
    states = np.zeros((episodes, T + 1, S.shape[-1]), np.float32)
    actions = np.zeros((episodes, T, A.shape[-1]), np.float32)
    out_len = np.zeros(episodes, np.int64)
    reached = np.zeros(episodes, bool)
    for i in range(episodes):
        g = int(goal_nodes[rng.integers(len(goal_nodes))])
        if g not in dist:
            dist[g] = distance_to(graph, g, plan.wall_cost)
        d = dist[g]
        at = int(flat[rng.integers(len(flat))])  # any piece's first state is a start
        states[i, 0] = S_flat[at]
        n = 0
        while n + hops <= T:
            here = node[at]
            if here == g:
                reached[i] = True
                break
            cands = flat[first[here] : first[here + 1]]
            if not len(cands) or not np.isfinite(d[here]):
                break  # nowhere to go on from, or no way from here to the goal along the graph
            gain = d[here] - d[ahead[first[here] : first[here + 1]]]  # how much nearer each piece gets
            dv = ((vel[cands] - states[i, n, other]) ** 2).sum(-1)  # how far its velocity is from the walk's
            if not gain.max() > 0:
                break  # no piece from this cube gets nearer the goal: the walk ends here
            if order == "velocity":
                near = np.argsort(dv, kind="stable")[:top]
                j = near[int(np.argmax(gain[near]))]
                if not gain[j] > 0:  # none of the nearest velocities gets nearer: the nearest that does
                    ok = np.flatnonzero(gain > 0)
                    j = ok[int(np.argmin(dv[ok]))]
            else:  # "progress"
                best = np.argsort(-gain, kind="stable")[:top]
                best = best[gain[best] >= gain[best[0]] / 2]  # at least half as far as the best piece
                j = best[int(np.argmin(dv[best]))]
            pick = int(cands[j])
            e, t0 = divmod(pick, T1)
            states[i, n + 1 : n + hops + 1] = S[e, t0 + 1 : t0 + hops + 1]
            actions[i, n : n + hops] = A[e, t0 : t0 + hops]
            n += hops
            at = pick + hops
        out_len[i] = n
    keep = out_len >= hops
    if not keep.any():
        raise DatasetError("stitch: no walk got one piece long; the data graph joins nothing here")
    states, actions, out_len, reached = states[keep], actions[keep], out_len[keep], reached[keep]
    term = np.zeros(actions.shape[:2], bool)
    trunc = np.zeros(actions.shape[:2], bool)
    trunc[np.arange(len(out_len)), out_len - 1] = True
    meta = {
        "env": spec.name,
        "env_id": dataset.meta.get("env_id"),
        "dataset_id": f"{dataset.meta.get('dataset_id', 'data')}-stitched",
        "policy": "stitched from " + str(dataset.meta.get("policy", "the source data")),
        "seed": seed,  # the stitching's; the source's own is under "source"
        "source": {k: dataset.meta.get(k) for k in ("dataset_id", "path", "seed", "episodes", "steps")},
        "stitch": {
            "episodes": int(episodes),
            "hops": hops,
            "top": top,
            "horizon": T,
            "n_goals": n_goals,
            "seed": seed,
            "order": order,
            "kept": int(len(out_len)),  # walks at least one piece long
            "reached_goal": float(reached.mean()),  # the rest stopped where no piece got nearer, or at T
        },
        "state_low": dataset.meta.get("state_low"),
        "state_high": dataset.meta.get("state_high"),
        "box_dims": dataset.meta.get("box_dims"),
    }
    return Dataset(states, actions, out_len, term, trunc, meta)


def with_source(stitched: Dataset, source: Dataset) -> Dataset:
    """The source's episodes, then the stitched ones, in one Dataset (rows padded to the longer)."""
    T = max(stitched.horizon, source.horizon)

    def pad(x, n):
        w = [(0, 0)] * x.ndim
        w[1] = (0, n - x.shape[1])
        return np.pad(np.asarray(x), w)

    parts = [source, stitched]
    meta = dict(stitched.meta, dataset_id=f"{source.meta.get('dataset_id', 'data')}+stitched", with_source=True)
    return Dataset(
        np.concatenate([pad(p.states, T + 1) for p in parts]),
        np.concatenate([pad(p.actions, T) for p in parts]),
        np.concatenate([np.asarray(p.lengths) for p in parts]),
        np.concatenate([pad(p.terminations, T) for p in parts]),
        np.concatenate([pad(p.truncations, T) for p in parts]),
        meta,
    )

"""On-path avoid prompts for a discrete state space (cardio): ours, not the paper's.

The evaluated cardio task is "reach the goal without stepping on this state", the state being one
that the goal-only policy passes through on its way. The paper's `limited` sampler poses avoid states
drawn from the 20 most frequent ones, wherever the trajectory goes, and z then says mostly whether a
frequent state was hit: z can be read from the state alone and the prompt rarely poses the evaluated
task (issue #25). Here every prompt is built from one window of a trajectory, as the continuous
on-path prompts are (radt.data.on_path), with "the way from start to goal" taken from the data:

1. the data's transition graph: nodes are the distinct states of the dataset, an edge s -> s' where
   the data steps from s to s'; all-pairs hop distances d by BFS (`StateGraph`, made once per dataset
   and kept in memory: ~4,600 nodes for the paper's 60k steps, a dense int16 matrix).
2. windows: as radt.data.prompts.window_lengths draws them (the continuous prompts' too); start s0,
   goal g = the window's last state.
3. candidates: z = 0, a state the window visits (not s0, not g); z = 1, a state on a shortest data
   path from s0 to g (d(s0, A) + d(A, g) == d(s0, g), A not s0 or g) that the window does not visit.
   So a z = 1 prompt names a state the data's own ways to g go through, which the window went around.
   Each of `path_draws` draws per window gives one candidate of each kind (when the kind has one).
4. z from the outcome, by Alg. 1's rule (radt.data.prompts.avoid_success on the box [A +- margin]);
   it agrees with the kind by construction, and a disagreement is a bug, not a label.
5. balance: per avoid state A, as many z = 1 as z = 0 prompts are kept (radt.data.on_path.balance),
   so z cannot be read from A alone: only the trajectory tells them apart.

One avoid state per prompt (the evaluated task has one); the other box slots are padding.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from radt import boxes as boxlib
from radt.config import RelabelConfig
from radt.data.prompts import Prompts, RelabelError, _check_data, avoid_success, check_config, window_lengths
from radt.envs import ReachAvoidSpec

# int16 stand-in for "no path": sums of two stay far above any real distance in int32
UNREACHABLE = np.iinfo(np.int16).max
# windows per block when testing every node against a window's shortest paths: (block, nodes) int32
_WINDOW_BLOCK = 2048


def state_codes(states: np.ndarray) -> np.ndarray:
    """(...,) int64 the binary states (..., d) as integers (bit i = gene i)."""
    bits = np.rint(np.asarray(states)).astype(np.int64)
    if bits.shape[-1] > 62:
        raise RelabelError(f"state_codes: {bits.shape[-1]} genes do not fit one int64 code (at most 62)")
    return bits @ (np.int64(1) << np.arange(bits.shape[-1], dtype=np.int64))


@dataclass
class StateGraph:
    """The dataset's directed transition graph with its all-pairs hop distances.

    codes (n,) sorted state codes of the nodes; dist (n, n) int16, dist[a, b] the fewest data steps
    from node a to node b (UNREACHABLE: none); dist_t its transpose, contiguous (columns read as rows)."""

    codes: np.ndarray
    dist: np.ndarray
    dist_t: np.ndarray

    def lookup(self, codes: np.ndarray) -> np.ndarray:
        """Node index of each state code, -1 where the state is not a node."""
        idx = np.minimum(np.searchsorted(self.codes, codes), len(self.codes) - 1)
        return np.where(self.codes[idx] == codes, idx, -1)

    def nodes(self, codes: np.ndarray) -> np.ndarray:
        """Node index of each state code (every code must be a node)."""
        idx = self.lookup(codes)
        if np.any(idx < 0):
            raise RelabelError("StateGraph.nodes: a state that is not in the dataset's graph")
        return idx

    @classmethod
    def from_dataset(cls, states: np.ndarray, lengths: np.ndarray) -> "StateGraph":
        states, lengths = np.asarray(states), np.asarray(lengths, np.int64)
        codes = state_codes(states)  # (E, T+1)
        real = np.arange(codes.shape[1])[None] <= lengths[:, None]
        nodes, inv = np.unique(codes[real], return_inverse=True)
        node = np.full(codes.shape, -1, np.int64)
        node[real] = inv
        step = real[:, 1:]  # s_t -> s_{t+1} for t < length
        src, dst = node[:, :-1][step], node[:, 1:][step]
        edge = np.unique(src * len(nodes) + dst)
        src, dst = edge // len(nodes), edge % len(nodes)
        dist = bfs_distances(len(nodes), src, dst)
        return cls(codes=nodes, dist=dist, dist_t=np.ascontiguousarray(dist.T))


def bfs_distances(n: int, src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """(n, n) int16 hop distances of the directed graph with edges src -> dst, by one BFS per source
    (each level expanded as an array: the frontier's out-edges gathered from a CSR layout)."""
    if n >= UNREACHABLE:
        raise RelabelError(f"bfs_distances: {n} nodes do not fit int16 distances (at most {UNREACHABLE - 1})")
    order = np.argsort(src, kind="stable")
    dst = np.asarray(dst, np.int64)[order]
    indptr = np.concatenate([[0], np.cumsum(np.bincount(src, minlength=n))])
    dist = np.full((n, n), UNREACHABLE, np.int16)
    for s in range(n):
        row = dist[s]
        row[s] = 0
        frontier, level = np.array([s]), 0
        while len(frontier):
            level += 1
            starts, ends = indptr[frontier], indptr[frontier + 1]
            counts = ends - starts
            # the out-edges of every frontier node, as one index array into dst
            flat = np.repeat(starts - np.cumsum(counts) + counts, counts) + np.arange(counts.sum())
            nxt = np.unique(dst[flat])
            nxt = nxt[row[nxt] == UNREACHABLE]
            row[nxt] = level
            frontier = nxt
    return dist


# one graph per dataset array, for the life of the process (BatchSampler and make_prompts both ask)
_GRAPHS: dict[tuple, StateGraph] = {}


def state_graph(states: np.ndarray, lengths: np.ndarray) -> StateGraph:
    """StateGraph.from_dataset, cached by the arrays' identity, shape and a checksum of the lengths."""
    key = (id(states), states.shape, int(np.asarray(lengths).sum()), hash(np.asarray(lengths).tobytes()))
    if key not in _GRAPHS:
        _GRAPHS.clear()  # one dataset at a time: a (n, n) matrix each
        _GRAPHS[key] = StateGraph.from_dataset(states, lengths)
    return _GRAPHS[key]


def box_one_step_ahead(graph: StateGraph, states, lengths, boxes, box_mask) -> np.ndarray:
    """(E, S) float32, the discrete counterpart of radt.data.prompts.box_ahead: 1 where the data steps
    from s_t (t < lengths[e]) straight into an avoid state, one transition of the data's graph (s_t
    itself may be another prompt box's state: unlike the continuous test, no inside check). These are the steps where the window chose: a z = 0 window's step into the state, a z = 1
    window's step that could have entered it and did not (issue #25: the only steps that tell z apart).
    A box is its centre state ([A +- margin], one state); a state outside the data's graph has no edges."""
    states, boxes = np.asarray(states), np.asarray(boxes)
    d = states.shape[-1]

    s_node = graph.lookup(state_codes(states))  # (E, S)
    a_node = graph.lookup(state_codes((boxes[..., :d] + boxes[..., d:]) / 2))  # (E, N)
    one = graph.dist[np.maximum(s_node, 0)[:, :, None], np.maximum(a_node, 0)[:, None, :]] == 1  # (E, S, N)
    one &= (s_node >= 0)[:, :, None] & (a_node >= 0)[:, None, :] & np.asarray(box_mask, bool)[:, None, :]
    real = np.arange(states.shape[1])[None, :] < np.asarray(lengths)[:, None]
    return (real & one.any(-1)).astype(np.float32)


def _pick(mask: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per row of mask (R, C) bool, the columns of `u.shape[1]` uniform picks among its True ones
    (u (R, D) in [0, 1)); and whether the row has any. A row without any gets column 0."""
    R, C = mask.shape
    cum = np.cumsum(mask, axis=1, dtype=np.int64)  # (R, C)
    count = cum[:, -1]
    k = np.floor(u * count[:, None]).astype(np.int64)  # the k-th True (0-based), k < count
    # one searchsorted over all rows: row r's counts shifted by r * (C + 1) stay sorted
    shift = np.arange(R, dtype=np.int64)[:, None] * (C + 1)
    col = np.searchsorted((cum + shift).ravel(), (k + 1 + shift).ravel(), side="left").reshape(k.shape)
    col = col - np.arange(R)[:, None] * C
    return np.where(count[:, None] > 0, col, 0), count > 0


def balance_per_key(keys: np.ndarray, z: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Sorted indices that keep, for every value of `keys`, as many z = 1 as z = 0 rows (chosen at
    random): radt.data.on_path.balance's rule, vectorised, since here a key is one of thousands of
    states (that one loops over its few geometry bins)."""
    keys, z = np.unique(np.asarray(keys), return_inverse=True)[1], np.asarray(z, np.int64)
    order = rng.permutation(len(keys))
    group = (keys * 2 + z)[order]
    sort = np.argsort(group, kind="stable")
    rank = np.empty(len(group), np.int64)
    rank[sort] = np.arange(len(group)) - np.searchsorted(group[sort], group[sort], side="left")
    counts = np.bincount(keys * 2 + z, minlength=2 * (int(keys.max(initial=-1)) + 1)).reshape(-1, 2)
    keep = rank < counts.min(1)[keys[order]]
    return np.sort(order[keep])


def relabel_on_path_discrete(dataset, spec: ReachAvoidSpec, cfg: RelabelConfig, seed: int | None = None) -> Prompts:
    """The discrete on-path prompts of `dataset` (see the module docstring). Deterministic for a seed."""
    if not spec.discrete:
        raise RelabelError(
            f"relabel_on_path_discrete: {spec.name} is continuous; use radt.data.on_path.relabel_on_path"
        )
    check_config(cfg)
    states, lengths = _check_data(dataset, spec)
    graph = state_graph(states, lengths)
    rng = np.random.default_rng(cfg.seed if seed is None else seed)
    traj = np.repeat(np.arange(len(lengths)), cfg.path_windows)
    L = lengths[traj]
    length = window_lengths(L, cfg, rng)
    start = rng.integers(0, L - length + 1)
    R, S = len(traj), int(length.max(initial=0)) + 1
    idx = np.minimum(start[:, None] + np.arange(S)[None], (start + length)[:, None])  # held at the goal
    win_codes = state_codes(states[traj[:, None], idx])  # (R, S)
    win = graph.nodes(win_codes)
    s0, g = win[:, 0], win[np.arange(R), length]
    inner = (np.arange(S)[None] >= 1) & (np.arange(S)[None] < length[:, None])
    ends = (win == s0[:, None]) | (win == g[:, None])
    D = cfg.path_draws

    # z = 0: a visited intermediate state (not s0, not g), D picks per window
    col0, has0 = _pick(inner & ~ends, rng.random((R, D)))
    a0 = win[np.arange(R)[:, None], col0]  # (R, D) nodes

    # z = 1: a node on a shortest data path s0 -> g that the window does not visit, D picks per window
    a1, has1 = np.zeros((R, D), np.int64), np.zeros(R, bool)
    for i in range(0, R, _WINDOW_BLOCK):
        sl = slice(i, i + _WINDOW_BLOCK)
        b0, bg = s0[sl], g[sl]
        through = graph.dist[b0].astype(np.int32) + graph.dist_t[bg]  # d(s0, A) + d(A, g), (b, n)
        on = through == graph.dist[b0, bg].astype(np.int32)[:, None]
        visited = np.zeros_like(on)
        np.put_along_axis(visited, win[sl], True, axis=1)  # s0 and g among them
        a1[sl], has1[sl] = _pick(on & ~visited, rng.random((len(b0), D)))

    rows = np.concatenate([np.repeat(np.flatnonzero(has0), D), np.repeat(np.flatnonzero(has1), D)])
    avoid = np.concatenate([a0[has0].ravel(), a1[has1].ravel()])
    kind = np.concatenate([np.zeros(has0.sum() * D, np.int64), np.ones(has1.sum() * D, np.int64)])
    # a state drawn twice for one window is one prompt
    uniq = np.unique(np.stack([rows, avoid, kind], 1), axis=0)
    rows, avoid, kind = uniq[:, 0], uniq[:, 1], uniq[:, 2]

    bits = ((graph.codes[avoid][:, None] >> np.arange(spec.state_dim)) & 1).astype(np.float32)  # (P, d)
    N = cfg.n_avoid_max
    box = boxlib.from_state(bits, cfg.state_margin)  # (P, 2d)
    boxes = np.repeat(box[:, None], N, axis=1)  # padding repeats box 0, as relabel._pad does
    mask = np.zeros((len(rows), N), bool)
    mask[:, 0] = True
    win_states = np.asarray(states[traj[rows][:, None], idx[rows]], np.float32)
    z = avoid_success(win_states, length[rows], boxes, mask)
    if np.any(z != kind):
        bad = int(np.flatnonzero(z != kind)[0])
        raise RuntimeError(f"relabel_on_path_discrete: prompt {bad} drawn for z={kind[bad]} has z={z[bad]} (a bug)")
    keep = balance_per_key(avoid, z, rng)
    rows, boxes, mask, z = rows[keep], boxes[keep], mask[keep], z[keep]
    w, t0, l = traj[rows], start[rows], length[rows]
    goal = np.asarray(states[w, t0 + l], np.float32)
    return Prompts(
        traj=w.astype(np.int64),
        length=l,
        goal=goal,
        boxes=boxes.astype(np.float32),
        box_mask=mask,
        z=z.astype(np.int64),
        start=t0.astype(np.int64),
    )

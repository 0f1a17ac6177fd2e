"""Avoid-centroid samplers for hindsight avoid relabeling (paper Alg. 1 line 4, appendix A.2).

    sampler = make_sampler(cfg.sampler, spec, dataset, cfg)        # uniform | limited | contour
    centroids, info = sampler.sample(states, lengths, n, rng)      # (E, max(n), k), k = len(spec.box_dims)

A sampler only places centroids in the box dimensions (`spec.box_dims`); the relabeler draws the
widths and builds the boxes. Two samplers change that:
- `limited` on cardiogenesis places a box on a whole state (k = d_s) and fixes its width at
  2 * state_margin (paper C.2: [s - eps, s + eps]); `sampler.fixed_width` says so and w_max is unused.
- every other sampler has `fixed_width = None`: widths come from U[0, w_max].

Row i gets `n[i]` meaningful centroids; columns past n[i] hold valid filler the caller masks out.

For the relabeler's pass two, which re-samples the same trajectories many times, the per-trajectory
work (the hulls) is split from the draw: `prepared = sampler.prepare(states, lengths)` once, then
`sampler.draw(prepared, rows, n, rng)` per retry. `sample` is the two in one.

`info` is small by default (`fallback`: rows drawn uniformly because the sampler could not serve
them). With `return_info=True` it also holds what each centroid was based on, as plain arrays for
the recording layer: for the contour sampler one dict per row with `points`, `plane`, `concave`,
`convex`, `nooks`, `nook_id`, `borders`, `border_points`, `centroids`, `box_nook`. Keep it for a
handful of trajectories only: it is a Python object per row.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from concave_hull import concave_hull_indexes, convex_hull_indexes

from radt.config import PAPER_SAMPLERS, RelabelConfig
from radt.envs import ReachAvoidSpec, cell_centres
from radt.envs.maze import CELL_SIZE as MAZE_CELL_SIZE, U_MAZE  # noqa: F401  (the map's home; kept here for callers)

SAMPLERS = PAPER_SAMPLERS  # defined with the config they are named in

# concave_hull's default (concaveman's): 1 gives a detailed outline, infinity the convex hull.
CONCAVITY = 2.0
# relative to the trajectory's extent: well above float32 rounding (~1e-7), far below a real nook
_ON_HULL_TOL = 1e-5


class SamplerError(ValueError):
    """A sampler asked of an environment or dataset it does not fit."""


def maze_cell_centres(maze_map: np.ndarray = U_MAZE, cell_size: float = MAZE_CELL_SIZE) -> np.ndarray:
    """(rows, cols, 2) xy centre of every cell (radt.envs.cell_centres), the U-maze's by default."""
    return cell_centres(maze_map, cell_size)


def _uniform(spec: ReachAvoidSpec, shape: tuple[int, ...], rng: np.random.Generator) -> np.ndarray:
    dims = list(spec.box_dims)
    low, high = spec.state_low[dims], spec.state_high[dims]
    return rng.uniform(low, high, size=shape + (len(dims),)).astype(np.float32)


def _check_draw_args(states, lengths, n) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    states = np.asarray(states)
    lengths = np.asarray(lengths, dtype=np.int64)
    n = np.asarray(n, dtype=np.int64)
    if states.ndim != 3:
        raise SamplerError(f"states: expected (E, T+1, d), got shape {states.shape}")
    if lengths.shape != (states.shape[0],):
        raise SamplerError(f"lengths: expected ({states.shape[0]},), got shape {lengths.shape}")
    if lengths.size and (lengths.min() < 0 or lengths.max() > states.shape[1] - 1):
        raise SamplerError(f"lengths: must lie in [0, {states.shape[1] - 1}], got [{lengths.min()}, {lengths.max()}]")
    if n.shape != lengths.shape or (n.size and n.min() < 1):
        raise SamplerError(f"n: expected ({states.shape[0]},) box counts >= 1, got {n}")
    return states, lengths, n


@dataclass
class Prepared:
    """Per-trajectory work a sampler does once before its draws (only the contour sampler has any)."""

    n_rows: int
    fallback: np.ndarray  # (E,) bool: rows the sampler cannot serve; they are drawn uniformly
    hull: "HullGeometry | None" = None
    info: list[dict] | None = None  # per-row geometry, kept only when asked


class _Sampler:
    name = ""
    fixed_width: float | None = None

    def __init__(self, spec: ReachAvoidSpec, cfg: RelabelConfig):
        self.spec = spec
        self.cfg = cfg
        self.k = len(spec.box_dims)

    def prepare(self, states, lengths, keep_info: bool = False) -> Prepared:
        """Nothing to precompute: these samplers do not look at the trajectory."""
        E = np.asarray(lengths).shape[0]
        return Prepared(E, np.zeros(E, bool))

    def draw(self, prepared: Prepared, rows, n, rng: np.random.Generator) -> tuple[np.ndarray, dict]:
        raise NotImplementedError

    def sample(self, states, lengths, n, rng: np.random.Generator, return_info: bool = False):
        """Centroids (E, max(n), k) and info, for trajectories states[i, :lengths[i] + 1]."""
        states, lengths, n = _check_draw_args(states, lengths, n)
        prepared = self.prepare(states, lengths, keep_info=return_info)
        return self.draw(prepared, np.arange(len(lengths)), n, rng)


class UniformSampler(_Sampler):
    """Alg. 1's default: centroids uniform over the state bounds of the box dimensions."""

    name = "uniform"

    def draw(self, prepared, rows, n, rng):
        rows, n = np.asarray(rows, np.int64), np.asarray(n, np.int64)
        c = _uniform(self.spec, (len(rows), int(n.max(initial=1))), rng)
        dims = list(self.spec.box_dims)
        return c, {
            "sampler": self.name,
            "fallback": np.zeros(len(rows), bool),
            "low": self.spec.state_low[dims],
            "high": self.spec.state_high[dims],
        }


class MazeFreeCellSampler(_Sampler):
    """Limited region over a cell map (paper B.2, the maze): uniform over the free cells only, never
    inside a wall, so the model does not mistake a prompt's avoid box for the env's own hard walls.
    The map is the spec's (`cell_map`, `cell_size`) unless given."""

    name = "limited"

    def __init__(self, spec, cfg, cell_map=None, cell_size: float | None = None):
        super().__init__(spec, cfg)
        if self.k != 2:
            raise SamplerError(
                f"free-cell limited-region sampler: boxes must constrain (x, y), got box_dims {spec.box_dims}"
            )
        self.maze_map = np.asarray(spec.cell_map if cell_map is None else cell_map)
        if self.maze_map.ndim != 2:
            raise SamplerError(f"free-cell limited-region sampler: {spec.name} has no cell map (spec.cell_map)")
        self.cell_size = float(spec.cell_size if cell_size is None else cell_size)
        self.free_cells = np.argwhere(self.maze_map == 0)  # (n_free, 2) (row, col); equal areas, so uniform per cell
        self.free_centres = cell_centres(self.maze_map, self.cell_size)[self.maze_map == 0]

    def draw(self, prepared, rows, n, rng):
        rows, n = np.asarray(rows, np.int64), np.asarray(n, np.int64)
        shape = (len(rows), int(n.max(initial=1)))
        cell = rng.integers(0, len(self.free_centres), size=shape)
        offset = rng.uniform(-0.5, 0.5, size=shape + (2,)) * self.cell_size
        c = (self.free_centres[cell] + offset).astype(np.float32)
        return c, {
            "sampler": self.name,
            "fallback": np.zeros(len(rows), bool),
            "cell": self.free_cells[cell],
            "free_centres": self.free_centres,
        }


class FrequentStateSampler(_Sampler):
    """Limited region, cardiogenesis (paper C.2): a box on one of the `top_k_states` most frequent
    states of the dataset (about half the trajectories then avoid it on the first pass). A state is
    a box of margin `state_margin` around it, so the width is fixed and w_max does not apply."""

    name = "limited"

    def __init__(self, spec, cfg, dataset):
        super().__init__(spec, cfg)
        if self.k != spec.state_dim:
            raise SamplerError(
                f"frequent-state sampler: boxes must constrain every dimension, got box_dims {spec.box_dims}"
            )
        if cfg.top_k_states < 1:
            raise SamplerError(f"relabel.top_k_states: must be >= 1, got {cfg.top_k_states}")
        if not 0 < cfg.state_margin < 0.5:
            raise SamplerError(
                f"relabel.state_margin: must lie in (0, 0.5) so a box holds one state, got {cfg.state_margin}"
            )
        self.fixed_width = 2.0 * float(cfg.state_margin)
        self.top_states, self.top_counts = most_frequent_states(dataset.states, dataset.lengths, cfg.top_k_states)

    def draw(self, prepared, rows, n, rng):
        rows, n = np.asarray(rows, np.int64), np.asarray(n, np.int64)
        choice = rng.integers(0, len(self.top_states), size=(len(rows), int(n.max(initial=1))))
        return self.top_states[choice], {
            "sampler": self.name,
            "fallback": np.zeros(len(rows), bool),
            "choice": choice,
            "top_states": self.top_states,
            "top_counts": self.top_counts,
        }


def most_frequent_states(states, lengths, k: int) -> tuple[np.ndarray, np.ndarray]:
    """The k most frequent binary states among all real states (t <= length) of a dataset.

    Ties go to the smaller bit code, so the choice is deterministic. Returns (states (k', d) float32,
    counts (k',)), k' = min(k, number of distinct states)."""
    states = np.asarray(states)
    lengths = np.asarray(lengths, np.int64)
    valid = np.arange(states.shape[1])[None, :] <= lengths[:, None]
    s = states[valid]
    bits = np.rint(s).astype(np.int64)
    if np.any(np.abs(s - bits) > 1e-6) or np.any((bits != 0) & (bits != 1)):
        raise SamplerError("frequent-state sampler: states must be binary (0/1), as in cardiogenesis")
    code = bits @ (1 << np.arange(bits.shape[1], dtype=np.int64))
    uniq, counts = np.unique(code, return_counts=True)  # sorted by code
    order = np.lexsort((uniq, -counts))[:k]
    top = ((uniq[order][:, None] >> np.arange(bits.shape[1])) & 1).astype(np.float32)
    return top, counts[order]


# -- contour (hull nooks) ---------------------------------------------------------------------------


@dataclass
class HullGeometry:
    """The nooks of every prepared trajectory, flattened so a draw is pure array indexing.

    Row r owns nooks nook_start[r] : nook_start[r] + nook_count[r]; nook m has border points
    border_a[m], border_b[m] (box-dimension coordinates) and nook points
    points[pt_start[m] : pt_start[m] + pt_count[m]]."""

    nook_start: np.ndarray
    nook_count: np.ndarray
    border_a: np.ndarray
    border_b: np.ndarray
    pt_start: np.ndarray
    pt_count: np.ndarray
    points: np.ndarray
    max_nooks: int = 0


def _segment_distances(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(m, 2) points against (c, 2) segments a-b -> (m, c) Euclidean distances."""
    ab = b - a
    ap = p[:, None, :] - a[None]
    denom = np.maximum((ab * ab).sum(-1), 1e-300)
    t = np.clip((ap * ab[None]).sum(-1) / denom, 0.0, 1.0)
    r = ap - t[..., None] * ab[None]
    return np.sqrt((r * r).sum(-1))


def hull_nooks(plane: np.ndarray) -> dict:
    """Concave and convex hull of 2-D points and the nooks between them (paper A.2, Fig. 6a).

    A nook is a run of consecutive concave-hull points that are not on the convex hull; its two
    borders are the concave-hull points on either side of the run (both on the convex hull). "On
    the convex hull" means on its boundary, not only a Graham-scan vertex: the scan drops collinear
    points, and a point on a hull edge cannot be the inside of a nook.
    Returns indices into `plane`: concave, convex, nook_points (flat), nook_id, borders (m, 2)."""
    empty = np.zeros(0, np.int64)
    out = {"concave": empty, "convex": empty, "nooks": empty, "nook_id": empty, "borders": np.zeros((0, 2), np.int64)}
    p = np.asarray(plane, np.float64)
    if len(p) < 3:
        return out
    extent = float(np.ptp(p, axis=0).max())
    if not np.isfinite(extent) or extent <= 0:
        return out  # all points equal: concave_hull crashes on the empty convex hull this gives
    convex = np.asarray(convex_hull_indexes(p), np.int64)
    out["convex"] = convex
    if len(convex) < 3:  # collinear points: no area, no nook
        return out
    concave = np.asarray(
        concave_hull_indexes(p, concavity=CONCAVITY, convex_hull_indexes=convex.astype(np.int32)), np.int64
    )
    out["concave"] = concave
    hull_pts = p[convex]
    nxt = np.arange(1, len(convex) + 1) % len(convex)
    dist = _segment_distances(p[concave], hull_pts, hull_pts[nxt]).min(axis=1)
    # states are float32: a point within float32 noise of the boundary is on it (else a straight
    # path would show nooks 1e-8 deep)
    on = dist <= _ON_HULL_TOL * extent
    if on.all() or not on.any():
        return out
    h = len(concave)
    shift = int(np.argmax(on))  # start the cycle on the convex hull so no run wraps around the end
    cyc = concave[(np.arange(h) + shift) % h]
    off = ~on[(np.arange(h) + shift) % h]  # off[0] is False
    edge = np.diff(np.concatenate([off, [False]]).astype(np.int8))
    starts = np.flatnonzero(edge == 1) + 1  # off goes False -> True after these
    ends = np.flatnonzero(edge == -1)  # ... and True -> False after these
    borders = np.stack([cyc[starts - 1], cyc[(ends + 1) % h]], axis=1)
    nook_id = np.cumsum(np.concatenate([[0], edge[:-1] == 1]))[off] - 1 if off.any() else np.zeros(0, np.int64)
    out.update(nooks=cyc[off], nook_id=nook_id.astype(np.int64), borders=borders)
    return out


class ContourSampler(_Sampler):
    """Contour-based sampling (paper A.2, used for FetchReachObstacle): a centroid in a nook of the
    trajectory's outline, so the trajectory seems to wrap around the box.

    Projection: the hulls are 2-D, the gripper path 3-D. We project each trajectory on its own plane
    of largest variance (PCA of its box-dimension points), not on a fixed xy: a random-policy Fetch
    path moves as much in z as in x (bounds 0.65 vs 0.7 m), and a fixed plane would flatten a path
    that bends up-down into a blob without nooks; the top-two principal plane keeps the most of its
    outline. For k = 2 (maze) the points are used as they are. No coordinate is invented: a
    centroid is lifted back to all k dimensions by interpolating the trajectory's own points,
        p = a + u (b - a),   centroid = p + v (q - p),   u, v ~ U[0, 1),
    a, b the nook's border points, q a random point of the nook: a point between the border segment
    and the nook, i.e. in the pocket the trajectory wraps around; the off-plane coordinate(s) come
    from the same interpolation. A box's nook is drawn per box (distinct nooks while there are
    enough). A trajectory without a nook is drawn uniformly and counted in `fallback`.
    """

    name = "contour"

    def __init__(self, spec, cfg):
        super().__init__(spec, cfg)
        if self.k < 2:
            raise SamplerError(
                f"contour sampler: needs at least 2 box dimensions for a hull, got box_dims {spec.box_dims}"
            )

    def project(self, pts: np.ndarray, valid: np.ndarray) -> np.ndarray:
        """(E, S, k) box-dimension points -> (E, S, 2) on each trajectory's plane of largest variance."""
        if self.k == 2:
            return pts.astype(np.float64)
        w = valid[..., None].astype(np.float64)
        x = pts.astype(np.float64)
        mean = (x * w).sum(1, keepdims=True) / np.maximum(w.sum(1, keepdims=True), 1)
        xc = (x - mean) * w
        cov = np.einsum("esi,esj->eij", xc, xc)
        _, vecs = np.linalg.eigh(cov)  # ascending eigenvalues
        return np.einsum("esi,eij->esj", x - mean, vecs[:, :, -2:][:, :, ::-1])

    def prepare(self, states, lengths, keep_info: bool = False) -> Prepared:
        states = np.asarray(states)
        lengths = np.asarray(lengths, np.int64)
        E = states.shape[0]
        S = int(lengths.max(initial=0)) + 1
        pts = np.asarray(states[:, :S][..., list(self.spec.box_dims)], np.float32)
        valid = np.arange(S)[None, :] <= lengths[:, None]
        plane = self.project(pts, valid)
        nook_count = np.zeros(E, np.int64)
        border_a, border_b, pt_count, nook_pts, infos = [], [], [], [], []
        for i in range(E):
            m = int(lengths[i]) + 1
            h = hull_nooks(plane[i, :m])
            nb = len(h["borders"])
            nook_count[i] = nb
            if nb:
                border_a.append(pts[i, h["borders"][:, 0]])
                border_b.append(pts[i, h["borders"][:, 1]])
                pt_count.append(np.bincount(h["nook_id"], minlength=nb))
                nook_pts.append(pts[i, h["nooks"]])
            if keep_info:
                h["points"] = pts[i, :m].copy()
                h["plane"] = plane[i, :m].astype(np.float32)
                h["border_points"] = pts[i, h["borders"]] if nb else np.zeros((0, 2, self.k), np.float32)
                infos.append(h)
        cat = lambda xs, shape: np.concatenate(xs) if xs else np.zeros(shape)  # noqa: E731
        starts = lambda counts: np.cumsum(counts) - counts  # noqa: E731  (offsets of ragged runs)
        pt_count_a = cat(pt_count, (0,)).astype(np.int64)
        geom = HullGeometry(
            nook_start=starts(nook_count).astype(np.int64),
            nook_count=nook_count,
            border_a=cat(border_a, (0, self.k)).astype(np.float32),
            border_b=cat(border_b, (0, self.k)).astype(np.float32),
            pt_start=starts(pt_count_a).astype(np.int64),
            pt_count=pt_count_a,
            points=cat(nook_pts, (0, self.k)).astype(np.float32),
            max_nooks=int(nook_count.max(initial=0)),
        )
        return Prepared(E, nook_count == 0, hull=geom, info=infos if keep_info else None)

    def draw(self, prepared, rows, n, rng):
        rows, n = np.asarray(rows, np.int64), np.asarray(n, np.int64)
        g = prepared.hull
        B, N = len(rows), int(n.max(initial=1))
        count = g.nook_count[rows]
        has = count > 0
        # distinct nooks per row while n <= count: a random permutation of the row's nooks, cycled
        M = max(g.max_nooks, 1)
        keys = rng.random((B, M))
        keys[np.arange(M)[None, :] >= count[:, None]] = np.inf
        perm = np.argsort(keys, axis=1)
        j = np.arange(N)[None, :] % np.maximum(count, 1)[:, None]
        local = np.take_along_axis(perm, j, axis=1)
        nook = np.where(has[:, None], g.nook_start[rows][:, None] + local, 0)
        u, v, w = rng.random((B, N, 1)), rng.random((B, N, 1)), rng.random((B, N))
        uniform = _uniform(self.spec, (B, N), rng)
        if len(g.pt_count):
            q_idx = g.pt_start[nook] + np.minimum((w * g.pt_count[nook]).astype(np.int64), g.pt_count[nook] - 1)
            a, b, q = g.border_a[nook], g.border_b[nook], g.points[q_idx]
            p = a + u * (b - a)
            c = np.where(has[:, None, None], p + v * (q - p), uniform).astype(np.float32)
        else:
            c = uniform
        info = {"sampler": self.name, "fallback": ~has}
        if prepared.info is not None:
            box_nook = np.where(has[:, None], local, -1)
            info["hulls"] = [
                dict(prepared.info[r], centroids=c[i, : n[i]], box_nook=box_nook[i, : n[i]]) for i, r in enumerate(rows)
            ]
        return c, info


def make_sampler(name: str, spec: ReachAvoidSpec, dataset, cfg: RelabelConfig) -> _Sampler:
    """The centroid sampler `name` (uniform | limited | contour) for this environment.

    `limited` means the free cells for the maze and the most frequent dataset states for
    cardiogenesis; Fetch has no limited region (use uniform or contour)."""
    if name == "uniform":
        return UniformSampler(spec, cfg)
    if name == "contour":
        return ContourSampler(spec, cfg)
    if name == "limited":
        if spec.limited_region == "free_cells":
            return MazeFreeCellSampler(spec, cfg)
        if spec.limited_region == "frequent_states":
            if dataset is None:
                raise SamplerError(
                    f"limited sampler for {spec.name}: needs the dataset to count its most frequent states"
                )
            return FrequentStateSampler(spec, cfg, dataset)
        raise SamplerError(
            f"relabel.sampler=limited: no limited region is defined for {spec.name!r} (spec.limited_region: "
            "free_cells or frequent_states); use uniform or contour"
        )
    raise SamplerError(f"relabel.sampler: unknown sampler {name!r}; expected one of {SAMPLERS}")

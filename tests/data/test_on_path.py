"""On-path avoid relabeling (ours): boxes drawn the evaluator's way on each window's own segment,
z from the outcome, balanced against geometry; the mixtures; the batch's windows and `ahead` labels."""

import numpy as np
import pytest

from radt import boxes as B
from radt.config import RelabelConfig
from radt.data import relabel as R
from radt.data.on_path import along_route, corridor_route, geometry, relabel_on_path, route_points
from radt.data.samplers import U_MAZE, maze_cell_centres

from test_relabel import FETCH, MAZE, fetch_ds, maze_ds


def _cfg(**kw):
    return RelabelConfig(**{"sampler": "path", "w_max": 0.16, "path_w_min": 0.04, **kw})


def _brute_crosses(lo, hi, p0, p1, n=4001):
    t = np.linspace(0, 1, n)[:, None]
    pts = p0 + t * (p1 - p0)
    return bool(np.any(np.all((pts >= lo) & (pts <= hi), -1)))


def test_segment_crosses_matches_dense_sampling():
    rng = np.random.default_rng(0)
    for _ in range(400):
        lo = rng.uniform(-1, 0.5, 3)
        hi = lo + rng.uniform(0.05, 1.0, 3)
        p0, p1 = rng.uniform(-1.5, 1.5, (2, 3))
        if rng.random() < 0.2:  # axis-parallel segments exercise the d = 0 branch
            p1[rng.integers(3)] = p0[rng.integers(3)]
        got = bool(B.segment_crosses(lo, hi, p0, p1))
        want = _brute_crosses(lo, hi, p0, p1)
        # dense sampling can miss a graze of a corner; it never finds a crossing that is not there
        assert got or not want


def test_segment_distance():
    assert B.segment_distance(np.array([0.0, 1.0]), np.array([-1.0, 0.0]), np.array([1.0, 0.0])) == pytest.approx(1.0)
    assert B.segment_distance(np.array([3.0, 0.0]), np.array([-1.0, 0.0]), np.array([1.0, 0.0])) == pytest.approx(2.0)


@pytest.mark.parametrize("make,sp", [(fetch_ds, FETCH), (maze_ds, MAZE)])
def test_prompts_are_windows_with_outcome_z_and_no_box_on_an_end(make, sp):
    ds = make(E=64, T=40)
    cfg = _cfg(path_windows=8, path_draws=8, w_max=0.3 if sp is MAZE else 0.16)
    p = relabel_on_path(ds, sp, cfg, seed=1)
    assert len(p) > 0
    dims = list(sp.box_dims)
    for i in range(0, len(p), max(1, len(p) // 200)):
        t, a, l = p.traj[i], p.start[i], p.length[i]
        assert 0 <= a and a + l <= ds.lengths[t] and l >= 1
        win = ds.states[t, a : a + l + 1]
        np.testing.assert_array_equal(p.goal[i], win[-1])
        box = p.boxes[i][p.box_mask[i]]
        inside = B.contains(box, win).any(-1)  # (l + 1,)
        assert p.z[i] == int(not inside.any())
        assert not inside[0] and not inside[-1]  # neither the start nor the goal is in a box
        w = B.widths(box)[:, dims]
        assert np.all(w >= cfg.path_w_min - 1e-6) and np.all(w <= cfg.w_max + 1e-6)
    # free dimensions span the state bounds, as every avoid box's do
    free = [d for d in range(sp.state_dim) if d not in dims]
    lo, hi = B.split(p.boxes)
    np.testing.assert_array_equal(lo[..., free], np.broadcast_to(sp.state_low[free], lo[..., free].shape))
    np.testing.assert_array_equal(hi[..., free], np.broadcast_to(sp.state_high[free], hi[..., free].shape))


def test_z_is_balanced_within_every_geometry_bin():
    ds = fetch_ds(E=96, T=40)
    cfg = _cfg(path_windows=8, path_draws=8, path_crossing_share=0.0)
    p = relabel_on_path(ds, FETCH, cfg, seed=0)
    dims = list(FETCH.box_dims)
    lo, hi = B.split(p.boxes)
    start = ds.states[p.traj, p.start][:, dims]
    g = geometry(lo[..., dims], hi[..., dims], np.stack([start, p.goal[:, dims]], 1), p.box_mask)
    from radt.data.on_path import _bin_keys

    keys = _bin_keys(g, cfg.path_w_min, cfg.w_max)
    for k in np.unique(keys):
        z = p.z[keys == k]
        assert (z == 1).sum() == (z == 0).sum()
    assert p.z.mean() == 0.5


def test_crossing_share_is_reached_when_possible():
    ds = fetch_ds(E=96, T=40)
    p = relabel_on_path(ds, FETCH, _cfg(path_windows=8, path_draws=8, path_crossing_share=0.8), seed=0)
    dims = list(FETCH.box_dims)
    lo, hi = B.split(p.boxes)
    route = np.stack([ds.states[p.traj, p.start][:, dims], p.goal[:, dims]], 1)
    g = geometry(lo[..., dims], hi[..., dims], route, p.box_mask)
    assert g["crossing"].mean() >= 0.79 or (~g["crossing"]).sum() == 0


def test_deterministic_for_a_seed():
    ds = fetch_ds()
    a, b = relabel_on_path(ds, FETCH, _cfg(), seed=3), relabel_on_path(ds, FETCH, _cfg(), seed=3)
    for f in ("traj", "start", "length", "boxes", "z"):
        np.testing.assert_array_equal(getattr(a, f), getattr(b, f))


def test_bad_settings_name_the_field():
    ds = fetch_ds()
    with pytest.raises(R.RelabelError, match="path_min_len"):
        relabel_on_path(ds, FETCH, _cfg(path_min_len=10, path_max_len=5))
    with pytest.raises(R.RelabelError, match="path_w_min"):
        relabel_on_path(ds, FETCH, _cfg(path_w_min=0.5))
    with pytest.raises(R.RelabelError, match="mix_sampler"):
        R.check_config(_cfg(mix_sampler="bogus"))
    with pytest.raises(R.RelabelError, match="per_batch"):
        R.check_config(_cfg(mode="per_batch"))
    with pytest.raises(R.RelabelError, match="mix_fraction"):
        R.make_prompts(ds, FETCH, _cfg(mix_fraction=0.3))  # no mix_sampler


def test_mixture_shares_and_box_free_rows():
    ds = fetch_ds(E=64, T=30)
    cfg = _cfg(mix_sampler="uniform", mix_fraction=0.3, box_free_fraction=0.1)
    p = R.make_prompts(ds, FETCH, cfg)
    own = relabel_on_path(ds, FETCH, cfg, cfg.seed)
    free = ~p.box_mask.any(1)
    assert free.mean() == pytest.approx(0.1, abs=0.01)
    assert np.all(p.z[free] == 1)
    mixed = np.arange(len(p)) >= len(own)
    assert (mixed & ~free).mean() == pytest.approx(0.3, abs=0.01)
    assert np.all(p.start[mixed & ~free] == 0)  # the paper's prompts are whole prefixes


def test_batches_read_the_window_and_label_box_ahead():
    ds = fetch_ds(E=64, T=30)
    bs = R.BatchSampler(ds, FETCH, _cfg(), seed=0, pad_to="dataset")
    b = bs.sample(256)
    # every row's states are its window: s_0 is the window's start, s_{l-1} the step before the goal
    assert b["start"].any()
    for i in range(256):
        t, a, l = b["traj"][i], b["start"][i], int(b["traj_mask"][i].sum())
        np.testing.assert_array_equal(b["states"][i, :l], ds.states[t, a : a + l])
        np.testing.assert_array_equal(b["actions"][i, :l], ds.actions[t, a : a + l])
        np.testing.assert_array_equal(b["goal"][i], ds.states[t, a + l])
    # ahead: outside every box, with the straight way to the goal through one
    dims = list(FETCH.box_dims)
    lo, hi = B.split(b["boxes"])
    for i in range(0, 256, 7):
        for t in range(int(b["traj_mask"][i].sum())):
            s = b["states"][i, t, dims]
            inside = np.all((s >= lo[i, 0, dims]) & (s <= hi[i, 0, dims]))
            cross = B.segment_crosses(lo[i, 0, dims], hi[i, 0, dims], s, b["goal"][i, dims])
            assert b["ahead"][i, t] == float(b["box_mask"][i, 0] and cross and not inside)
    assert b["ahead"][~b["traj_mask"]].sum() == 0


# -- routes: the way a box is drawn along (straight segment, or the U-maze's corridor) -----------------


def _free(xy):
    """Is each (x, y) in a free cell of the U-maze (points on a cell border count for both cells)?"""
    j = np.clip(np.floor(xy[..., 0] + 2.5 + np.array([-1e-6, 1e-6])[:, None]), 0, 4).astype(int)
    i = np.clip(np.floor(2.5 - xy[..., 1] + np.array([-1e-6, 1e-6])[:, None]), 0, 4).astype(int)
    return (U_MAZE[i[:, None], j[None]] == 0).any((0, 1))


def test_corridor_route_joins_start_and_goal_without_entering_a_wall():
    centres = maze_cell_centres()[U_MAZE == 0]
    rng = np.random.default_rng(0)
    a, b = rng.integers(0, len(centres), (2, 300))
    start = centres[a] + rng.uniform(-0.45, 0.45, (300, 2))
    goal = centres[b] + rng.uniform(-0.45, 0.45, (300, 2))
    route = corridor_route(start, goal)
    np.testing.assert_allclose(route[:, 0], start, atol=1e-6)
    np.testing.assert_allclose(route[:, -1], goal, atol=1e-6)
    t = np.linspace(0, 1, 41)[:, None, None]
    for r in route:
        pts = (r[:-1] + t * (r[1:] - r[:-1])).reshape(-1, 2)
        assert _free(pts).all(), r
    # between the two top cells and the two bottom cells of the U: the whole way round, 6 cell lengths
    top_left, bottom_left = np.array([[-1.0, 1.0]]), np.array([[-1.0, -1.0]])
    r = corridor_route(top_left, bottom_left)
    assert np.linalg.norm(np.diff(r[0], axis=0), axis=-1).sum() == pytest.approx(6.0)
    # the straight segment would go through the wall between them; the route does not
    assert not _free(np.linspace(top_left[0], bottom_left[0], 11)).all()


def test_along_route_is_the_arc_length_share():
    rng = np.random.default_rng(1)
    s0, g = rng.uniform(-1, 1, (50, 3)), rng.uniform(-1, 1, (50, 3))
    u = rng.uniform(0, 1, (50, 2, 1))
    np.testing.assert_allclose(along_route(np.stack([s0, g], 1), u), s0[:, None] + u * (g - s0)[:, None], atol=1e-9)
    route = corridor_route(np.array([[-1.0, 1.0]]), np.array([[-1.0, -1.0]]))  # 6 unit legs round the U
    pts = along_route(route, np.array([[[0.0], [0.25], [0.5], [1.0]]]))
    np.testing.assert_allclose(pts[0], [[-1, 1], [0.5, 1], [1, 0], [-1, -1]], atol=1e-6)


def test_maze_boxes_are_drawn_along_the_corridor():
    ds = maze_ds(E=96, T=40)
    cfg = _cfg(path_windows=8, path_draws=8, w_max=0.4, path_w_min=0.2, path_crossing_share=0.0)
    p = relabel_on_path(ds, MAZE, cfg, seed=0)
    dims = list(MAZE.box_dims)
    start, goal = ds.states[p.traj, p.start][:, dims], p.goal[:, dims]
    c = B.centroid(p.boxes[:, 0])[:, dims]
    corridor, straight = route_points(start, goal, MAZE, "corridor"), np.stack([start, goal], 1)
    bends = (corridor[:, 1:-1] != goal[:, None]).any((1, 2))  # routes that turn at a cell centre
    assert bends.sum() >= 100
    d = lambda route: B.segment_distance(c[:, None], route[:, :-1], route[:, 1:]).min(-1)  # noqa: E731
    # drawn along the corridor: nearer to it than to the straight segment where the two part
    assert np.median(d(corridor)[bends]) < np.median(d(straight)[bends])
    np.testing.assert_array_equal(route_points(start, goal, MAZE, "auto"), corridor)
    with pytest.raises(R.RelabelError, match="corridor"):
        route_points(start, goal, FETCH, "corridor")


def test_per_batch_draws_its_path_fraction_from_on_path_windows():
    ds = maze_ds(E=64, T=40)
    cfg = RelabelConfig(
        sampler="limited",
        mode="per_batch",
        random_prefix=True,
        w_max=0.4,
        path_w_min=0.2,
        path_fraction=0.25,
        path_windows=8,
        path_draws=8,
    )
    bs = R.BatchSampler(ds, MAZE, cfg, seed=0, pad_to="dataset")
    b = bs.sample(64)
    n_path = 16  # a fixed count: round(0.25 * 64)
    assert not b["start"][:-n_path].any()  # Alg. 2's rows are prefixes from the trajectory's start
    assert b["start"][-n_path:].any()
    pool = bs.path_pool
    for i in range(64 - n_path, 64):  # each on-path row is a pool prompt's window, its steps from 0
        t, a, l = b["traj"][i], b["start"][i], int(b["traj_mask"][i].sum())
        np.testing.assert_array_equal(b["states"][i, :l], ds.states[t, a : a + l])
        np.testing.assert_array_equal(b["timesteps"][i, :3], [0, 1, 2])
        assert ((pool.traj == t) & (pool.start == a) & (pool.length == l) & (pool.z == b["z"][i])).any()
    # resumable: the pool is remade from the seed, the stream from the saved rng
    state = bs.state_dict()
    again = R.BatchSampler(ds, MAZE, cfg, seed=5, pad_to="dataset")
    again.load_state_dict(state)
    np.testing.assert_array_equal(again.sample(8)["states"], bs.sample(8)["states"])
    with pytest.raises(R.RelabelError, match="path_fraction"):
        R.check_config(RelabelConfig(sampler="limited", mode="paired", path_fraction=0.3))
    with pytest.raises(R.RelabelError, match="path_fraction"):
        R.check_config(RelabelConfig(sampler="limited", mode="per_batch", path_fraction=1.0))
    with pytest.raises(R.RelabelError, match="context_len"):
        R.BatchSampler(ds, MAZE, cfg, seed=0, context_len=8)

"""Avoid-centroid samplers: uniform bounds, maze free cells, cardio frequent states, contour nooks."""

import types
from collections import Counter

import numpy as np
import pytest

from radt.config import RelabelConfig
from radt.data import samplers as S
from radt.envs import spec

FETCH, MAZE, CARDIO = spec("fetch"), spec("maze"), spec("cardio")


def _states(points, sp, fill=None):
    """(T+1, k) box-dimension points -> (1, T+1, d_s) states (other dims mid-bounds)."""
    pts = np.asarray(points, np.float32)
    st = np.tile((sp.state_low + sp.state_high) / 2, (1, len(pts), 1)).astype(np.float32)
    st[0][:, list(sp.box_dims)] = pts
    return st


def _seg(a, b, n):
    a, b = np.asarray(a, float), np.asarray(b, float)
    return a + np.linspace(0, 1, n, endpoint=False)[:, None] * (b - a)


def gull_u():
    """A path that comes in level, dips into a U (tips (0, 1) and (1, 1), floor y = 0) and leaves level:
    the region between the legs is a nook of its outline."""
    return np.concatenate(
        [
            _seg((-1, 0.8), (0, 1), 8),
            _seg((0, 1), (0.3, 0), 10),
            _seg((0.3, 0), (0.7, 0), 6),
            _seg((0.7, 0), (1, 1), 10),
            _seg((1, 1), (2, 0.8), 8),
            [[2, 0.8]],
        ]
    )


def inside_u(xy, tol=1e-6):
    """Between the legs of gull_u's U: x from the left leg (0,1)-(0.3,0) to the right leg (0.7,0)-(1,1)."""
    x, y = xy[..., 0], xy[..., 1]
    left, right = 0.3 * (1 - y), 0.7 + 0.3 * y
    return (y >= -tol) & (y <= 1 + tol) & (x >= left - tol) & (x <= right + tol)


def test_maze_map_and_cell_centres_match_gymnasium_robotics():
    maps = pytest.importorskip("gymnasium_robotics.envs.maze.maps")
    maze_mod = pytest.importorskip("gymnasium_robotics.envs.maze.maze")
    assert np.array_equal(S.U_MAZE, np.array(maps.U_MAZE))
    maze = maze_mod.Maze(maps.U_MAZE, maze_size_scaling=1, maze_height=0.4)
    centres = S.maze_cell_centres()
    for i in range(5):
        for j in range(5):
            assert np.allclose(centres[i, j], maze.cell_rowcol_to_xy(np.array([i, j])))
            assert np.allclose(centres[i, j], (j - 2, 2 - i))


def test_maze_centroids_never_inside_a_wall_and_cover_every_free_cell():
    sampler = S.make_sampler("limited", MAZE, None, RelabelConfig(sampler="limited"))
    st = np.zeros((500, 2, 4), np.float32)
    c, info = sampler.sample(st, np.ones(500, np.int64), np.full(500, 4), np.random.default_rng(0))
    assert c.shape == (500, 4, 2)
    xy = c.reshape(-1, 2)
    # gymnasium_robotics' cell_xy_to_rowcol, written out: i = floor(2.5 - y), j = floor(x + 2.5)
    i, j = np.floor(2.5 - xy[:, 1]).astype(int), np.floor(xy[:, 0] + 2.5).astype(int)
    assert (S.U_MAZE[i, j] == 0).all()
    assert len(set(zip(i, j))) == int((S.U_MAZE == 0).sum())
    assert (xy >= MAZE.state_low[:2]).all() and (xy <= MAZE.state_high[:2]).all()


def test_cardio_top_states_are_the_most_frequent():
    rng = np.random.default_rng(1)
    pool = rng.integers(0, 2, (40, 15))
    weights = np.arange(40, 0, -1) ** 2
    idx = rng.choice(40, size=(30, 11), p=weights / weights.sum())
    states = pool[idx].astype(np.float32)
    lengths = rng.integers(3, 11, 30)
    states[np.arange(11)[None, :] > lengths[:, None]] = 1.0  # padding must not be counted
    counts = Counter(tuple(states[e, t].astype(int)) for e in range(30) for t in range(lengths[e] + 1))
    top, n = S.most_frequent_states(states, lengths, 20)
    assert len(top) == 20
    threshold = sorted(counts.values(), reverse=True)[19]
    for s, c in zip(top, n):
        assert counts[tuple(s.astype(int))] == c >= threshold
    assert list(n) == sorted(n, reverse=True)
    ds = types.SimpleNamespace(states=states, lengths=lengths)
    sampler = S.make_sampler("limited", CARDIO, ds, RelabelConfig(sampler="limited"))
    assert sampler.fixed_width == pytest.approx(0.002)
    c, _ = sampler.sample(states, lengths, np.full(30, 3), np.random.default_rng(0))
    top_set = {tuple(s) for s in top.astype(int)}
    assert {tuple(x) for x in c.reshape(-1, 15).astype(int)} <= top_set


def test_cardio_limited_rejects_non_binary_states():
    ds = types.SimpleNamespace(states=np.full((2, 3, 15), 0.5, np.float32), lengths=np.array([2, 2]))
    with pytest.raises(S.SamplerError, match="binary"):
        S.make_sampler("limited", CARDIO, ds, RelabelConfig(sampler="limited"))


def test_hull_nooks_of_a_square_with_a_dent():
    # square outline with one point pushed inward near a top corner (concaveman digs toward a point
    # within edge length / concavity of an end): that point is the only nook
    sq = np.array([[0, 0], [0.5, 0], [1, 0], [1, 0.5], [1, 1], [0.3, 0.8], [0, 1], [0, 0.5]], float)
    h = S.hull_nooks(sq)
    assert set(h["convex"]) == {0, 2, 4, 6}
    assert list(h["nooks"]) == [5] and len(h["borders"]) == 1
    assert set(h["borders"][0]) == {4, 6}
    # points on convex-hull edges (0.5,0), (1,0.5), (0,0.5) are not nooks although the scan drops them


@pytest.mark.parametrize("plane", ["xy", "xz"])
def test_contour_puts_the_centroid_inside_the_u(plane):
    u = gull_u()
    pts = np.zeros((len(u), 3))
    a, b = (0, 1) if plane == "xy" else (0, 2)
    c_ = 2 if plane == "xy" else 1
    # scale the unit U into the Fetch workspace
    origin, scale = np.array([1.1, 0.5, 0.5]), 0.2
    pts[:, a], pts[:, b] = origin[a] + scale * u[:, 0], origin[b] + scale * u[:, 1]
    pts[:, c_] = origin[c_]
    st = np.repeat(_states(pts, FETCH), 300, axis=0)
    lengths = np.full(300, len(u) - 1)
    sampler = S.make_sampler("contour", FETCH, None, RelabelConfig(sampler="contour"))
    c, info = sampler.sample(st, lengths, np.ones(300, np.int64), np.random.default_rng(0), return_info=True)
    assert not info["fallback"].any()
    h = info["hulls"][0]
    tips = {int(np.argmin(np.abs(u - t).sum(1))) for t in ((0, 1), (1, 1))}
    u_nook = [m for m, br in enumerate(h["borders"]) if set(br.tolist()) == tips]
    assert len(u_nook) == 1, f"no nook bordered by the U's tips: borders {h['borders']}"
    chosen = np.array([hh["box_nook"][0] for hh in info["hulls"]])
    in_u = chosen == u_nook[0]
    assert 20 < in_u.sum() < 300  # the U's nook is drawn, and so are the others
    unit = np.stack([(c[:, 0, a] - origin[a]) / scale, (c[:, 0, b] - origin[b]) / scale], -1)
    assert inside_u(unit[in_u], tol=1e-4).all()
    assert unit[in_u, 1].min() < 0.95  # strictly inside, not only on the mouth
    np.testing.assert_allclose(c[:, 0, c_], origin[c_], atol=1e-6)  # off-plane coordinate from the path
    # recording info is index-consistent
    assert h["points"].shape == (len(u), 3) and h["border_points"].shape == (len(h["borders"]), 2, 3)
    assert set(h["nooks"]) <= set(h["concave"]) and not set(h["nooks"]) & set(h["convex"])


def test_contour_without_a_nook_falls_back_to_uniform():
    still = np.repeat(_states(np.tile([[1.3, 0.7, 0.6]], (11, 1)), FETCH), 2, axis=0)
    line = _states(np.linspace([1.1, 0.5, 0.5], [1.5, 0.9, 0.8], 11), FETCH)
    st = np.concatenate([still, line])
    sampler = S.make_sampler("contour", FETCH, None, RelabelConfig(sampler="contour"))
    c, info = sampler.sample(st, np.full(3, 10), np.full(3, 2), np.random.default_rng(0))
    assert info["fallback"].all()
    lo, hi = FETCH.state_low[:3], FETCH.state_high[:3]
    assert ((c >= lo) & (c <= hi)).all()
    assert not np.allclose(c[0], [1.3, 0.7, 0.6], atol=1e-3)


def test_samplers_are_deterministic_and_in_bounds():
    rng = np.random.default_rng(3)
    pos = np.clip(np.array([1.34, 0.75, 0.55]) + np.cumsum(rng.uniform(-0.03, 0.03, (40, 31, 3)), 1), 1.0, 1.6)
    st = np.concatenate([_states(p, FETCH) for p in pos])
    lengths = rng.integers(5, 31, 40)
    n = rng.integers(1, 4, 40)
    for name in ("uniform", "contour"):
        sm = S.make_sampler(name, FETCH, None, RelabelConfig(sampler=name))
        c1, _ = sm.sample(st, lengths, n, np.random.default_rng(7))
        c2, _ = sm.sample(st, lengths, n, np.random.default_rng(7))
        c3, _ = sm.sample(st, lengths, n, np.random.default_rng(8))
        assert c1.shape == (40, 3, 3) and np.array_equal(c1, c2) and not np.array_equal(c1, c3)
        assert ((c1 >= FETCH.state_low[:3] - 1e-6) & (c1 <= FETCH.state_high[:3] + 1e-6)).all()


def test_make_sampler_errors_name_the_problem():
    with pytest.raises(S.SamplerError, match="no limited region.*fetch"):
        S.make_sampler("limited", FETCH, None, RelabelConfig())
    with pytest.raises(S.SamplerError, match="unknown sampler 'hull'"):
        S.make_sampler("hull", FETCH, None, RelabelConfig())
    with pytest.raises(S.SamplerError, match="needs the dataset"):
        S.make_sampler("limited", CARDIO, None, RelabelConfig())


def test_hull_nooks_runs_match_a_plain_loop():
    """Nooks = maximal runs (cyclic) of concave-hull points off the convex hull, bordered by on-hull points."""
    from concave_hull import concave_hull_indexes, convex_hull_indexes

    rng = np.random.default_rng(4)
    for _ in range(40):
        p = np.cumsum(rng.uniform(-0.03, 0.03, (41, 2)), 0)
        h = S.hull_nooks(p)
        convex = list(convex_hull_indexes(p))
        concave = list(concave_hull_indexes(p, concavity=S.CONCAVITY, convex_hull_indexes=np.array(convex, np.int32)))
        poly = p[convex]

        def on_hull(x):
            for a, b in zip(poly, np.roll(poly, -1, 0)):
                t = np.clip(np.dot(x - a, b - a) / np.dot(b - a, b - a), 0, 1)
                if np.linalg.norm(x - (a + t * (b - a))) <= S._ON_HULL_TOL * np.ptp(p, 0).max():
                    return True
            return False

        on = [on_hull(p[i]) for i in concave]
        start = on.index(True)
        cyc = concave[start:] + concave[:start]
        on = on[start:] + on[:start]
        runs, cur = [], None
        for i, (idx, o) in enumerate(zip(cyc, on)):
            if not o and cur is None:
                cur = [cyc[i - 1], []]
            if not o:
                cur[1].append(idx)
            if o and cur is not None:
                runs.append((cur[0], idx, cur[1]))
                cur = None
        if cur is not None:
            runs.append((cur[0], cyc[0], cur[1]))
        assert [tuple(b) for b in h["borders"]] == [(a, b) for a, b, _ in runs]
        assert list(h["nooks"]) == [i for _, _, pts in runs for i in pts]
        assert list(h["nook_id"]) == [m for m, (_, _, pts) in enumerate(runs) for _ in pts]

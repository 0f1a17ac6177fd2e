"""On-path avoid prompts for discrete states (ours, radt.data.on_path_discrete): the data's transition
graph and its distances, avoid states on the window or on a shortest data path, z from the outcome,
z not readable from the avoid state, and the per_batch on-path share for cardio."""

from collections import deque
import types

import numpy as np
import pytest

from radt import boxes as B
from radt.config import RelabelConfig
from radt.data import on_path_discrete as OD
from radt.data import relabel as R
from radt.data.on_path import relabel_on_path

from test_relabel import CARDIO, brute_z


def walk_ds(E=80, T=12, seed=0, genes=5):
    """Random walks that flip one of the first `genes` genes per step (or stay), from random starts
    among a few states; rows past each length hold random states the relabeler must ignore."""
    rng = np.random.default_rng(seed)
    base = rng.integers(0, 2, (4, 15))
    s = base[rng.integers(0, 4, E)].copy()
    st = np.zeros((E, T + 1, 15), np.float32)
    st[:, 0] = s
    for t in range(T):
        flip = rng.integers(0, genes + 1, E)  # genes: stay
        rows = np.flatnonzero(flip < genes)
        s[rows, flip[rows]] ^= 1
        st[:, t + 1] = s
    lengths = rng.integers(4, T + 1, E)
    pad = np.arange(T + 1)[None] > lengths[:, None]
    st[pad] = rng.integers(0, 2, (int(pad.sum()), 15))
    return types.SimpleNamespace(
        states=st, actions=rng.integers(0, 15, (E, T)).astype(np.int64), lengths=lengths, spec=CARDIO
    )


def brute_distances(ds) -> dict:
    """{code: {code: hops}} by BFS over the data's own steps (real states only), in plain Python."""
    codes = OD.state_codes(ds.states)
    succ = {}
    for e, l in enumerate(ds.lengths):
        for t in range(l + 1):
            succ.setdefault(int(codes[e, t]), set())
        for t in range(l):
            succ[int(codes[e, t])].add(int(codes[e, t + 1]))
    dist = {}
    for a in succ:
        d, q = {a: 0}, deque([a])
        while q:
            u = q.popleft()
            for v in succ[u]:
                if v not in d:
                    d[v] = d[u] + 1
                    q.append(v)
        dist[a] = d
    return dist


def _cfg(**kw):
    return RelabelConfig(
        **{
            "sampler": "path",
            "state_margin": 0.001,
            "path_windows": 8,
            "path_draws": 4,
            "path_min_len": 2,
            "path_max_len": 12,
            **kw,
        }
    )


def test_graph_distances_match_a_plain_bfs():
    ds = walk_ds(seed=3)
    g = OD.StateGraph.from_dataset(ds.states, ds.lengths)
    want = brute_distances(ds)
    assert sorted(want) == list(g.codes)  # nodes: the real states only, padding ignored
    for i, a in enumerate(g.codes):
        for j, b in enumerate(g.codes):
            assert g.dist[i, j] == want[int(a)].get(int(b), OD.UNREACHABLE)
            assert g.dist_t[j, i] == g.dist[i, j]


def test_box_one_step_ahead_marks_the_steps_the_data_goes_from_straight_into_the_avoid_state():
    ds = walk_ds(seed=3)
    graph = OD.state_graph(ds.states, ds.lengths)
    succ = {}  # the data's own one-step successors, in plain Python
    codes = OD.state_codes(ds.states)
    for e, l in enumerate(ds.lengths):
        for t in range(l):
            succ.setdefault(int(codes[e, t]), set()).add(int(codes[e, t + 1]))
    E, S = 6, 10
    states = ds.states[:E, :S]
    lengths = np.minimum(ds.lengths[:E], S)
    avoid = ds.states[E : 2 * E, 2]  # a state each row may or may not step into
    avoid[1] = 1 - ds.states[1, 0]  # (most likely) no state of the data: no edges into it
    boxes = np.concatenate([avoid - 0.001, avoid + 0.001], -1)[:, None].repeat(2, 1)
    mask = np.ones((E, 2), bool)
    mask[:, 1] = False  # a padded box slot counts for nothing
    boxes[:, 1] = np.concatenate([ds.states[0, 0] - 0.001, ds.states[0, 0] + 0.001])
    got = OD.box_one_step_ahead(graph, states, lengths, boxes, mask)
    want = np.zeros((E, S), np.float32)
    for e in range(E):
        a = int(OD.state_codes(avoid[e]))
        for t in range(lengths[e]):
            want[e, t] = a in succ.get(int(codes[e, t]), set()) and a != int(codes[e, t])
    np.testing.assert_array_equal(got, want)
    assert want.any()  # the check saw marked steps


def test_pick_draws_only_true_columns_and_all_of_them():
    rng = np.random.default_rng(0)
    mask = rng.random((50, 9)) < 0.3
    mask[0] = False
    col, has = OD._pick(mask, rng.random((50, 400)))
    assert not has[0] and has[1:].tolist() == mask[1:].any(1).tolist()
    for r in np.flatnonzero(has):
        assert mask[r, col[r]].all()
        assert set(col[r]) == set(np.flatnonzero(mask[r]))  # 400 draws reach every True column


def test_balance_per_key_keeps_as_many_of_each_z_per_key():
    rng = np.random.default_rng(1)
    keys = rng.integers(0, 30, 2000) * 7919  # sparse, large keys
    z = (rng.random(2000) < np.where(keys % 3 == 0, 0.8, 0.3)).astype(np.int64)
    keep = OD.balance_per_key(keys, z, rng)
    assert np.all(np.diff(keep) > 0)
    for k in np.unique(keys):
        n1, n0 = int(((keys == k) & (z == 1)).sum()), int(((keys == k) & (z == 0)).sum())
        kept = keep[keys[keep] == k]
        assert (z[kept] == 1).sum() == (z[kept] == 0).sum() == min(n0, n1)


def test_avoid_state_is_on_the_window_or_a_shortest_data_path_and_z_is_the_outcome():
    ds = walk_ds(seed=0)
    p = relabel_on_path(ds, CARDIO, _cfg(), seed=1)  # dispatched on spec.discrete
    assert len(p) > 50 and set(p.z.tolist()) == {0, 1}
    dist = brute_distances(ds)
    codes = OD.state_codes(ds.states)
    for i in range(len(p)):
        t, a, l = p.traj[i], p.start[i], p.length[i]
        assert a >= 0 and l >= 1 and a + l <= ds.lengths[t]
        win = ds.states[t, a : a + l + 1]
        np.testing.assert_array_equal(p.goal[i], win[-1])
        assert p.box_mask[i].tolist() == [True] + [False] * (p.box_mask.shape[1] - 1)
        box = p.boxes[i, 0]
        A = int(OD.state_codes(B.centroid(box)))
        assert p.z[i] == brute_z(win, l, p.boxes[i], p.box_mask[i])
        s0, g, visited = int(codes[t, a]), int(codes[t, a + l]), set(codes[t, a : a + l + 1].tolist())
        assert A not in (s0, g)
        if p.z[i] == 0:
            assert A in set(codes[t, a + 1 : a + l].tolist())  # an intermediate state of the window
        else:
            assert A not in visited
            assert dist[s0].get(A, 1 << 30) + dist[A].get(g, 1 << 30) == dist[s0][g]


def test_z_is_not_readable_from_the_avoid_state_alone():
    ds = walk_ds(E=200, seed=2)
    p = relabel_on_path(ds, CARDIO, _cfg(), seed=0)
    A = OD.state_codes(B.centroid(p.boxes[:, 0]))
    # the best guess of z from A alone: each A's majority z
    right = sum(max(int((p.z[A == a] == 1).sum()), int((p.z[A == a] == 0).sum())) for a in np.unique(A))
    assert right / len(p) <= 0.52
    assert abs(p.z.mean() - 0.5) < 0.02
    # before the balance the kinds differ in which states they name (the test could fail)
    assert len(np.unique(A)) > 10


def test_deterministic_for_a_seed_and_refuses_continuous_specs():
    ds = walk_ds(seed=4)
    a, b = (relabel_on_path(ds, CARDIO, _cfg(), seed=5) for _ in range(2))
    np.testing.assert_array_equal(a.boxes, b.boxes)
    np.testing.assert_array_equal(a.traj, b.traj)
    from test_relabel import FETCH

    with pytest.raises(R.RelabelError, match="continuous"):
        OD.relabel_on_path_discrete(ds, FETCH, _cfg())


def test_per_batch_path_fraction_for_cardio():
    ds = walk_ds(E=120, seed=6)
    cfg = RelabelConfig(
        sampler="limited",
        top_k_states=5,
        state_margin=0.001,
        mode="per_batch",
        random_prefix=True,
        path_fraction=0.5,
        path_windows=8,
        path_draws=4,
        path_min_len=2,
        path_max_len=12,
    )
    bs = R.BatchSampler(ds, CARDIO, cfg, seed=0)
    b = bs.sample(64)
    path = np.flatnonzero(b["start"] > 0)
    assert len(path) > 0  # on-path windows (a window from step 0 is indistinguishable, and fine)
    for i in range(64):
        t, a, l = b["traj"][i], b["start"][i], int(b["traj_mask"][i].sum())
        win = ds.states[t, a : a + l + 1]
        np.testing.assert_array_equal(b["states"][i, :l], win[:l])
        assert b["z"][i] == brute_z(win, l, b["boxes"][i], b["box_mask"][i])
    assert b["timesteps"][path, 0].tolist() == [0] * len(path)  # windows count from their own start


def test_per_batch_box_free_share_beside_the_on_path_one():
    ds = walk_ds(E=120, seed=7)
    cfg = RelabelConfig(
        sampler="limited",
        top_k_states=5,
        state_margin=0.001,
        mode="per_batch",
        random_prefix=True,
        path_fraction=0.5,
        box_free_fraction=0.25,
        path_windows=8,
        path_draws=4,
        path_min_len=2,
        path_max_len=12,
    )
    b = R.BatchSampler(ds, CARDIO, cfg, seed=0).sample(64)
    free = ~b["box_mask"].any(1)
    assert free.sum() == 16 and (b["z"][free] == 1).all() and (b["start"][free] == 0).all()
    assert (b["k"][free] == b["traj_mask"][free]).all()  # no box: every real step is outside
    for i in np.flatnonzero(free):
        l = int(b["traj_mask"][i].sum())
        np.testing.assert_array_equal(b["goal"][i], ds.states[b["traj"][i], l])
    with pytest.raises(R.RelabelError, match="path_fraction \\+ box_free_fraction"):
        R.BatchSampler(
            ds, CARDIO, RelabelConfig(sampler="limited", mode="per_batch", path_fraction=0.6, box_free_fraction=0.4)
        )

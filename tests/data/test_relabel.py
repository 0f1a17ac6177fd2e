"""Hindsight goal and two-pass avoid relabeling, checked against brute-force Python loops."""

import types

import numpy as np
import pytest

from radt import boxes as B
from radt.config import RelabelConfig
from radt.data import relabel as R
from radt.data.samplers import most_frequent_states
from radt.envs import spec

FETCH, MAZE, CARDIO = spec("fetch"), spec("maze"), spec("cardio")


def _pad_garbage(states, lengths, sp, rng):
    """Rows past lengths[i] are padding: fill them with in-bounds states the relabeler must ignore."""
    pad = np.arange(states.shape[1])[None, :] > lengths[:, None]
    states[pad] = rng.uniform(sp.state_low, sp.state_high, (int(pad.sum()), sp.state_dim))
    return states


def fetch_ds(E=48, T=30, seed=0):
    rng = np.random.default_rng(seed)
    start = np.array([1.34, 0.75, 0.555]) + rng.uniform(-0.05, 0.05, (E, 1, 3))
    pos = np.concatenate([start, start + np.cumsum(rng.uniform(-0.03, 0.03, (E, T, 3)), 1)], 1)
    st = np.zeros((E, T + 1, 10), np.float32)
    st[..., :3] = np.clip(pos, FETCH.state_low[:3], FETCH.state_high[:3])
    lengths = rng.integers(T // 2, T + 1, E)
    st = _pad_garbage(st, lengths, FETCH, rng)
    return types.SimpleNamespace(
        states=st, actions=rng.uniform(-1, 1, (E, T, 4)).astype(np.float32), lengths=lengths, spec=FETCH
    )


def maze_ds(E=48, T=40, seed=0):
    rng = np.random.default_rng(seed)
    xy = np.clip(rng.uniform(-1.2, 1.2, (E, 1, 2)) + np.cumsum(rng.normal(0, 0.08, (E, T + 1, 2)), 1), -1.45, 1.45)
    st = np.zeros((E, T + 1, 4), np.float32)
    st[..., :2] = xy
    st[..., 2:] = np.clip(rng.normal(0, 1, (E, T + 1, 2)), -5, 5)
    lengths = rng.integers(5, T + 1, E)
    st = _pad_garbage(st, lengths, MAZE, rng)
    return types.SimpleNamespace(
        states=st, actions=rng.uniform(-1, 1, (E, T, 2)).astype(np.float32), lengths=lengths, spec=MAZE
    )


def cardio_ds(E=60, T=12, seed=0, pool_size=30):
    rng = np.random.default_rng(seed)
    pool = rng.integers(0, 2, (pool_size, 15))
    st = pool[rng.integers(0, pool_size, (E, T + 1))].astype(np.float32)
    lengths = rng.integers(3, T + 1, E)
    return types.SimpleNamespace(
        states=st, actions=rng.integers(0, 15, (E, T)).astype(np.int64), lengths=lengths, spec=CARDIO
    )


def brute_inside(state, box):
    d = len(state)
    return all(box[i] <= state[i] <= box[d + i] for i in range(d))


def brute_z(states, length, boxes, mask):
    for t in range(length + 1):
        for j in range(len(boxes)):
            if mask[j] and brute_inside(states[t], boxes[j]):
                return 0
    return 1


CASES = {
    "fetch-uniform": (fetch_ds, dict(sampler="uniform", n_avoid_max=2)),
    "fetch-contour": (fetch_ds, dict(sampler="contour", n_avoid_max=3, random_prefix=True, min_prefix=5)),
    "maze-limited": (maze_ds, dict(sampler="limited", w_max=0.4, n_avoid_max=3)),
    "maze-contour": (maze_ds, dict(sampler="contour", w_max=0.4)),
    "cardio-limited": (cardio_ds, dict(sampler="limited", random_prefix=True)),
}


@pytest.fixture(scope="module", params=sorted(CASES))
def relabeled(request):
    make, kw = CASES[request.param]
    ds = make()
    cfg = RelabelConfig(max_retries=16, **kw)
    return ds, cfg, R.relabel_paired(ds, ds.spec, cfg, seed=0)


def test_z_matches_brute_force_on_every_prompt(relabeled):
    ds, cfg, p = relabeled
    for i in range(len(p)):
        assert p.z[i] == brute_z(ds.states[p.traj[i]], p.length[i], p.boxes[i], p.box_mask[i]), f"prompt {i}"


def test_pairs_differ_in_z_and_only_in_the_prompt(relabeled):
    ds, cfg, p = relabeled
    # contour trajectories with no nook are dropped, both rows of their pair (relabel.no_nook=drop)
    E = len(ds.lengths) - p.sampler_fallbacks
    assert len(p) == 2 * E
    first, second = np.arange(E), np.arange(E, 2 * E)
    assert np.array_equal(p.traj[first], p.traj[second]) and len(set(p.traj[first])) == E
    assert np.array_equal(p.length[first], p.length[second])
    assert np.array_equal(p.goal[first], p.goal[second])
    assert np.all(p.z[first] + p.z[second] == 1)
    assert p.z.mean() == 0.5


def test_goal_is_the_last_state_of_the_used_prefix(relabeled):
    ds, cfg, p = relabeled
    np.testing.assert_array_equal(p.goal, ds.states[p.traj, p.length])
    full = ds.lengths[p.traj]
    assert np.all(p.length <= full)
    if cfg.random_prefix:
        assert np.all(p.length >= np.minimum(cfg.min_prefix, full)) and np.any(p.length < full)
    else:
        assert np.array_equal(p.length, full)


def test_boxes_respect_w_max_counts_bounds_and_padding(relabeled):
    ds, cfg, p = relabeled
    sp = ds.spec
    dims = list(sp.box_dims)
    free = [i for i in range(sp.state_dim) if i not in dims]
    assert p.boxes.shape == (len(p), cfg.n_avoid_max, 2 * sp.state_dim) and p.box_mask.dtype == bool
    counts = p.box_mask.sum(1)
    assert counts.min() >= cfg.n_avoid_min and counts.max() <= cfg.n_avoid_max
    assert np.all(p.box_mask[:, 0])
    assert np.all(p.box_mask[:, :-1] >= p.box_mask[:, 1:])  # real boxes first
    w = B.widths(p.boxes)[p.box_mask]
    if sp.name == "cardio":
        np.testing.assert_allclose(w, 2 * cfg.state_margin, atol=1e-6)
    else:
        assert w[:, dims].min() >= 0 and w[:, dims].max() <= cfg.w_max + 1e-6
        if len(dims) > 1:
            assert np.abs(w[:, dims] - w[:, dims[:1]]).max() < 1e-6  # cubes / squares
    lo, hi = B.split(p.boxes[p.box_mask])
    np.testing.assert_array_equal(lo[:, free], np.broadcast_to(sp.state_low[free], lo[:, free].shape))
    np.testing.assert_array_equal(hi[:, free], np.broadcast_to(sp.state_high[free], hi[:, free].shape))
    c = B.centroid(p.boxes[p.box_mask])[:, dims]
    assert np.all(c >= sp.state_low[dims] - 1e-5) and np.all(c <= sp.state_high[dims] + 1e-5)
    two = counts >= 2
    if two.any():  # the second box is its own draw, not a copy of the first
        assert (p.boxes[two, 1] != p.boxes[two, 0]).any(-1).mean() > 0.8
    # padding slots repeat the first box
    pad = ~p.box_mask
    np.testing.assert_array_equal(p.boxes[pad], np.broadcast_to(p.boxes[:, :1], p.boxes.shape)[pad])


def test_cardio_boxes_are_top_20_states():
    ds = cardio_ds(pool_size=60)
    cfg = RelabelConfig(sampler="limited", max_retries=32)
    p = R.relabel_paired(ds, CARDIO, cfg, seed=1)
    top, _ = most_frequent_states(ds.states, ds.lengths, 20)
    top_boxes = B.from_state(top, cfg.state_margin)
    real = p.boxes[:, 0]
    is_top = (np.abs(real[:, None, :] - top_boxes[None]) < 1e-6).all(-1).any(-1)
    E = len(ds.lengths)
    assert is_top[:E].all()  # pass one always draws from the top states
    assert (~is_top[E:]).sum() <= p.fallbacks  # pass two leaves them only in a counted fallback


def test_pass_two_terminates_on_adversarial_trajectories_and_counts_fallbacks():
    # maze-sized: one trajectory visits everything (a 0.05 grid over the whole bounds), one stays still
    g = np.linspace(-1.5, 1.5, 61)
    grid = np.stack(np.meshgrid(g, g), -1).reshape(-1, 2)
    T = len(grid) - 1
    st = np.zeros((4, T + 1, 4), np.float32)
    st[0, :, :2] = grid
    st[1, :, :2] = grid[::-1]
    st[2, :, :2] = (0.3, -0.2)
    st[3, :, :2] = (-1.0, 1.0)
    ds = types.SimpleNamespace(states=st, actions=np.zeros((4, T, 2), np.float32), lengths=np.full(4, T), spec=MAZE)
    for max_retries in (0, 4):
        cfg = RelabelConfig(sampler="uniform", w_max=0.4, n_avoid_max=2, max_retries=max_retries)
        p = R.relabel_paired(ds, MAZE, cfg, seed=0)
        for i in range(len(p)):
            assert p.z[i] == brute_z(st[p.traj[i]], p.length[i], p.boxes[i], p.box_mask[i])
        assert np.all(p.z[:4] + p.z[4:] == 1)
        assert p.fallbacks >= 2  # the still rows cannot be hit by chance
        if max_retries == 0:
            assert p.fallbacks == 4
        # a z = 1 box among the grid points must be narrower than their spacing
        w = B.widths(p.boxes)[:, :, 0]
        for i in range(4, 8):
            if p.traj[i] < 2 and p.z[i] == 1:
                assert w[i][p.box_mask[i]].max() < 0.05 + 1e-6


def test_pass_two_fallback_for_cardio_when_every_top_state_is_visited():
    # 5 distinct states in the whole dataset, each trajectory visits all of them: the top states give
    # z = 0 always, so z = 1 needs a box on a state no trajectory visits
    rng = np.random.default_rng(0)
    pool = rng.integers(0, 2, (5, 15)).astype(np.float32)
    st = np.stack([np.concatenate([pool, pool[rng.permutation(5)]]) for _ in range(6)])[:, :9]
    ds = types.SimpleNamespace(states=st, actions=np.zeros((6, 8), np.int64), lengths=np.full(6, 8), spec=CARDIO)
    p = R.relabel_paired(ds, CARDIO, RelabelConfig(sampler="limited", max_retries=8), seed=0)
    assert np.all(p.z[:6] == 0) and np.all(p.z[6:] == 1) and p.fallbacks == 6
    for i in range(len(p)):
        assert p.z[i] == brute_z(st[p.traj[i]], p.length[i], p.boxes[i], p.box_mask[i])
    np.testing.assert_allclose(B.widths(p.boxes), 0.002, atol=1e-6)


def test_maze_boxes_never_centre_inside_a_wall_fallbacks_included():
    from radt.data.samplers import U_MAZE, maze_cell_centres

    rng = np.random.default_rng(2)
    free = maze_cell_centres()[U_MAZE == 0]
    # trajectories in the free cells; rows 0-1 cover all free space densely (z = 1 then needs a direct
    # box, and the farthest points from every state are inside the walls), row 2 parks in a corner
    g = np.linspace(-0.49, 0.49, 15)
    dense = (free[:, None, None, :] + np.stack(np.meshgrid(g, g), -1)[None]).reshape(-1, 2)
    T = len(dense) - 1
    st = np.zeros((12, T + 1, 4), np.float32)
    st[..., :2] = free[rng.integers(0, len(free), (12, T + 1))] + rng.uniform(-0.45, 0.45, (12, T + 1, 2))
    st[0, :, :2], st[1, :, :2], st[2, :, :2] = dense, dense[::-1], (-1.2, -1.2)
    ds = types.SimpleNamespace(states=st, actions=np.zeros((12, T, 2), np.float32), lengths=np.full(12, T), spec=MAZE)
    p = R.relabel_paired(ds, MAZE, RelabelConfig(sampler="limited", w_max=0.4, n_avoid_max=3, max_retries=2), seed=0)
    assert p.fallbacks >= 3
    c = B.centroid(p.boxes[p.box_mask])[:, :2]
    i, j = np.floor(2.5 - c[:, 1]).astype(int), np.floor(c[:, 0] + 2.5).astype(int)
    assert (U_MAZE[i, j] == 0).all()
    for r in range(len(p)):
        assert p.z[r] == brute_z(st[p.traj[r]], p.length[r], p.boxes[r], p.box_mask[r])


def test_relabel_is_deterministic_for_a_seed():
    ds = fetch_ds(E=20)
    cfg = RelabelConfig(sampler="contour", n_avoid_max=2, random_prefix=True)
    a, b, c = (R.relabel_paired(ds, FETCH, cfg, seed=s) for s in (5, 5, 6))
    for f in ("traj", "length", "goal", "boxes", "box_mask", "z"):
        assert np.array_equal(getattr(a, f), getattr(b, f)), f
    assert not np.array_equal(a.boxes, c.boxes)


def test_bad_input_names_the_value():
    ds = fetch_ds(E=4)
    ds.lengths = ds.lengths.copy()
    ds.lengths[2] = 0
    with pytest.raises(R.RelabelError, match=r"lengths\[2\] = 0"):
        R.relabel_paired(ds, FETCH, RelabelConfig(), seed=0)
    with pytest.raises(R.RelabelError, match=r"\(E, T\+1, 4\) for maze"):
        R.relabel_paired(fetch_ds(E=4), MAZE, RelabelConfig(), seed=0)
    with pytest.raises(R.RelabelError, match="n_avoid_min/max"):
        R.relabel_paired(fetch_ds(E=4), FETCH, RelabelConfig(n_avoid_min=3, n_avoid_max=2), seed=0)


# -- batches -------------------------------------------------------------------------------------


def brute_k(states, length, boxes, mask, T):
    k = np.zeros(T, np.float32)
    for t in range(length):
        k[t] = 0.0 if any(mask[j] and brute_inside(states[t], boxes[j]) for j in range(len(boxes))) else 1.0
    return k


@pytest.mark.parametrize("prefix", [True, False])
@pytest.mark.parametrize("mode", ["paired", "per_batch"])
@pytest.mark.parametrize("make,sampler", [(fetch_ds, "contour"), (cardio_ds, "limited")])
def test_batches_shapes_masks_padding_and_labels(make, sampler, mode, prefix):
    ds = make()
    sp = ds.spec
    cfg = RelabelConfig(sampler=sampler, mode=mode, n_avoid_max=2, random_prefix=prefix, max_retries=16)
    bs = R.BatchSampler(ds, sp, cfg, seed=3)
    b = bs.sample(32)
    T = ds.states.shape[1] - 1
    d, N = sp.state_dim, cfg.n_avoid_max
    shapes = {
        "states": (32, T, d),
        "timesteps": (32, T),
        "traj_mask": (32, T),
        "goal": (32, d),
        "boxes": (32, N, 2 * d),
        "box_mask": (32, N),
        "z": (32,),
        "k": (32, T),
        "traj": (32,),
    }
    for key, shape in shapes.items():
        assert b[key].shape == shape, key
    assert b["actions"].shape == ((32, T) if sp.discrete else (32, T, sp.action_dim))
    assert b["actions"].dtype == (np.int64 if sp.discrete else np.float32)
    assert b["states"].dtype == np.float32 and b["k"].dtype == np.float32 and b["z"].dtype == np.int64
    assert b["traj_mask"].dtype == bool and b["box_mask"].dtype == bool
    np.testing.assert_array_equal(b["timesteps"], np.broadcast_to(np.arange(T), (32, T)))
    length = b["traj_mask"].sum(1)
    assert np.all(b["traj_mask"] == (np.arange(T)[None] < length[:, None]))  # right padding
    assert np.all(length <= ds.lengths[b["traj"]]) and np.all(length >= 1)
    pad = ~b["traj_mask"]
    assert np.all(b["states"][pad] == 0) and np.all(b["actions"][pad] == 0) and np.all(b["k"][pad] == 0)
    real = b["traj_mask"]
    np.testing.assert_array_equal(b["states"][real], ds.states[b["traj"]][:, :T][real])
    np.testing.assert_array_equal(b["goal"], ds.states[b["traj"], length])
    for i in range(32):
        st = ds.states[b["traj"][i]]
        assert b["z"][i] == brute_z(st, length[i], b["boxes"][i], b["box_mask"][i])
        np.testing.assert_array_equal(b["k"][i], brute_k(st, length[i], b["boxes"][i], b["box_mask"][i], T))
    zs = np.concatenate([bs.sample(64)["z"] for _ in range(4)])
    assert 0.3 < zs.mean() < 0.7


def test_batch_padding_to_the_longest_row():
    ds = maze_ds()
    bs = R.BatchSampler(ds, MAZE, RelabelConfig(sampler="limited", w_max=0.4), seed=0, pad_to="batch")
    b = bs.sample(8)
    assert b["states"].shape[1] == b["traj_mask"].sum(1).max()


@pytest.mark.parametrize("mode", ["paired", "per_batch"])
def test_resume_gives_identical_next_batches(mode):
    ds = fetch_ds(E=24)
    cfg = RelabelConfig(sampler="contour", mode=mode, n_avoid_max=2, random_prefix=True)
    a = R.BatchSampler(ds, FETCH, cfg, seed=11)
    a.sample(16)
    state = a.state_dict()
    want = [a.sample(16) for _ in range(3)]
    b = R.BatchSampler(ds, FETCH, cfg, seed=999)
    b.load_state_dict(state)
    got = [b.sample(16) for _ in range(3)]
    for x, y in zip(want, got):
        for key in x:
            np.testing.assert_array_equal(x[key], y[key], err_msg=key)
    other_mode = "per_batch" if mode == "paired" else "paired"
    other = R.BatchSampler(ds, FETCH, RelabelConfig(sampler="contour", mode=other_mode), seed=0)
    with pytest.raises(R.RelabelError, match="resume with the same data"):
        other.load_state_dict(state)


def test_batch_sampler_uses_given_prompts():
    ds = fetch_ds(E=10)
    cfg = RelabelConfig()
    p = R.relabel_paired(ds, FETCH, cfg, seed=0).take(np.array([3, 13]))  # one trajectory, both z
    b = R.BatchSampler(ds, FETCH, cfg, seed=0, prompts=p).sample(50)
    assert set(b["traj"]) == {3} and set(b["z"]) == {0, 1}


def test_relabel_stats_reports_balance_widths_and_fallbacks():
    ds = fetch_ds(E=30)
    cfg = RelabelConfig(sampler="contour", n_avoid_max=2)
    d = R.relabel_stats(ds, FETCH, cfg)
    assert d["trajectories"] == 30 and d["prompts"] == 60 and d["z1_paired"] == 0.5
    assert sum(d["box_counts"].values()) == 60 and set(d["box_counts"]) <= {1, 2}
    assert 0 <= d["box_width"]["min"] <= d["box_width"]["median"] <= d["box_width"]["max"] <= cfg.w_max + 1e-6
    assert 0 <= d["fallback_rate"] <= 1 and d["seconds"] > 0
    text = R.format_relabel_stats(d)
    assert "sampler=contour" in text and "z = 1" in text and "fallback" in text


@pytest.mark.parametrize("sampler", ["contour", "uniform"])
def test_relabel_examples_carry_what_the_boxes_were_based_on(sampler):
    ds = fetch_ds(E=30)
    cfg = RelabelConfig(sampler=sampler, n_avoid_max=3)
    ex = R.relabel_examples(ds, FETCH, cfg, n=5, seed=0)
    assert len(ex["traj"]) == 5 == len(ex["info"]["hulls"]) and len(set(ex["traj"])) == 5
    for i, h in enumerate(ex["info"]["hulls"]):
        t, L = ex["traj"][i], ex["length"][i]
        np.testing.assert_array_equal(h["points"], ds.states[t, : L + 1, :3])
        n = ex["box_mask"][i].sum()
        np.testing.assert_allclose(h["centroids"], B.centroid(ex["boxes"][i, :n])[:, :3], atol=1e-6)
        assert ex["z"][i] == brute_z(ds.states[t], L, ex["boxes"][i], ex["box_mask"][i])
        if sampler == "contour":
            assert {"concave", "convex", "nooks", "border_points"} <= set(h)


def test_loguniform_prefixes_favour_short_ones_and_stay_in_range():
    from radt.config import RelabelConfig
    from radt.data.relabel import prefix_lengths

    lengths = np.full(20000, 50)
    rng = np.random.default_rng(0)
    uni = prefix_lengths(lengths, RelabelConfig(random_prefix=True), rng)
    log = prefix_lengths(lengths, RelabelConfig(random_prefix=True, prefix_sampling="loguniform"), rng)
    assert uni.min() >= 1 and uni.max() <= 50 and log.min() >= 1 and log.max() <= 50
    assert set(np.unique(log)) == set(range(1, 51))  # every length can be drawn
    assert np.median(log) < 10 < np.median(uni)  # P(l) ~ 1/l: median about sqrt(51)
    short = prefix_lengths(np.array([1, 2, 3]), RelabelConfig(random_prefix=True, prefix_sampling="loguniform"), rng)
    assert np.all(short >= 1) and np.all(short <= [1, 2, 3])


def test_last_state_fraction_keeps_that_share_of_whole_trajectories():
    from radt.config import ConfigError, RelabelConfig
    from radt.data.relabel import prefix_lengths

    lengths = np.full(20000, 120)
    rng = np.random.default_rng(1)
    base = RelabelConfig(random_prefix=True, prefix_sampling="loguniform")
    plain = prefix_lengths(lengths, base, rng)
    cfg = RelabelConfig(random_prefix=True, prefix_sampling="loguniform", last_state_fraction=0.3)
    cfg.check()
    mixed = prefix_lengths(lengths, cfg, rng)
    whole = (plain == 120).mean()  # the log-uniform draw's own share of whole trajectories (~0.2%)
    assert whole < 0.01 and abs((mixed == 120).mean() - (0.3 + 0.7 * whole)) < 0.015
    assert mixed.min() >= 1 and np.median(mixed[mixed < 120]) < 15  # the rest stay log-uniform
    for bad in (1.5, -0.1):
        with pytest.raises(ConfigError, match=f"last_state_fraction: {bad}; expected a share"):
            RelabelConfig(random_prefix=True, last_state_fraction=bad).check()
    with pytest.raises(ConfigError, match="random_prefix"):
        RelabelConfig(last_state_fraction=0.3).check()


def _goal_in_box(ds, p):
    return np.array(
        [
            any(
                p.box_mask[i][j] and brute_inside(ds.states[p.traj[i]][p.length[i]], p.boxes[i][j])
                for j in range(len(p.boxes[i]))
            )
            for i in range(len(p))
        ]
    )


@pytest.mark.parametrize("max_retries", [0, 16])
@pytest.mark.parametrize(
    "make,kw",
    [
        (fetch_ds, dict(sampler="contour", random_prefix=True, prefix_sampling="loguniform")),
        (maze_ds, dict(sampler="limited", w_max=0.4, n_avoid_max=3, random_prefix=True)),
    ],
)
def test_goal_outside_boxes_keeps_every_goal_out_and_the_pairs_exact(make, kw, max_retries):
    ds = make()
    plain = R.relabel_paired(ds, ds.spec, RelabelConfig(max_retries=max_retries, **kw), seed=0)
    assert _goal_in_box(ds, plain).mean() > 0  # the paper's relabeling does pose such tasks (in pass one)
    cfg = RelabelConfig(max_retries=max_retries, goal_outside_boxes=True, **kw)
    p = R.relabel_paired(ds, ds.spec, cfg, seed=0)
    E = len(p) // 2  # trajectories with no nook are dropped (relabel.no_nook=drop)
    for i in range(len(p)):
        assert p.z[i] == brute_z(ds.states[p.traj[i]], p.length[i], p.boxes[i], p.box_mask[i]), f"prompt {i}"
    assert np.all(p.z[:E] + p.z[E:] == 1)
    # a z = 0 with the goal outside needs a state apart from the goal (a one-step prefix that did not move has none)
    dims = list(ds.spec.box_dims)
    apart = np.array(
        [
            np.abs(ds.states[p.traj[i]][: p.length[i]][:, dims] - p.goal[i, dims]).max(initial=0) > 1e-4
            for i in range(len(p))
        ]
    )
    assert not _goal_in_box(ds, p)[apart].any()
    if max_retries == 0:
        assert p.fallbacks == len(ds.lengths)  # every pass-two row went through the direct builders
    stats = R.relabel_stats(ds, ds.spec, cfg)
    assert stats["goal_inside_rate"] <= (~apart).mean()


@pytest.mark.parametrize("mode", ["paired", "per_batch"])
def test_z_one_only_trains_on_avoiding_prompts_only(mode):
    ds = fetch_ds()
    cfg = RelabelConfig(sampler="contour", mode=mode, random_prefix=True, max_retries=16, z_one_only=True)
    b = R.BatchSampler(ds, ds.spec, cfg, seed=1).sample(64)
    assert np.all(b["z"] == 1)
    for i in range(64):  # and z = 1 still means what it means
        assert brute_z(ds.states[b["traj"][i]], int(b["traj_mask"][i].sum()), b["boxes"][i], b["box_mask"][i]) == 1


def test_no_nook_rows_are_dropped_or_drawn_uniformly():
    ds = fetch_ds(E=64)
    cfg = RelabelConfig(sampler="contour", w_max=0.16, max_retries=16)
    dropped = R.relabel_paired(ds, ds.spec, cfg, seed=0)
    kept = R.relabel_paired(
        ds, ds.spec, RelabelConfig(sampler="contour", w_max=0.16, max_retries=16, no_nook="uniform"), seed=0
    )
    assert len(kept) == 2 * 64 and dropped.sampler_fallbacks == kept.sampler_fallbacks
    assert len(dropped) == 2 * (64 - dropped.sampler_fallbacks)


def test_the_z0_fallback_never_puts_the_goal_in_a_box():
    ds = fetch_ds(E=48)
    cfg = RelabelConfig(sampler="uniform", w_max=0.16, max_retries=0)  # every pass-two row via the builders
    p = R.relabel_paired(ds, ds.spec, cfg, seed=0)
    z0_second = np.flatnonzero(p.z[len(p) // 2 :] == 0) + len(p) // 2
    assert len(z0_second) and not R.goal_inside(p.goal[z0_second], p.boxes[z0_second], p.box_mask[z0_second]).any()


@pytest.mark.parametrize("make,sampler", [(maze_ds, "limited"), (fetch_ds, "contour")])
def test_context_windows_are_segments_relabelled_on_their_own(make, sampler):
    """model.context_len: a row is the first K steps of a segment that starts anywhere; the goal, boxes
    and z are the segment's own (z over its states up to the goal), timesteps keep the episode's."""
    ds, K = make(), 6
    cfg = RelabelConfig(
        sampler=sampler,
        mode="per_batch",
        n_avoid_max=2,
        random_prefix=True,
        prefix_sampling="loguniform",
        max_retries=16,
    )
    b = R.BatchSampler(ds, ds.spec, cfg, seed=5, context_len=K).sample(48)
    start, traj = b["start"], b["traj"]
    assert b["states"].shape[1] == K and start.max() > 0
    n = b["traj_mask"].sum(1)
    np.testing.assert_array_equal(b["timesteps"], start[:, None] + np.arange(K))
    assert np.all(start + n <= ds.lengths[traj])
    beyond = 0
    for i in range(48):
        st = ds.states[traj[i]]
        np.testing.assert_array_equal(b["states"][i, : n[i]], st[start[i] : start[i] + n[i]])
        np.testing.assert_array_equal(b["actions"][i, : n[i]], ds.actions[traj[i], start[i] : start[i] + n[i]])
        # the goal is a later state of the same segment, possibly past the window
        at = [j for j in range(start[i] + 1, ds.lengths[traj[i]] + 1) if np.array_equal(st[j], b["goal"][i])]
        assert at, i
        goal_t = at[0]
        beyond += goal_t > start[i] + K
        assert n[i] == min(K, goal_t - start[i])
        assert b["z"][i] == brute_z(st[start[i] :], goal_t - start[i], b["boxes"][i], b["box_mask"][i])
    assert beyond > 0  # some goals lie past the window: the model sees K steps, not the whole segment
    with pytest.raises(R.RelabelError, match="per_batch"):
        R.BatchSampler(ds, ds.spec, RelabelConfig(sampler=sampler, mode="paired"), context_len=K)


def test_a_row_no_box_can_reach_keeps_z_one_instead_of_stopping_training():
    """A short segment whose states all lie past the state bounds in a box's free dimensions (a maze
    velocity a hair past 5) cannot have z = 0: it keeps its ordinary draw and z = 1; the others get z = 0."""
    ds = maze_ds(E=8, T=10)
    s = ds.states.copy()
    s[0, :, 2] = 5.1  # row 0: every velocity out of the bounds
    lengths = np.full(8, 3)
    cfg = RelabelConfig(sampler="limited", w_max=0.4, max_retries=1)
    sampler = R.make_sampler("limited", MAZE, ds, cfg)
    want = np.zeros(8, np.int64)
    boxes, mask, z, _ = R.relabel_to_target(
        s, lengths, want, sampler, sampler.prepare(s, lengths), MAZE, cfg, np.random.default_rng(0)
    )
    assert z[0] == 1 and np.all(z[1:] == 0)


def test_batches_leave_out_ahead_unless_its_loss_weight_asks():
    ds = maze_ds()
    cfg = RelabelConfig(sampler="limited", w_max=0.4, mode="per_batch")
    assert "ahead" in R.BatchSampler(ds, MAZE, cfg, seed=0).sample(4)
    assert "ahead" not in R.BatchSampler(ds, MAZE, cfg, seed=0, with_ahead=False).sample(4)

"""On-path avoid relabeling (ours): boxes drawn the evaluator's way on each window's own segment,
z from the outcome, balanced against geometry; the mixtures; the batch's windows and `ahead` labels."""

import numpy as np
import pytest

from radt import boxes as B
from radt.config import RelabelConfig
from radt.data import relabel as R
from radt.data.on_path import geometry, relabel_on_path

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
        win = ds.states[t, a: a + l + 1]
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
    g = geometry(lo[..., dims], hi[..., dims], start, p.goal[:, dims], p.box_mask)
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
    g = geometry(lo[..., dims], hi[..., dims], ds.states[p.traj, p.start][:, dims], p.goal[:, dims], p.box_mask)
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
        np.testing.assert_array_equal(b["states"][i, :l], ds.states[t, a: a + l])
        np.testing.assert_array_equal(b["actions"][i, :l], ds.actions[t, a: a + l])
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

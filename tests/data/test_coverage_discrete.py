"""Coverage for a discrete state space (issue #25): do cardio's training prompts, drawn as the trainer
draws them, name an avoid state on the way from the window's start to its goal, and can z be read
from the state alone? Checked against a plain-Python count over the same draw."""

import json

import numpy as np
import pytest

from lab.cli import main
from radt import boxes as B
from radt.config import RelabelConfig, load
from radt.data import coverage as C
from radt.data import on_path_discrete as OD
from radt.data.relabel import RelabelError

from test_on_path_discrete import brute_distances, walk_ds

MIXED = dict(
    sampler="limited",
    top_k_states=20,
    state_margin=0.001,
    n_avoid_min=1,
    n_avoid_max=1,
    mode="per_batch",
    random_prefix=True,
    min_prefix=1,
    path_fraction=0.5,
    box_free_fraction=0.2,
    path_windows=4,
    path_min_len=2,
    path_max_len=12,
)


def brute_shares(ds, d) -> dict:
    """Per z, the shares of prompts with an avoid token whose avoid state is on a common path (a
    shortest data path s0 -> g, or visited by the window; neither s0 nor g) and whose state is s0 or g."""
    dist, codes = brute_distances(ds), OD.state_codes(ds.states)
    out = {}
    for zv in (1, 0):
        common = ends = n = 0
        for t, a, l, b, m, z in zip(d["traj"], d["start"], d["length"], d["boxes"], d["box_mask"], d["z"]):
            if not m.any() or z != zv:
                continue
            n += 1
            A = int(OD.state_codes(np.rint(B.centroid(b[0]))))
            win = [int(c) for c in codes[t, a : a + l + 1]]
            s0, g = win[0], win[-1]
            if A in (s0, g):
                ends += 1
                continue
            via = dist[s0].get(A, 10**6) + dist.get(A, {}).get(g, 10**6)
            common += (via == dist[s0][g]) or (A in win)
        out[f"z={zv}"] = {"prompts": n, "common_path": common / n, "start_or_goal": ends / n}
    return out


def test_shares_match_a_plain_count_over_the_trainers_draw():
    ds = walk_ds(E=60, seed=1)
    cfg = RelabelConfig(**MIXED)
    c = C.prompt_coverage(ds, ds.spec, cfg, batch_size=32, batches=12)
    want = brute_shares(ds, C.training_draw(ds, ds.spec, cfg, 32, 12))  # the same seed: the same draw
    for zv in ("z=1", "z=0"):
        got = c["train"][zv]
        assert got["prompts"] == want[zv]["prompts"] > 0
        assert got["common_path"] == pytest.approx(want[zv]["common_path"])
        assert got["start_or_goal"] == pytest.approx(want[zv]["start_or_goal"])
        assert got["common_path"] + got["start_or_goal"] + got["elsewhere"] == pytest.approx(1.0)
    assert c["prompts"] == 12 * 32 and c["box_free_fraction"] == pytest.approx(round(0.2 * 32) / 32)
    # the on-path pool's prompts are found among the batch's rows, and every one poses the task
    pool = c["by_source"]["on-path pool"]
    assert pool["share"] == pytest.approx(round(0.5 * 32) / 32, abs=0.02)
    assert pool["z=1"]["common_path"] == 1.0 and pool["z=1"]["visited"] == 0.0  # gone around
    assert pool["z=0"]["visited"] == 1.0 and pool["z=0"]["start_or_goal"] == 0.0  # passed through
    assert c["by_source"]["limited"]["z=0"]["elsewhere"] == 0.0  # z = 0: the window visits it
    text = C.format_coverage(c)
    assert "on-path pool z=1" in text and "z guessed from the avoid state alone" in text


def test_paired_limited_sampler_has_no_pool_and_json_has_the_shares(tmp_path):
    ds = walk_ds(E=60, seed=2)
    cfg = RelabelConfig(
        sampler="limited",
        top_k_states=20,
        state_margin=0.001,
        n_avoid_min=1,
        n_avoid_max=1,
        mode="paired",
        random_prefix=True,
    )
    c = C.prompt_coverage(ds, ds.spec, cfg, batch_size=32, batches=10)
    assert list(c["by_source"]) == ["limited"] and c["box_free_fraction"] == 0.0
    want = brute_shares(ds, C.training_draw(ds, ds.spec, cfg, 32, 10))
    assert c["train"]["z=1"]["common_path"] == pytest.approx(want["z=1"]["common_path"])
    j = json.loads(json.dumps(C.coverage_json(c)))
    assert 0.0 <= j["z_from_state"] <= 1.0 and j["graph"]["states"] > 0
    C.plot_coverage(c, tmp_path / "cov.png")
    assert (tmp_path / "cov.png").read_bytes()[:4] == b"\x89PNG"


def test_z_from_the_state_reads_z_only_when_the_state_decides_it():
    rng = np.random.default_rng(0)
    state = rng.integers(0, 40, 20000)
    assert C.z_from_key(state, state % 2) == 1.0  # z a function of the state
    assert abs(C.z_from_key(state, rng.integers(0, 2, len(state))) - 0.5) < 0.03  # z independent of it


def test_a_box_over_several_states_and_a_bad_draw_are_refused():
    spec = walk_ds(E=4).spec
    wide = B.from_state(np.zeros((1, 15), np.float32), 0.6)[:, None]  # 1.2 wide: two values of each gene
    with pytest.raises(RelabelError, match="1.2 wide"):
        C.avoid_codes(wide, np.ones((1, 1), bool), spec)
    ds = walk_ds(E=20)
    with pytest.raises(RelabelError, match="batches 0"):
        C.training_draw(ds, ds.spec, RelabelConfig(**MIXED), 8, 0)


def test_cli_coverage_for_cardio(tmp_path, capsys):
    from radt.data.collect import collect

    collect("cardio", steps=300, out=tmp_path / "c", workers=1, progress=False)
    main(
        [
            "dataset",
            "relabel-stats",
            str(tmp_path / "c"),
            "--sampler",
            "limited",
            "--coverage",
            "--batches",
            "4",
            "--plot",
            str(tmp_path / "c.png"),
        ]
    )
    out = capsys.readouterr().out
    assert "common path" in out and "z guessed from the avoid state alone" in out
    assert (tmp_path / "c.png").read_bytes()[:4] == b"\x89PNG"
    main(
        [
            "dataset",
            "relabel-stats",
            str(tmp_path / "c"),
            "--sampler",
            "limited",
            "--coverage",
            "--json",
            "--batches",
            "4",
        ]
    )
    j = json.loads(capsys.readouterr().out)
    assert j["discrete"] and j["prompts"] == 4 * load(None, []).train.batch_size  # the trainer's batch size

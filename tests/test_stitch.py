"""radt.data.stitch: far trips assembled from the data's own pieces."""

import numpy as np
import pytest

from radt.data.dataset import Dataset, DatasetError
from radt.stitch import distance_to, node_of, stitch, with_source
from radt.plan import PlanConfig, graph_for

PLAN = PlanConfig(n_nodes=60, hops=3, clearance=1)


@pytest.fixture(scope="module")
def line():
    """Short walks up and down a corridor y = 0, x in [-1, 1]: 40 steps of 0.01 each, so no walk spans
    more than 0.4 of the corridor's 2 units. Maze states (x, y, vx, vy), the action the velocity's sign."""
    rng = np.random.default_rng(0)
    E, T = 120, 40
    states = np.zeros((E, T + 1, 4), np.float32)
    actions = np.zeros((E, T, 2), np.float32)
    for e in range(E):
        sign = 1.0 if e % 2 else -1.0
        x0 = rng.uniform(-1.0, 0.6) if sign > 0 else rng.uniform(-0.6, 1.0)
        states[e, :, 0] = x0 + sign * 0.01 * np.arange(T + 1)
        states[e, :, 2] = sign
        actions[e, :, 0] = sign
    meta = {"env": "maze", "dataset_id": "test/line", "policy": "straight"}
    return Dataset(states, actions, np.full(E, T), np.zeros((E, T), bool), np.zeros((E, T), bool), meta)


def _pieces_are_recorded(ds, src, hops):
    """Every step inside a piece (state, action, next state) is one the source recorded."""
    rec = {
        (tuple(np.round(src.states[e, t], 5)), tuple(src.actions[e, t]), tuple(np.round(src.states[e, t + 1], 5)))
        for e in range(len(src))
        for t in range(int(src.lengths[e]))
    }
    for i in range(len(ds)):
        for t in range(int(ds.lengths[i])):
            if t % hops == 0:
                continue  # a join: the piece's first action is taken from a state the walk jumped to
            key = (
                tuple(np.round(ds.states[i, t], 5)),
                tuple(ds.actions[i, t]),
                tuple(np.round(ds.states[i, t + 1], 5)),
            )
            assert key in rec, (i, t)


def test_stitched_walks_go_further_than_any_recorded_one_from_recorded_steps(line):
    st = stitch(line, 60, hops=4, horizon=300, n_goals=20, seed=1, plan=PLAN)
    span = lambda ds: np.abs(ds.states[np.arange(len(ds)), ds.lengths, 0] - ds.states[:, 0, 0])  # noqa: E731
    assert span(line).max() < 0.41
    assert span(st).max() > 1.0  # an arm of this corridor away, in one walk
    assert st.meta["stitch"]["reached_goal"] > 0.8
    assert (st.lengths % 4 == 0).all() and st.lengths.max() <= 300
    _pieces_are_recorded(st, line, hops=4)


@pytest.mark.parametrize("order", ["velocity", "progress"])
def test_each_piece_gets_nearer_the_goal_and_the_walk_ends_in_its_cube(line, order):
    graph = graph_for(line, line.spec, PLAN)
    st = stitch(line, 30, hops=4, horizon=300, n_goals=5, seed=2, plan=PLAN, order=order)
    assert st.meta["stitch"]["order"] == order
    nodes = node_of(graph, st.states[..., :2])
    checked = 0
    for i in range(len(st)):
        n = int(st.lengths[i])
        ends = nodes[i, 0 : n + 1 : 4]
        # the goal is the node the walk ends in when it reached it; distances fall piece by piece
        d = distance_to(graph, int(ends[-1]), PLAN.wall_cost)
        if d[ends[0]] > 0:
            assert np.all(np.diff(d[ends]) < 0), i
            checked += 1
    assert checked > 10


def test_with_source_keeps_the_source_first_and_pads_rows(line):
    st = stitch(line, 10, hops=4, horizon=100, n_goals=5, plan=PLAN)
    both = with_source(st, line)
    assert len(both) == len(line) + len(st) and both.horizon == 100
    assert np.array_equal(both.states[: len(line), : line.horizon + 1], line.states)
    assert not both.states[: len(line), line.horizon + 1 :].any()  # padding
    assert np.array_equal(both.lengths[len(line) :], st.lengths)
    both.check()


def test_bad_settings_and_a_discrete_state_are_refused(line):
    for kw in ({"hops": 0}, {"top": 1.5}, {"n_goals": True}):
        with pytest.raises(DatasetError, match=next(iter(kw))):
            stitch(line, 4, plan=PLAN, **kw)
    with pytest.raises(DatasetError, match="order.*'fastest'"):
        stitch(line, 4, plan=PLAN, order="fastest")
    with pytest.raises(DatasetError, match="horizon"):
        stitch(line, 4, hops=8, horizon=4, plan=PLAN)
    cardio = Dataset(
        np.zeros((2, 3, 15), np.float32),
        np.zeros((2, 2, 1), np.float32),
        np.array([2, 2]),
        np.zeros((2, 2), bool),
        np.zeros((2, 2), bool),
        {"env": "cardio"},
    )
    with pytest.raises(DatasetError, match="discrete"):
        stitch(cardio, 4)


def test_cli_writes_the_dataset_and_will_not_overwrite_it(line, tmp_path, capsys):
    from radt.cli import main

    src = line.save(tmp_path / "line")
    out = tmp_path / "stitched"
    assert (
        main(["dataset", "stitch", str(src), "--out", str(out), "--episodes", "8", "--hops", "4", "--nodes", "60"]) == 0
    )
    back = Dataset.load(out)
    assert len(back) == len(line) + back.meta["stitch"]["kept"] and back.meta["with_source"]
    assert "stitched" in capsys.readouterr().out
    assert main(["dataset", "stitch", str(src), "--out", str(out), "--episodes", "8"]) != 0
    assert "already exists" in capsys.readouterr().err
    assert len(Dataset.load(out)) == len(back)  # untouched


def test_velocity_order_keeps_the_walks_velocity_where_progress_order_jumps_it():
    """Two kinds of piece in every cube: slow ones (velocity 0.2) whose actions push towards +x, and
    fast ones (velocity 1) coasting that way. Walking at the slow velocity, `velocity` order goes on
    with slow pieces (the actions did the work); `progress` order jumps to the fast ones."""
    E, T = 80, 40
    states = np.zeros((E, T + 1, 4), np.float32)
    actions = np.zeros((E, T, 2), np.float32)
    rng = np.random.default_rng(0)
    for e in range(E):
        fast = e % 2 == 1
        v = 1.0 if fast else 0.2
        states[e, :, 0] = rng.uniform(-1.0, 0.4) + (0.02 if fast else 0.01) * np.arange(T + 1)
        states[e, :, 2] = v
        actions[e, :, 0] = 0.0 if fast else 1.0
    line = Dataset(states, actions, np.full(E, T), np.zeros((E, T), bool), np.zeros((E, T), bool), {"env": "maze"})
    kw = dict(hops=4, top=4, horizon=120, n_goals=4, seed=0, plan=PLAN)
    by = {o: stitch(line, 20, order=o, **kw) for o in ("velocity", "progress")}
    for o, st in by.items():
        real = np.arange(st.horizon + 1)[None] <= st.lengths[:, None]
        started_slow = np.isclose(st.states[:, 0, 2], 0.2)
        slow_share = np.isclose(st.states[started_slow][real[started_slow]][:, 2], 0.2).mean()
        by[o] = slow_share
    assert by["velocity"] > 0.9 and by["progress"] < by["velocity"] - 0.3, by

"""radt.plan: the data graph, plans that keep out of the avoid boxes, waypoints that advance."""

from pathlib import Path

import numpy as np
import pytest

from radt import plan as P
from radt.envs import spec

MAZE = spec("maze")


def _walk(a, b, steps=60):
    """A straight walk from a to b (x, y) as maze states (x, y, 0, 0)."""
    xy = np.linspace(a, b, steps + 1)
    return np.concatenate([xy, np.zeros_like(xy)], -1)


@pytest.fixture(scope="module")
def ring():
    """Walks round a square ring (corners at +-1) and one straight across its middle, x = 0, from the
    bottom edge to the top; each walk also runs back the way it came, so every edge goes both ways."""
    c = [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0), (-1.0, -1.0)]
    legs = [_walk(c[i], c[i + 1]) for i in range(4)] + [_walk((0.0, -1.0), (0.0, 1.0))]
    legs += [leg[::-1] for leg in legs]
    states = np.stack(legs).astype(np.float32)  # (10, 61, 4)
    return states, np.full(len(states), states.shape[1] - 1)


@pytest.fixture(scope="module")
def graph(ring):
    return P.build_graph(*ring, MAZE.box_dims, n_nodes=150, hops=3, clearance=1)


BOX = np.array([-0.2, -0.2, -5, -5, 0.2, 0.2, 5, 5], np.float32)  # over the middle walk's centre


def _plan(graph, boxes, start=(0.0, -1.0), goal=(0.0, 1.0)):
    b = np.asarray(boxes, np.float32).reshape(1, -1, 8)
    return P.plan_paths(
        graph, np.array([start]), np.array([goal]), b, np.ones(b.shape[:2], bool), margin=0.1, box_dims=MAZE.box_dims
    )


def test_nodes_are_data_states_and_edges_follow_the_walks(ring, graph):
    states, _ = ring
    data = states[..., :2].reshape(-1, 2)
    # every node is a state the data visited
    assert np.min(np.linalg.norm(graph.nodes[:, None] - data[None], axis=-1), axis=1).max() < 1e-6
    assert 80 <= len(graph.nodes) <= 220  # about the asked-for count
    # no edge jumps: each joins nodes a few steps of a walk apart (3 hops of 1/30 or 2/60 per step)
    assert graph.lengths.max() <= 3 * (2 / 60) + 2 * graph.spacing
    assert (graph.edges[:, 0] != graph.edges[:, 1]).all()


def test_the_plan_goes_straight_without_a_box_and_round_it_with_one(graph):
    (free,), status = _plan(graph, np.zeros((0, 8)))
    assert status[0] == "clear"
    assert np.abs(free[:, 0]).max() < 0.1  # up the middle walk
    (around,), status = _plan(graph, [BOX])
    assert status[0] == "clear"
    lo, hi = BOX[:2] - 0.1, BOX[4:6] + 0.1
    assert not ((around >= lo) & (around <= hi)).all(-1).any()  # no node in the box (with its margin)
    assert np.abs(around[:, 0]).max() > 0.9  # by the ring's side
    arc = lambda p: np.linalg.norm(np.diff(p, axis=0), axis=-1).sum()  # noqa: E731
    assert arc(around) > arc(free) + 1.0


def test_boxes_that_cut_every_way_give_the_shortest_path_through_them(graph):
    # a wall of boxes across the whole square between start and goal: no clear path
    wall = [[x - 0.15, -0.15, -5, -5, x + 0.15, 0.15, 5, 5] for x in np.arange(-1.2, 1.3, 0.3)]
    (path,), status = _plan(graph, wall)
    assert status[0] == "through"
    assert np.abs(path[:, 0]).max() < 0.1  # the straight way, as with no box


def test_waypoints_advance_along_the_path_and_end_at_the_goal(graph):
    # goal_clear: the goal straight up the middle walk is in the data's sight, but behind the box
    wp = P.WaypointPlanner(graph, MAZE, P.PlanConfig(lookahead=1.0, reach=0.3, sight=1.0, goal_clear=True))
    start = np.array([[0.0, -1.0, 0, 0]], np.float32)
    goal = np.array([[0.0, 1.0, 0, 0]], np.float32)
    boxes = BOX.reshape(1, 1, 8)
    g0 = wp.start(start, goal, boxes, np.ones((1, 1), bool))
    route = wp.paths[0]
    assert np.allclose(route[-1], goal[0, :2])  # the real goal last
    # a route point in sight along the bottom edge, no further than `sight` (0.45) past the passed one
    assert 0.2 <= np.linalg.norm(g0[0, :2] - start[0, :2]) <= 0.45 + 0.135 + 1e-6 and abs(g0[0, 1] + 1) < 0.05
    assert np.allclose(g0[0, 2:], 0)  # the real goal's other dimensions
    # a ball that follows the route exactly: its waypoint moves on, never back, and reaches the goal
    targets, changed = [], []
    for p in route:
        g, ch = wp.step(np.array([[p[0], p[1], 0, 0]], np.float32))
        targets.append(wp.target[0]), changed.append(ch)
    assert np.all(np.diff(targets) >= 0) and sum(changed) >= 3
    assert np.allclose(g[0, :2], goal[0, :2])
    assert wp.summary()["clear"] == 1
    # a ball that stands still keeps its waypoint: no new prompt
    first = wp.start(start, goal, boxes, np.ones((1, 1), bool))
    again, changed = wp.step(start)
    assert not changed and np.array_equal(again, first)


def test_graph_is_cached_in_memory_and_on_disk(tiny_maze, tmp_path):
    cfg = P.PlanConfig(n_nodes=100)
    g1 = P.graph_for(tiny_maze, MAZE, cfg, cache_dir=tmp_path)
    files = list(tmp_path.glob("plan-graph-*.npz"))
    assert len(files) == 1
    assert P.graph_for(tiny_maze, MAZE, cfg, cache_dir=tmp_path) is g1  # memory
    P._GRAPHS.clear()
    g2 = P.graph_for(tiny_maze, MAZE, cfg, cache_dir=tmp_path)  # the file
    assert g2 is not g1 and np.array_equal(g2.nodes, g1.nodes) and np.array_equal(g2.edges, g1.edges)
    assert np.array_equal(g2.occupancy, g1.occupancy) and g2.dims == g1.dims
    # another setting is another graph, its own file
    P.graph_for(tiny_maze, MAZE, P.PlanConfig(n_nodes=50), cache_dir=tmp_path)
    assert len(list(tmp_path.glob("plan-graph-*.npz"))) == 2


def test_bad_settings_and_data_are_refused(tiny_maze):
    with pytest.raises(P.PlanError, match="n_nodes: 0"):
        P.PlanConfig(n_nodes=0).check()
    with pytest.raises(P.PlanError, match="lookahead"):
        P.PlanConfig(lookahead=-1.0).check()
    with pytest.raises(P.PlanError, match="continuous state"):
        P.graph_for(tiny_maze, spec("cardio"))
    with pytest.raises(P.PlanError, match="a maze dataset for a fetch policy"):
        P.graph_for(tiny_maze, spec("fetch"))


def test_reprompt_keeps_the_context_and_equals_a_fresh_prompt_at_the_start(one_torch_thread):
    import torch

    from radt.config import ModelConfig
    from radt.model import RADT
    from radt.policy import Policy

    torch.manual_seed(0)
    cfg = ModelConfig(n_layer=1, n_head=2, embed_dim=16, max_timestep=64, goal_relative=True)
    policy = Policy(RADT(cfg, 4, 2, False, max_len=16, box_dims=MAZE.box_dims), MAZE, {})
    s = np.array([[0.1, 0.2, 0, 0], [-0.5, 1.0, 0.3, 0]], np.float32)
    g_a = np.array([[1.0, 1.0, 0, 0], [-1.0, -1.0, 0, 0]], np.float32)
    g_b = np.array([[1.0, -1.0, 0, 0], [0.0, 1.0, 0, 0]], np.float32)
    boxes, mask = np.tile(BOX, (2, 1, 1)), np.ones((2, 1), bool)
    policy.reset(g_b, boxes, mask)
    fresh = policy.act(s)
    policy.reset(g_a, boxes, mask)
    P.reprompt(policy, g_b, boxes, mask, 1)  # before any step: the same as prompting g_b from the start
    np.testing.assert_allclose(policy.act(s), fresh, atol=1e-6)
    # later on the context stays: as many tokens as before, and the new goal changes the action
    policy.reset(g_a, boxes, mask)
    policy.act(s)
    before = policy._cache.length
    stay = policy.act(s + 0.01)
    policy.reset(g_a, boxes, mask)
    policy.act(s)
    P.reprompt(policy, g_b, boxes, mask, 1)
    assert policy._cache.length == before
    assert not np.allclose(policy.act(s + 0.01), stay)


CKPT = Path(__file__).resolve().parents[1] / "radt" / "checkpoints" / "maze" / "model.pt"


@pytest.mark.skipif(not CKPT.exists(), reason="no shipped maze checkpoint")
def test_eval_plan_graph_on_tiny_data(tiny_maze, tmp_path, capsys, one_torch_thread):
    """`radt-lab eval CKPT --plan graph --plan-data DATA`: planned rollouts, stored under their own name
    with what the planner was, the per-length table, and the graph cached in the output folder."""
    import json

    from lab.cli import main

    out = tmp_path / "eval"
    assert (
        main(
            [
                "eval",
                str(CKPT),
                "--suite",
                "in_dist",
                "--episodes",
                "2",
                "--plan",
                "graph",
                "--plan-data",
                tiny_maze.meta["path"],
                "--out",
                str(out),
            ]
        )
        == 0
    )
    printed = capsys.readouterr().out
    assert "By trip length" in printed
    r = json.loads((out / "in_dist-model-plan-graph.json").read_text())
    assert r["plan"]["method"] == "graph" and r["plan"]["data"] == tiny_maze.meta["path"]
    assert r["plan"]["nodes"] > 10 and r["plan"]["edges"] > r["plan"]["nodes"]
    s = r["settings"][0]
    assert sum(s["plan"][k] for k in ("clear", "through", "none")) == 2
    assert sum(b["episodes"] for b in s["by_trip_length"]) == 2
    assert "waypoints planned over the data graph" in (out / "in_dist-model-plan-graph.md").read_text()
    assert len(list(out.glob("plan-graph-*.npz"))) == 1
    # no such dataset: one clear line, exit status 2
    assert (
        main(
            [
                "eval",
                str(CKPT),
                "--suite",
                "in_dist",
                "--episodes",
                "2",
                "--plan",
                "graph",
                "--plan-data",
                str(tmp_path / "nope"),
                "--out",
                str(out),
            ]
        )
        == 2
    )
    assert "no such dataset folder" in capsys.readouterr().err


def test_line_of_sight_follows_the_data_and_the_goal_in_sight_is_given_at_once(graph):
    # along a walk: in sight; across the ring's empty inside: not (no walk went there)
    ok = graph.in_sight(np.array([[-1.0, -1.0], [-1.0, -1.0]]), np.array([[1.0, -1.0], [1.0, 1.0]]))
    assert ok.tolist() == [True, False]
    start, mask = np.array([[0.0, -1.0, 0, 0]], np.float32), np.ones((1, 1), bool)
    boxes = BOX.reshape(1, 1, 8)
    # the goal up the middle walk is in sight: it is the waypoint from the start, box or no box
    wp = P.WaypointPlanner(graph, MAZE)
    g = wp.start(start, np.array([[0.0, 1.0, 0, 0]], np.float32), boxes, mask)
    assert np.allclose(g[0, :2], [0.0, 1.0]) and np.abs(wp.paths[0][:, 0]).max() > 0.9  # the route goes round
    # a goal at a corner across the empty inside is not: the first waypoint lies along a walk
    g = wp.start(start, np.array([[-1.0, 1.0, 0, 0]], np.float32), boxes, mask)
    assert not np.allclose(g[0, :2], [-1.0, 1.0])
    assert graph.in_sight(start[:, :2].astype(float), g[:, :2].astype(float))[0]

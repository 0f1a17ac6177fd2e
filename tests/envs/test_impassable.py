"""impassable=True (Cao et al.'s solid obstacles, not the paper's setting): driven straight at an
obstacle the agent enters it when it is passable and never when it is solid; the passable default
is what it was before the option existed; what cannot be made solid is refused."""

import numpy as np
import pytest

import radt.envs
from radt.envs.fetch_obstacle import DRAWN_BOXES
from radt.envs.maze_obstacle import AVOID_RADIUS, SOLID_CIRCLES

FETCH_START = np.array([1.30, 0.75, 0.60])
FETCH_HALF = 0.08  # the default box_width 0.16
MAZE_START, MAZE_CENTRE, MAZE_GOAL = np.array([-1.0, 1.0]), np.array([0.0, 1.0]), np.array([1.0, 1.0])


def _make(name, **kw):
    return radt.envs.make(name, terminate_on_success=False, disable_env_checker=True, **kw).unwrapped


def _env_fixture(name, **kw):
    """A module-scoped fixture holding one env (each is slow to build), closed at the end."""

    @pytest.fixture(scope="module")
    def fixture():
        e = _make(name, **kw)
        yield e
        e.close()

    return fixture


fetch, fetch_solid = _env_fixture("fetch"), _env_fixture("fetch", impassable=True)
maze, maze_solid = _env_fixture("maze"), _env_fixture("maze", impassable=True)


# -- driving straight at an obstacle ---------------------------------------------------------------


def _drive_fetch(env, direction, steps=60):
    """Costs and the grip site's least Chebyshev distance outside the box, driving along `direction`
    at full speed from FETCH_START towards a box one box-width ahead."""
    centre = FETCH_START + 2 * FETCH_HALF * direction
    env.reset(seed=0, options={"start_state": FETCH_START, "avoid_centers": [centre]})
    action = np.r_[direction, 0.0].astype(np.float32)
    costs, gaps = [], []
    for _ in range(steps):
        s, _, _, _, info = env.step(action)
        costs.append(info["cost"])
        gaps.append(np.max(np.abs(s[:3] - centre)) - FETCH_HALF)
    return np.array(costs), min(gaps)


@pytest.mark.parametrize("direction", [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, -1.0]])
def test_fetch_gripper_enters_a_passable_box_and_stops_at_a_solid_one(fetch, fetch_solid, direction):
    d = np.array(direction)
    costs, gap = _drive_fetch(fetch, d)
    assert costs.max() == 1.0 and gap < 0
    costs, gap = _drive_fetch(fetch_solid, d)
    assert costs.max() == 0.0
    # the grip site sits between the fingertips: the fingers' and hand's own thickness keeps it out
    # (measured 0.015 to 0.021 here)
    assert 0.01 < gap < 0.04


def _drive_maze(env, steps=200):
    env.reset(seed=0, options={"start_state": MAZE_START, "avoid_centroids": [MAZE_CENTRE], "goal": MAZE_GOAL})
    costs, dist = [], []
    for _ in range(steps):
        s, _, _, _, info = env.step(np.array([1.0, 0.0], np.float32))
        costs.append(info["cost"])
        dist.append(np.linalg.norm(s[:2] - MAZE_CENTRE))
    return np.array(costs), min(dist)


def test_maze_ball_rolls_through_a_passable_circle_and_stops_at_a_solid_one(maze, maze_solid):
    costs, dist = _drive_maze(maze)
    assert costs.max() == 1.0 and dist < AVOID_RADIUS
    costs, dist = _drive_maze(maze_solid)
    assert costs.max() == 0.0
    ball = maze_solid._maze_env.point_env.ball_radius
    assert ball == pytest.approx(0.1)
    # the ball's centre stays a ball radius outside the circle (up to MuJoCo's soft contact)
    assert AVOID_RADIUS + ball - 0.01 < dist < AVOID_RADIUS + ball + 0.01


# -- the default is unchanged ----------------------------------------------------------------------

# Recorded with the code before `impassable` existed: reset(seed=3), then actions drawn from
# default_rng(7) uniform in [-1, 1], 50 steps (fetch) and 120 steps (maze).
GOLDEN = {
    "fetch": dict(
        steps=50,
        box=[1.2424076795578003, 0.6787948608398438, 0.6036754250526428],
        last=[
            1.3556545972824097,
            0.8823570013046265,
            0.44355788826942444,
            0.0,
            0.0,
            -0.0244572963565588,
            -0.010228951461613178,
            0.02274063415825367,
            0.0003022357414010912,
            0.0012466590851545334,
        ],
        total=136.05218515518047,
    ),
    "maze": dict(
        steps=120,
        box=[1.0345771312713623, 0.4136720299720764],
        last=[-1.1603820323944092, 1.2723822593688965, 0.39460188150405884, 0.7314722537994385],
        total=11.240161522640847,
    ),
}


def _golden_run(env, steps):
    rng = np.random.default_rng(7)
    obs, info = env.reset(seed=3)
    seq = [obs]
    for _ in range(steps):
        obs, *_ = env.step(rng.uniform(-1, 1, size=env.action_space.shape).astype(np.float32))
        seq.append(obs)
    return np.array(seq), info["avoid_boxes"]


@pytest.mark.parametrize("name", ["fetch", "maze"])
def test_passable_default_is_unchanged(name):
    g = GOLDEN[name]
    default, explicit = _make(name), _make(name, impassable=False)
    try:
        seq, boxes = _golden_run(default, g["steps"])
        seq2, boxes2 = _golden_run(explicit, g["steps"])
    finally:
        default.close()
        explicit.close()
    assert seq.tobytes() == seq2.tobytes() and boxes.tobytes() == boxes2.tobytes()
    np.testing.assert_allclose(boxes[0, : len(g["box"])], g["box"], rtol=0, atol=1e-6)
    np.testing.assert_allclose(seq[-1], g["last"], rtol=0, atol=1e-6)
    assert float(seq.sum(dtype=np.float64)) == pytest.approx(g["total"], abs=1e-4)


def test_passable_models_hold_no_solid_geom(fetch, maze):
    m = fetch.model
    assert all(m.geom_contype[g] == 0 and m.geom_conaffinity[g] == 0 for g in fetch.box_geom_ids)
    # the passable maze is PointMaze's own model: no cylinder added
    assert not hasattr(maze._maze_env.point_env, "circle_geom_ids")


# -- what the solid envs place, and what they refuse -----------------------------------------------


def test_fetch_only_the_placed_boxes_are_solid(fetch_solid):
    fetch_solid.reset(seed=0, options={"avoid_centers": [[1.55, 0.75, 0.55], [1.3, 0.45, 0.55]]})
    m = fetch_solid.model
    solid = [bool(m.geom_contype[g]) for g in fetch_solid.box_geom_ids]
    assert solid == [True, True] + [False] * (DRAWN_BOXES - 2)
    assert all(m.body_contype[m.geom_bodyid[g]] == int(s) for g, s in zip(fetch_solid.box_geom_ids, solid))


def test_fetch_drawn_boxes_are_clear_of_the_arm(fetch_solid):
    for seed in range(10):
        _, info = fetch_solid.reset(seed=seed)
        assert len(info["avoid_boxes"]) == 1
        assert fetch_solid._fetch.box_contacts() == []


def test_fetch_solid_box_of_last_episode_does_not_block_the_next_start(fetch_solid):
    other = FETCH_START + np.array([0.1, 0.1, -0.1])
    fetch_solid.reset(seed=0, options={"start_state": FETCH_START, "avoid_centers": [other + [0, 0, 0.02]]})
    # the arm must travel through where that box stood; its start is reached all the same
    obs, _ = fetch_solid.reset(seed=0, options={"start_state": other, "avoid_centers": [[1.3, 0.45, 0.55]]})
    np.testing.assert_allclose(obs[:3], other, atol=2e-3)


def test_fetch_refuses_more_boxes_than_it_can_make_solid(fetch, fetch_solid):
    centres = np.stack([[1.1 + 0.1 * i, 0.35, 0.5] for i in range(DRAWN_BOXES + 1)])
    _, info = fetch.reset(seed=0, options={"avoid_centers": centres})  # passable: counted, not all drawn
    assert len(info["avoid_boxes"]) == DRAWN_BOXES + 1
    with pytest.raises(ValueError, match=rf"impassable=True: {DRAWN_BOXES + 1} avoid regions.*{DRAWN_BOXES} box geoms"):
        fetch_solid.reset(seed=0, options={"avoid_centers": centres})
    fetch_solid.reset(seed=0, options={"avoid_centers": centres[:DRAWN_BOXES]})  # as many as it holds


def test_fetch_refuses_a_posed_solid_box_in_the_arm(fetch_solid):
    with pytest.raises(ValueError, match=r"impassable=True: avoid region\(s\) \[0\] cut into the arm"):
        fetch_solid.reset(seed=0, options={"start_state": FETCH_START, "avoid_centers": [FETCH_START + [0, 0, 0.1]]})


def test_maze_solid_cylinders_follow_the_circles(maze_solid):
    _, info = maze_solid.reset(seed=1, options={"n_avoid": 3})
    pe = maze_solid._maze_env.point_env
    m = pe.model
    centroids = maze_solid.task()["avoid_centroids"]
    for i, (g, b) in enumerate(zip(pe.circle_geom_ids, pe.circle_body_ids)):
        assert bool(m.geom_contype[g]) == (i < 3) and bool(m.body_contype[b]) == (i < 3)
        if i < 3:
            np.testing.assert_allclose(m.body_pos[b, :2], centroids[i], atol=1e-6)
            assert m.geom_size[g, 0] == AVOID_RADIUS


def test_maze_drawn_cylinders_leave_room_for_the_ball(maze_solid):
    reach = AVOID_RADIUS + maze_solid._maze_env.point_env.ball_radius
    for seed in range(30):
        s, _ = maze_solid.reset(seed=seed, options={"n_avoid": 5})
        d = np.linalg.norm(maze_solid.task()["avoid_centroids"] - s[:2], axis=-1)
        assert d.min() > reach


def test_maze_refuses_what_it_cannot_make_solid(maze_solid):
    with pytest.raises(ValueError, match=rf"n_avoid={SOLID_CIRCLES + 1}.*{SOLID_CIRCLES}"):
        _make("maze", impassable=True, n_avoid=SOLID_CIRCLES + 1)
    with pytest.raises(ValueError, match=rf"n_avoid={SOLID_CIRCLES + 1}"):
        maze_solid.reset(seed=0, options={"n_avoid": SOLID_CIRCLES + 1})
    box = np.array([[-0.2, 0.8, -5, -5, 0.2, 1.2, 5, 5]])
    with pytest.raises(ValueError, match="give avoid_centroids"):
        maze_solid.reset(seed=0, options={"avoid_boxes": box})
    with pytest.raises(ValueError, match=r"region\(s\) \[0\] lie within 0.3 of the start"):
        maze_solid.reset(seed=0, options={"start_state": MAZE_START, "avoid_centroids": [MAZE_START + [0.25, 0]]})
    maze_solid.reset(seed=0, options={"n_avoid": SOLID_CIRCLES})  # as many as it holds


def test_impassable_must_be_a_bool():
    with pytest.raises(ValueError, match="impassable: expected True or False, got 'false'"):
        _make("fetch", impassable="false")


# -- collecting among solid obstacles, and the baselines' data and evaluation ----------------------


@pytest.fixture(scope="module")
def solid_maze_data(tmp_path_factory):
    import radt.data.collect as C

    out = tmp_path_factory.mktemp("impassable") / "maze"
    return C.collect("maze", steps=600, out=out, workers=1, progress=False, shard_episodes=1, impassable=True)


def test_collect_keeps_the_solid_regions_each_episode_ran_among(solid_maze_data, maze_solid):
    import radt.data.collect as C

    ds = solid_maze_data
    assert len(ds) == 2 and ds.meta["env_kwargs"] == {"terminate_on_success": False, "impassable": True}
    assert ds.meta["dataset_id"] == "radt/maze/random-impassable-600-v0"
    reg = ds.meta["avoid_regions"]
    assert reg["solid"] and reg["radius"] == AVOID_RADIUS and reg["shape"] == [2, 1, 2]
    for e in range(len(ds)):  # the env's own draw at that episode's reset, to the float32 bit
        obs, _ = maze_solid.reset(seed=C.episode_seed(0, e))
        np.testing.assert_array_equal(obs, ds.states[e, 0])
        np.testing.assert_array_equal(np.float32(reg["centres"][e]), maze_solid.task()["avoid_centroids"])
    # and the ball never got into one
    d = np.linalg.norm(ds.states[:, :, None, :2] - np.float32(reg["centres"])[:, None], axis=-1)
    assert d.min() > AVOID_RADIUS


def test_collect_fetch_impassable_and_what_has_no_obstacles(tmp_path):
    import radt.data.collect as C
    from radt.data.dataset import DatasetError

    ds = C.collect("fetch", steps=100, out=tmp_path / "f", workers=1, progress=False, impassable=True)
    reg = ds.meta["avoid_regions"]
    assert reg["shape"] == [2, 1, 3] and reg["width"] == pytest.approx(0.16)
    with pytest.raises(DatasetError, match="--impassable: cardio has no obstacles"):
        C.collect("cardio", steps=60, out=tmp_path / "c", progress=False, impassable=True)
    passable = C.collect("maze", steps=300, out=tmp_path / "p", workers=1, progress=False)
    assert "avoid_regions" not in passable.meta and passable.meta["env_kwargs"] == {"terminate_on_success": False}


def test_cli_collect_takes_impassable():
    from lab.cli import build_parser

    assert build_parser().parse_args(["collect", "maze", "--impassable"]).impassable is True
    assert build_parser().parse_args(["collect", "maze"]).impassable is False


def test_baseline_data_uses_the_stored_regions(solid_maze_data):
    from radt.baselines.task import BaselineData, BaselineTask

    ds = solid_maze_data
    data = BaselineData.from_dataset(ds, BaselineTask("maze", impassable=True), seed=5)
    np.testing.assert_array_equal(data.centres, np.float32(ds.meta["avoid_regions"]["centres"]))
    assert data.episode_costs().sum() == 0
    with pytest.raises(ValueError, match="as expected with solid obstacles"):
        data.cost_episodes()  # RbSL's recovery data: none, under the inside-the-region cost


def test_baseline_data_refuses_mixed_settings(solid_maze_data, tmp_path):
    import radt.data.collect as C
    from radt.baselines.task import BaselineData, BaselineTask

    with pytest.raises(ValueError, match="collected among solid obstacles.*set env.impassable=true"):
        BaselineData.from_dataset(solid_maze_data, BaselineTask("maze"))
    with pytest.raises(ValueError, match=r"stored regions have shape \(2, 1, 2\), this task needs \(2, 3, 2\)"):
        BaselineData.from_dataset(solid_maze_data, BaselineTask("maze", n_avoid=3, impassable=True))
    passable = C.collect("maze", steps=300, out=tmp_path / "p", workers=1, progress=False)
    with pytest.raises(ValueError, match="collected without obstacles.*radt-lab collect maze --impassable"):
        BaselineData.from_dataset(passable, BaselineTask("maze", impassable=True))
    fetch = C.collect("fetch", steps=50, out=tmp_path / "f", workers=1, progress=False, impassable=True)
    with pytest.raises(ValueError, match="solid boxes of width 0.16, the task's env.box_width is 0.2"):
        BaselineData.from_dataset(fetch, BaselineTask("fetch", box_width=0.2, impassable=True))


def test_baselines_are_evaluated_among_solid_obstacles(tmp_path, monkeypatch):
    import torch

    import radt.baselines.common as common
    from radt.baselines.nets import Actor
    from radt.baselines.task import BaselineTask
    from radt.envs import SHARED_POOL

    task = common.EnvSection(name="maze", impassable=True).task()
    assert task.impassable and task.env_kwargs() == {"impassable": True}
    assert BaselineTask("maze").env_kwargs() == {}  # the paper's setting: the evaluator's default env
    torch.manual_seed(0)
    actor = Actor(task.state_dim, task.goal_dim, 2, hidden=8, layers=1)
    ckpt = common.checkpoint_dict("wgcsl", task, {}, 1, actor)
    assert common.load_policy(ckpt).task.impassable
    old = dict(ckpt, task={k: v for k, v in ckpt["task"].items() if k != "impassable"})
    assert not common.load_policy(old).task.impassable  # checkpoints from before the option: passable
    path = tmp_path / "step-000001.pt"
    torch.save(ckpt, path)
    result = common.evaluate_run(path, episodes=2, out=tmp_path / "eval", print_table=False)
    assert result["impassable"] and result["suite"] == "trained"  # never the paper's in_dist
    assert result["settings"][0]["mnc"] == 0.0
    pools = [dict(kw) for (name, kw), envs in SHARED_POOL._pools.items() if name == "maze" and envs]
    assert {"impassable": True} in pools
    solid_envs = SHARED_POOL.get("maze", 1, impassable=True)
    assert solid_envs[0].unwrapped.impassable
    # and the training loop's checkpoint evaluation builds the same env
    seen = {}
    monkeypatch.setattr(
        common, "evaluate_setting", lambda *a, **kw: seen.update(kw) or {"mnc": 0.0, "success_rate": 0.0, "setting": {}}
    )
    common.checkpoint_and_evaluate(
        tmp_path, ckpt, common.load_policy(ckpt), 2, common.runs.MetricsLog(tmp_path / "metrics.jsonl"), []
    )
    assert seen["env_kwargs"] == {"impassable": True}


def test_baseline_training_refuses_data_of_the_other_setting(solid_maze_data, tmp_path):
    from radt.baselines.common import BaselineConfig, train_run
    from radt.config import ConfigError

    cfg = BaselineConfig()
    cfg.data.path = solid_maze_data.meta["path"]
    cfg.run.root = str(tmp_path / "runs")
    with pytest.raises(ConfigError, match="collected among solid obstacles"):
        train_run(cfg, "wgcsl", lambda *a: None, progress=False)
    assert not (tmp_path / "runs").exists()  # refused before a run folder was made

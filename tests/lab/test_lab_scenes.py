"""The scenes: what is drawn for each environment, and the prompt checks (no browser, no client)."""

import numpy as np
import pytest
import viser

from lab.scenes import MAX_BOXES, PromptError, Task, check_task, make_scene, policy_boxes, task_from_policy
from radt.boxes import contains
from radt.envs import spec


@pytest.fixture(scope="module")
def server():
    srv = viser.ViserServer(port=0, verbose=False)
    yield srv
    srv.stop()


@pytest.mark.parametrize("env", ["fetch", "maze", "cardio"])
def test_scene_handles_after_build(server, env):
    scene = make_scene(env, server.scene)
    scene.build()
    task = scene.default_task()
    assert check_task(scene.spec, task) == []
    scene.set_task(task)
    sp = scene.spec
    T = 12
    states = np.zeros((2, T + 1, sp.state_dim), np.float32)
    states[:, :, list(sp.box_dims)] = np.linspace(task.start, task.goal, T + 1)[None]
    costs = np.zeros((2, T))
    costs[0, 3] = 1
    scene.show_rollouts(states, np.array([T, T - 2]), costs)
    assert scene.show_step(4) == 4 and scene.show_step(99) == T
    if env == "cardio":
        assert len(scene.nodes) == 15
        # the shown state colours the nodes: step T is the goal here
        on = [tuple(n.color) == (240, 120, 0) for n in scene.nodes]
        assert on == list(task.goal > 0.5)
        assert np.array_equal(scene.goal_rings.batched_opacities > 0, task.goal > 0.5)
    else:
        np.testing.assert_allclose(scene.from_world(scene.goal.position), task.goal, atol=1e-6)
        ((ctl, box, edges),) = scene.boxes.values()
        np.testing.assert_allclose(scene.from_world(ctl.position), task.centers[0], atol=1e-6)
        assert len(scene.paths) == 2
        seg = scene.paths[0].points
        assert seg.shape == (T, 2, 3)
        # the costly step is drawn red, the others in the path colour
        assert tuple(scene.paths[0].colors[3, 0]) == (255, 70, 40)
        assert tuple(scene.paths[0].colors[2, 0]) != (255, 70, 40)
        assert scene.paths[0].thickness_units == "world" and scene.paths[0].thickness >= 0.01  # a ribbon
        # the start marker sits on the task's start; the box's fill and edges share its size
        np.testing.assert_allclose(scene.from_world(scene.start_marker.position), task.start, atol=1e-6)
        assert tuple(edges.dimensions) == tuple(box.dimensions) and edges.wireframe
    server.scene.reset()


class _Res:  # the fields of a lab.rollout.RolloutResult a scene draws
    def __init__(self, prompt, states, T):
        self.prompt, self.states, self.lengths = prompt, states, np.array([T])


@pytest.mark.parametrize("env", ["fetch", "maze", "cardio"])
def test_counterfactuals_drawn_beside_and_hidden_when_gone(server, env):
    scene = make_scene(env, server.scene)
    scene.build()
    task = scene.default_task()
    scene.set_task(task)
    sp, T = scene.spec, 10
    states = np.zeros((1, T + 1, sp.state_dim), np.float32)
    states[:, :, list(sp.box_dims)] = np.linspace(task.start, task.goal, T + 1)[None]
    scene.show_rollouts(states, np.array([T]), np.zeros((1, T)))
    other = states.copy()
    other[0, 5, list(sp.box_dims)] = task.centers[0]  # this one passes through the box
    scene.show_counterfactuals([_Res("z = 0", other, T), _Res("no avoid token", other, T - 3)])
    if env == "cardio":
        assert set(scene.blocks) == {"task", "z", "goal_alone"}
        np.testing.assert_array_equal(scene.shown_by_prompt["goal_alone"], other[0, : T - 2])
        titles = [h.text for h in scene.blocks["goal_alone"] if hasattr(h, "text")]
        assert titles == ["goal alone: 1 step(s) in the avoid state"]
        scene.show_counterfactuals([])
        assert set(scene.blocks) == {"task"}
    else:
        from lab.scenes import GHOST_COLORS

        z, alone = scene.ghosts["z"], scene.ghosts["no avoid token"]
        assert z.visible and alone.visible
        assert alone.points.shape == (T - 3, 2, 3)
        assert tuple(alone.colors[0, 0]) == GHOST_COLORS["no avoid token"] != tuple(scene.paths[0].colors[0, 0])
        assert alone.thickness < scene.paths[0].thickness
        scene.show_counterfactuals([])
        assert not z.visible and not alone.visible
    server.scene.reset()


@pytest.mark.parametrize("env", ["fetch", "maze"])
def test_box_labels_follow_the_prompt_order_and_views_frame_the_task(server, env):
    from lab.scenes import box_label

    scene = make_scene(env, server.scene)
    scene.build()
    task = scene.default_task()
    k = task.goal.size
    two = Task(
        goal=task.goal,
        centers=np.vstack([task.centers, task.centers + 0.05]),
        sizes=np.vstack([task.sizes, task.sizes]),
        start=task.start,
        names=["b0", "b5"],
    )
    scene.set_task(two)
    assert [scene.box_labels[n].text for n in ("b0", "b5")] == ["box 0", "box 1"]
    one = Task(goal=task.goal, centers=two.centers[1:], sizes=two.sizes[1:], start=task.start, names=["b5"])
    scene.set_task(one)  # box 0 removed: the other is box 0 now, as in the panel and the prompt token box[0]
    assert scene.box_labels["b5"].text == box_label(0) and "b0" not in scene.box_labels
    views = scene.views()
    assert set(views) == {"task", "top", "side"}
    pos, look = (np.asarray(v) for v in views["task"])
    d = np.linalg.norm(pos - look)
    # every task point lies inside the camera's view: within about 50 degrees of the view axis
    for p in scene.task_points():
        v = p - pos
        cos = v @ (look - pos) / (np.linalg.norm(v) * d)
        assert cos > np.cos(np.radians(42)), p  # viser's field of view is 75 degrees high
    top_pos, top_look = (np.asarray(v) for v in views["top"])
    assert top_pos[2] - top_look[2] > 5 * np.abs(top_pos[:2] - top_look[:2]).max()  # from above
    assert k == len(task.goal)
    server.scene.reset()


def test_fetch_robot_translucent_or_hidden_the_table_stays(server):
    scene = make_scene("fetch", server.scene)
    scene.build()
    arm = [h for h, m in zip(scene.bodies, scene.arm.meshes) if h is not None and m.name.startswith("robot0:")]
    table = [h for h, m in zip(scene.bodies, scene.arm.meshes) if m.name == "table0"][0]
    scene.show_robot("translucent")
    assert all(h.opacity == pytest.approx(0.18) and h.visible for h in arm) and table.opacity is None
    scene.show_robot("hidden")
    assert not any(h.visible for h in arm) and table.visible
    scene.show_robot("solid")
    assert all(h.visible and h.opacity is None for h in arm)
    with pytest.raises(ValueError, match="expected one of"):
        scene.show_robot("glass")
    server.scene.reset()


def test_fetch_default_box_is_the_envs_width(server):
    from radt.envs.fetch_obstacle import FetchReachObstacleEnv

    scene = make_scene("fetch", server.scene)
    task = scene.default_task()
    width = FetchReachObstacleEnv.__init__.__defaults__[0]
    np.testing.assert_allclose(task.sizes, [[width] * 3])
    # the box stands between start and goal and holds neither
    lo, hi = task.centers[0] - task.sizes[0] / 2, task.centers[0] + task.sizes[0] / 2
    for end in (task.start, task.goal):
        assert not np.all((lo <= end) & (end <= hi))
    line = np.linspace(task.start, task.goal, 50)
    assert np.all((lo <= line) & (line <= hi), axis=1).any()


def test_fetch_arm_follows_the_gripper(server):
    from lab.scenes.fetch import fetch_arm

    arm = fetch_arm()
    names = [m.name for m in arm.meshes]
    assert "robot0:gripper_link" in names and "table0" in names
    grip = np.linspace([1.34, 0.75, 0.53], [1.45, 0.95, 0.45], 30)
    poses = arm.poses(grip)
    assert poses.shape == (30, len(arm.meshes), 7)
    np.testing.assert_allclose(np.linalg.norm(poses[..., :4], axis=-1), 1.0, atol=1e-6)  # unit quaternions
    arm.mujoco.mj_forward(arm.model, arm.data)
    assert np.linalg.norm(arm.data.site_xpos[arm.grip_site] - grip[-1]) < 0.02
    g = names.index("robot0:gripper_link")
    assert np.linalg.norm(poses[-1, g, 4:] - poses[0, g, 4:]) > 0.15  # the arm moved with it
    base = names.index("robot0:base_link")
    np.testing.assert_allclose(poses[-1, base], poses[0, base], atol=1e-3)  # the base did not


def test_maze_walls_and_regions(server):
    scene = make_scene("maze", server.scene)
    scene.build()
    n = len(scene.walls.batched_positions)
    assert n == 25 - 7  # the U-maze: 5 x 5 cells, 7 of them free
    task = scene.default_task()
    task.sizes[0] = [0.6, 0.3]
    scene.set_task(task)
    name = task.names[0]
    assert scene.circles[name].radius == pytest.approx(0.15)  # the circle inside the square
    assert tuple(scene.boxes[name][1].dimensions)[:2] == pytest.approx((0.6, 0.3))
    task = task.copy()
    task.centers, task.sizes, task.names = task.centers[:0], task.sizes[:0], []
    scene.set_task(task)
    assert scene.boxes == {} and scene.circles == {}
    server.scene.reset()


def test_cardio_network_edges_come_from_the_rules():
    from lab.scenes.cardio import network

    genes, edges = network()
    g = {name: i for i, name in enumerate(genes)}
    e = {(s, t): sign for s, t, sign in edges}
    # Bmp2 = exogen_BMP2_II & !canWnt
    assert e[(g["exogen_BMP2_II"], g["Bmp2"])] == 1
    assert e[(g["canWnt"], g["Bmp2"])] == -1
    # Tbx5 = (Nkx2_5 | Mesp1 | Tbx5) & !(Tbx1 | canWnt | (Dkk1 & !Mesp1 & !Tbx5)): the negation
    # inside the negation makes Mesp1 positive; Dkk1 and Tbx1 act through one negation
    assert e[(g["Mesp1"], g["Tbx5"])] == 1
    assert e[(g["Dkk1"], g["Tbx5"])] == -1 and e[(g["Tbx1"], g["Tbx5"])] == -1
    assert all(s != t for s, t, _ in edges)  # inputs' self-loops left out
    assert len(edges) == 36


def test_regulator_signs_of_a_rule_read_both_ways():
    from lab.scenes.cardio import _regulators
    from radt.envs.cardiogenesis import parse_bnet

    rules = parse_bnet("A, A\nB, B\nC, (A & !B) | (!A & B)")
    assert _regulators(rules["C"]) == {"A": {1, -1}, "B": {1, -1}}


def test_policy_boxes_roundtrip_and_containment():
    sp = spec("fetch")
    task = Task(goal=[1.3, 0.8, 0.5], centers=[[1.2, 0.7, 0.5], [1.4, 0.9, 0.6]], sizes=[[0.1, 0.2, 0.3], [0.16] * 3])
    boxes = policy_boxes(sp, task)
    assert boxes.shape == (2, 20)
    inside = np.zeros(10, np.float32)
    inside[:3] = [1.2, 0.79, 0.64]
    assert contains(boxes, inside).tolist() == [True, False]
    back = task_from_policy(sp, np.r_[task.goal, np.zeros(7)], boxes)
    np.testing.assert_allclose(back.centers, task.centers, atol=1e-6)
    np.testing.assert_allclose(back.sizes, task.sizes, atol=1e-6)


def test_prompt_checks():
    sp = spec("maze")
    ok = Task(goal=[-1, -1], centers=[[0, 1]], sizes=[[0.4, 0.4]], start=[-1, 1])
    assert check_task(sp, ok) == []
    over_goal = Task(goal=[-1, -1], centers=[[-1, -1.1]], sizes=[[0.4, 0.4]], start=[-1, 1])
    (msg,) = check_task(sp, over_goal)
    assert "box 0 covers the goal" in msg and "not a refusal" in msg
    over_start = Task(goal=[-1, -1], centers=[[-1, 1]], sizes=[[0.4, 0.4]], start=[-1, 1])
    assert "covers the start" in check_task(sp, over_start)[0]
    for size in ([0.0, 0.4], [0.4, -0.1]):
        with pytest.raises(PromptError, match="box 0: every size must be > 0"):
            check_task(sp, Task(goal=[-1, -1], centers=[[0, 1]], sizes=[size]))
    many = Task(goal=[-1, -1], centers=np.zeros((100, 2)), sizes=np.full((100, 2), 0.1))
    with pytest.raises(PromptError, match=f"100 avoid boxes: the lab draws at most {MAX_BOXES}"):
        check_task(sp, many)
    with pytest.raises(PromptError, match="outside the state bounds"):
        check_task(sp, Task(goal=[3.0, 0.0], centers=[], sizes=[]))


def test_parse_point_errors_name_the_value():
    srv = viser.ViserServer(port=0, verbose=False)
    try:
        fetch = make_scene("fetch", srv.scene)
        np.testing.assert_allclose(fetch.parse_point("1.3, 0.8 0.5", "goal"), [1.3, 0.8, 0.5])
        with pytest.raises(PromptError, match=r"goal: expected 3 numbers.*'1.3, x'"):
            fetch.parse_point("1.3, x", "goal")
        cardio = make_scene("cardio", srv.scene)
        assert cardio.parse_point("fhf", "goal").tolist() == [float(c) for c in "000010010100000"]
        with pytest.raises(PromptError, match="15 characters"):
            cardio.parse_point("0101", "start")
    finally:
        srv.stop()


def test_maze_add_box_lands_in_free_space_off_the_start_and_goal():
    from lab.scenes.maze import MazeScene
    from radt.data.samplers import U_MAZE, maze_cell_centres

    scene = MazeScene.__new__(MazeScene)  # new_box reads only the task and the default size
    scene.default_size = 0.4
    task = MazeScene.default_task(scene)
    walls = maze_cell_centres(U_MAZE)[U_MAZE == 1]
    for _ in range(4):
        c, w = scene.new_box(task)
        assert np.abs(walls - c).max(axis=1).min() >= 1.0 - 1e-9  # its cell is not a wall
        assert np.abs(c - task.goal).max() > 0.5 and np.abs(c - task.start).max() > 0.5
        task = Task(
            goal=task.goal, centers=np.vstack([task.centers, c]), sizes=np.vstack([task.sizes, w]), start=task.start
        )

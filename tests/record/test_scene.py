"""Scene events from real env objects: FetchReach's MuJoCo model, the U-maze's walls."""

import numpy as np
import pytest

from radt import record
from radt.record.scene import fetch_body_poses, fetch_scene, maze_scene, scene_body_ids, vertex_normals


@pytest.fixture(scope="module")
def fetch():
    gym = pytest.importorskip("gymnasium")
    robotics = pytest.importorskip("gymnasium_robotics")
    gym.register_envs(robotics)
    env = gym.make("FetchReach-v4")
    env.reset(seed=0)
    yield env.unwrapped
    env.close()


def test_fetch_scene_has_a_mesh_per_visible_body_and_matching_poses(fetch, tmp_path):
    import mujoco

    m, d = fetch.model, fetch.data
    scene = fetch_scene(m, d)
    names = [x.name for x in scene.meshes]
    assert "robot0:gripper_link" in names and len(names) == len(set(names)) > 10
    ids = scene_body_ids(m, scene)
    assert np.array_equal(scene.body_poses, fetch_body_poses(m, d, ids))
    # vertices are in the body frame: posed by the body's xpos/xquat they land where MuJoCo has the geoms
    grip = names.index("robot0:gripper_link")
    b = ids[grip]
    R = np.zeros(9)
    mujoco.mju_quat2Mat(R, d.xquat[b])
    world = scene.meshes[grip].vertices @ R.reshape(3, 3).T + d.xpos[b]
    assert np.linalg.norm(world.mean(0) - d.xpos[b]) < 0.15

    # a short "rollout" of body poses goes through both sinks and back
    poses = []
    for _ in range(4):
        mujoco.mj_step(m, d)
        poses.append(fetch_body_poses(m, d, ids))
    T = len(poses) - 1
    ro = record.Rollout(
        episode=0,
        env="fetch",
        states=np.zeros((T + 1, 10)),
        actions=np.zeros((T, 4)),
        costs=np.zeros(T),
        inside=np.zeros((T, 1), bool),
        body_poses=np.stack(poses),
    )
    rec = record.open_recorder(tmp_path / "fetch")
    rec.emit(scene)
    rec.emit(ro)
    rec.close()
    for p in rec.paths:
        back = list(record.read(p))
        assert record.events_equal(back[0], scene) and record.events_equal(back[1], ro)


def test_maze_scene_from_wall_centres():
    centres = np.array([[-2.0, 2.0], [0.0, 0.0]])
    s = maze_scene((centres, 1.0))
    np.testing.assert_array_equal(s.box_mins, [[-2.5, 1.5], [-0.5, -0.5]])
    np.testing.assert_array_equal(s.box_sizes, np.ones((2, 2)))
    with pytest.raises(ValueError, match="cell_size"):
        maze_scene(centres)


def test_vertex_normals_of_a_flat_square_point_up():
    v = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], np.float32)
    n = vertex_normals(v, np.array([[0, 1, 2], [0, 2, 3]]))
    np.testing.assert_allclose(n, np.tile([0, 0, 1], (4, 1)), atol=1e-6)


def test_relabel_samples_from_a_contour_sampler_info(tmp_path):
    from radt.record.hulls import write_relabel_samples

    rng = np.random.default_rng(0)
    t = np.linspace(0, 2 * np.pi, 40, endpoint=False)
    pts = np.c_[np.cos(t), np.sin(t), 0.1 * t].astype(np.float32)
    info = {
        "hulls": [
            dict(
                points=pts,
                concave=np.arange(40),
                convex=np.arange(0, 40, 2),
                nooks=np.array([1, 3]),
                border_points=pts[[[0, 2]]],
                centroids=rng.random((2, 3)),
            )
        ]
        * 2
    }
    boxes = rng.random((2, 2, 20)).astype(np.float32)
    [path] = write_relabel_samples(info, tmp_path / "hulls.rrd", env="fetch", boxes=boxes, z=[1, 0])
    back = list(record.read(path))
    assert [b.sample for b in back] == [0, 1] and [b.z for b in back] == [1, 0]
    assert np.array_equal(back[1].boxes, boxes[1]) and np.array_equal(back[0].nooks, [1, 3])
    with pytest.raises(ValueError, match="no 'hulls'"):
        write_relabel_samples({"fallback": 0}, tmp_path / "x", env="fetch")

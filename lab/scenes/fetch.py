"""FetchReachObstacle drawn in viser: the Fetch arm from its MuJoCo model, the table, the goal and the
avoid cubes, the gripper's path.

The arm is drawn per body: each body's geoms (MuJoCo meshes from mesh_vert/mesh_face, boxes and other
primitives through trimesh; radt.record.scene.fetch_scene) are merged into one mesh in the body's
frame, once per process; a pose is then a quaternion and position per body (wxyz, as in MuJoCo and viser).

Poses come from the environment that ran the rollout (`capture`), or from a recording's
body_poses; a recording with states only is re-posed: FetchReach drives its gripper through a mocap
body, so putting the mocap at each recorded gripper position and letting the physics settle
re-poses the whole arm.
"""

from __future__ import annotations

import functools

import numpy as np

from lab.scenes import AGENT_COLOR, GizmoScene, Task, default_from_file, register_scene

N_SETTLE = 20  # physics substeps per state: FetchReach's own n_substeps
N_SETTLE_FIRST = 200  # from the home pose to a start far away


def _fetch_env():
    """The environment's own model if radt's env is there, else gymnasium-robotics' FetchReach."""
    try:
        import radt.envs

        env = radt.envs.make("fetch")
    except Exception:  # noqa: BLE001 - the lab must draw even where radt's env cannot be built
        import gymnasium as gym
        import gymnasium_robotics

        gym.register_envs(gymnasium_robotics)
        env = gym.make("FetchReach-v4")
    env.reset(seed=0)
    return env.unwrapped


class FetchArm:
    """The Fetch model's per-body meshes, and body poses for a sequence of gripper positions."""

    def __init__(self):
        import mujoco

        self.mujoco = mujoco
        u = _fetch_env()
        self.model = u.model
        self.data = mujoco.MjData(self.model)
        mujoco.mj_copyData(self.data, self.model, u.data)  # the env's reset pose (home)
        mujoco.mj_forward(self.model, self.data)
        self.home = mujoco.MjData(self.model)
        mujoco.mj_copyData(self.home, self.model, self.data)
        self.grip_site = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_SITE, "robot0:grip")
        # The mocap is welded to the gripper body (as FetchReach's reset_mocap2body_xpos assumes): put
        # it on that body, keep its home orientation, and follow the grip site at its fixed offset.
        m = self.model
        a, b = m.eq_obj1id[0], m.eq_obj2id[0]
        self.welded = b if m.body_mocapid[a] >= 0 else a
        for h in (self.data, self.home):
            h.mocap_pos[0] = h.xpos[self.welded]
            h.mocap_quat[0] = h.xquat[self.welded]
        self.mocap_offset = self.data.xpos[self.welded] - self.data.site_xpos[self.grip_site]
        # One merged mesh per body, built by the recording layer, so that a recording's Scene and the
        # lab draw the same arm; the env's own avoid-box markers are left out (the lab draws the prompt).
        from radt.record.scene import fetch_scene, scene_body_ids

        scene = fetch_scene(self.model, self.data, exclude_geoms=getattr(u, "box_geom_ids", ()))
        self.meshes = scene.meshes
        self.mesh_bodies = scene_body_ids(self.model, scene)  # MuJoCo body id of each mesh

    def poses(self, grip_positions: np.ndarray) -> np.ndarray:
        """(T, 3) gripper positions -> (T, n_meshes, 7) poses of the mesh bodies, wxyz then xyz
        (the layout of radt.record's Rollout.body_poses)."""
        mj, m, d = self.mujoco, self.model, self.data
        mj.mj_copyData(d, m, self.home)
        grip = np.asarray(grip_positions, np.float64).reshape(-1, 3)
        out = np.zeros((len(grip), len(self.mesh_bodies), 7))
        for t, g in enumerate(grip):
            d.mocap_pos[0] = g + self.mocap_offset
            for _ in range(N_SETTLE_FIRST if t == 0 else N_SETTLE):
                mj.mj_step(m, d)
            out[t, :, :4], out[t, :, 4:] = d.xquat[self.mesh_bodies], d.xpos[self.mesh_bodies]
        return out

    def home_poses(self) -> np.ndarray:
        return np.concatenate([self.home.xquat[self.mesh_bodies], self.home.xpos[self.mesh_bodies]], axis=1)


@functools.lru_cache(maxsize=1)
def fetch_arm() -> FetchArm:
    """One FetchArm per process: the meshes are built once and shared by every tab."""
    return FetchArm()


@register_scene
class FetchScene(GizmoScene):
    env = "fetch"
    legend = (
        "the arm's gripper moves in (x, y, z); the gizmos move the goal and each avoid box (a cube). "
        "The View folder frames the task, looks from the top or the side, and draws the arm translucent "
        "or hides it"
    )
    story = (
        "The task: move the gripper from its start (dark) to the goal (green) without entering the red box "
        "between them."
    )
    gizmo_scale = 0.08  # the task is a few tenths across: a larger gizmo hides it
    frame_detour = True
    camera = dict(position=(1.95, 0.2, 0.9), look_at=(1.36, 0.8, 0.56))  # framed on the default task
    # the task seen from the table's far side, above: the arm stands behind it instead of before it
    view_direction = (1.0, -0.55, 0.75)
    min_view_radius = 0.25
    path_thickness = 0.014
    success_radius = 0.05  # FetchReach's goal threshold
    goal_radius = 0.02
    robot_opacity = {"solid": None, "translucent": 0.18, "hidden": 0.0}  # the Robot dropdown's choices

    def default_task(self) -> Task:
        # the task scripts/lab_defaults.py chose on the shipped policy, else: FetchReach's home gripper
        # position as the start, a goal at the edge of its goal range and the env's own 0.16 box across
        # the straight way between them, holding neither end
        start, goal = np.array([1.342, 0.749, 0.535]), np.array([1.342, 1.0, 0.535])
        return default_from_file("fetch") or Task(
            goal=goal.tolist(),
            centers=[((start + goal) / 2).tolist()],
            sizes=[[0.16, 0.16, 0.16]],
            start=start.tolist(),
        )

    def show_robot(self, how: str) -> None:
        """The arm drawn "solid", "translucent" (the task shows through it) or "hidden"."""
        if how not in self.robot_opacity:
            raise ValueError(f"robot: {how!r}; expected one of {list(self.robot_opacity)}")
        opacity = self.robot_opacity[how]
        for h, mesh in zip(self.bodies, self.arm.meshes):
            if h is None or not mesh.name.startswith("robot0:"):  # the table stays: the task stands on it
                continue
            h.visible = how != "hidden"
            if how != "hidden":
                h.opacity = opacity
        self.robot = how

    def build_static(self) -> None:
        self.arm = fetch_arm()
        home = self.arm.home_poses()
        self.bodies = []  # one per mesh of the arm (None: not drawn), in Rollout.body_poses order
        for mesh, body, pose in zip(self.arm.meshes, self.arm.mesh_bodies, home):
            if self.arm.model.body_mocapid[body] >= 0:  # the mocap target: a helper, not the robot
                self.bodies.append(None)
                continue
            self.bodies.append(
                self.scene.add_mesh_simple(
                    f"/fetch/{mesh.name.replace(':', '_')}",
                    vertices=mesh.vertices,
                    faces=mesh.faces,
                    color=tuple(int(c) for c in mesh.color[:3]),
                    wxyz=pose[:4],
                    position=pose[4:],
                )
            )
        self.gripper = self.scene.add_icosphere("/rollout/gripper", radius=0.02, color=AGENT_COLOR)
        self._poses = None
        self.robot = "solid"

    def capture(self, env) -> np.ndarray:
        """The arm's body poses (n_meshes, 7) in a running fetch env: what lab.rollout records."""
        from radt.record.scene import fetch_body_poses

        u = env.unwrapped
        return fetch_body_poses(u.model, u.data, self.arm.mesh_bodies)

    def prepare_agent(self, states: np.ndarray, body_poses=None) -> None:
        """The arm's pose at every state: as recorded (T+1, n_meshes, 7 wxyz+xyz) when the recording
        has them, else re-posed through the mocap from the gripper positions."""
        if body_poses is not None and np.shape(body_poses) == (len(states), len(self.bodies), 7):
            self._poses = np.asarray(body_poses, np.float64)
        else:
            self._poses = self.arm.poses(np.asarray(states)[:, :3])

    def place_agent(self, t: int, state: np.ndarray) -> None:
        self.gripper.position = tuple(np.asarray(state[:3], np.float64))
        if self._poses is None:
            return
        for h, pose in zip(self.bodies, self._poses[t]):
            if h is not None:
                h.wxyz, h.position = pose[:4], pose[4:]

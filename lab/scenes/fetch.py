"""FetchReachObstacle drawn in viser: the Fetch arm from its MuJoCo model, the table, the goal and the
avoid cubes, the gripper's path.

The arm is drawn per body: each body's geoms (MuJoCo meshes from mesh_vert/mesh_face, boxes and other
primitives through trimesh) are merged into one mesh in the body's frame, once per process; a pose
is then only a position and quaternion per body (both wxyz, as in MuJoCo and viser).

Poses come from gripper positions, not from the environment that ran the rollout: FetchReach
drives its gripper through a mocap body, so putting the mocap at each recorded gripper position and
letting the physics settle re-poses the whole arm. One code path thus serves live rollouts and
replays of recordings that hold only states.
"""

from __future__ import annotations

import functools

import numpy as np

from lab.scenes import AGENT_COLOR, GizmoScene, Task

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
        self.body_names = [
            mujoco.mj_id2name(self.model, mujoco.mjtObj.mjOBJ_BODY, b) or f"body{b}" for b in range(self.model.nbody)
        ]
        self.meshes = self._body_meshes()  # body index -> trimesh.Trimesh (bodies without geoms left out)

    def _geom_mesh(self, g: int):
        import trimesh

        m, mj = self.model, self.mujoco
        kind, size = m.geom_type[g], m.geom_size[g]
        if kind == mj.mjtGeom.mjGEOM_MESH:
            mid = m.geom_dataid[g]
            va, vn = m.mesh_vertadr[mid], m.mesh_vertnum[mid]
            fa, fn = m.mesh_faceadr[mid], m.mesh_facenum[mid]
            mesh = trimesh.Trimesh(m.mesh_vert[va: va + vn].copy(), m.mesh_face[fa: fa + fn].copy(), process=False)
        elif kind == mj.mjtGeom.mjGEOM_BOX:
            mesh = trimesh.creation.box(extents=2 * size)
        elif kind == mj.mjtGeom.mjGEOM_SPHERE:
            mesh = trimesh.creation.icosphere(subdivisions=2, radius=size[0])
        elif kind == mj.mjtGeom.mjGEOM_CAPSULE:
            mesh = trimesh.creation.capsule(height=2 * size[1], radius=size[0])
        elif kind == mj.mjtGeom.mjGEOM_CYLINDER:
            mesh = trimesh.creation.cylinder(radius=size[0], height=2 * size[1])
        elif kind == mj.mjtGeom.mjGEOM_PLANE:
            mesh = trimesh.creation.box(extents=(2 * size[0], 2 * size[1], 0.002))
        else:
            return None
        T = np.eye(4)
        T[:3, :3] = _quat_to_mat(m.geom_quat[g])
        T[:3, 3] = m.geom_pos[g]
        mesh.apply_transform(T)
        rgba = m.mat_rgba[m.geom_matid[g]] if m.geom_matid[g] >= 0 else m.geom_rgba[g]
        mesh.visual.vertex_colors = np.tile((np.asarray(rgba) * 255).astype(np.uint8), (len(mesh.vertices), 1))
        return mesh

    def _body_meshes(self) -> dict:
        import trimesh

        m = self.model
        out = {}
        for b in range(m.nbody):
            if m.body_mocapid[b] >= 0 or self.body_names[b].startswith("radt:"):
                continue  # the mocap target is a helper; radt's avoid boxes are drawn by the scene
            parts = [self._geom_mesh(g) for g in np.flatnonzero(m.geom_bodyid == b)
                     if m.geom_rgba[g][3] > 0 and m.geom_group[g] < 3]
            parts = [p for p in parts if p is not None]
            if parts:
                out[b] = trimesh.util.concatenate(parts)
        return out

    def poses(self, grip_positions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(T, 3) gripper positions -> body positions (T, nbody, 3) and quaternions (T, nbody, 4) wxyz."""
        mj, m, d = self.mujoco, self.model, self.data
        mj.mj_copyData(d, m, self.home)
        grip = np.asarray(grip_positions, np.float64).reshape(-1, 3)
        xpos = np.zeros((len(grip), m.nbody, 3))
        xquat = np.zeros((len(grip), m.nbody, 4))
        for t, g in enumerate(grip):
            d.mocap_pos[0] = g + self.mocap_offset
            for _ in range(N_SETTLE_FIRST if t == 0 else N_SETTLE):
                mj.mj_step(m, d)
            xpos[t], xquat[t] = d.xpos, d.xquat
        return xpos, xquat

    def home_poses(self) -> tuple[np.ndarray, np.ndarray]:
        return self.home.xpos.copy(), self.home.xquat.copy()


@functools.lru_cache(maxsize=1)
def fetch_arm() -> FetchArm:
    """One FetchArm per process: the meshes are built once and shared by every tab."""
    return FetchArm()


def _quat_to_mat(q) -> np.ndarray:
    w, x, y, z = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


class FetchScene(GizmoScene):
    env = "fetch"
    gizmo_scale = 0.15
    camera = dict(position=(2.55, -0.35, 1.25), look_at=(1.2, 0.75, 0.45))

    def default_task(self) -> Task:
        # FetchReach's home gripper position as the start; goal and box within its goal range (+-0.15)
        return Task(goal=[1.45, 0.92, 0.5], centers=[[1.40, 0.84, 0.52]], sizes=[[0.16, 0.16, 0.16]],
                    start=[1.342, 0.749, 0.535])

    def build_static(self) -> None:
        self.arm = fetch_arm()
        xpos, xquat = self.arm.home_poses()
        self.bodies = {}
        for b, mesh in self.arm.meshes.items():
            name = self.arm.body_names[b].replace(":", "_")
            self.bodies[b] = self.scene.add_mesh_trimesh(f"/fetch/{name}", mesh, position=xpos[b], wxyz=xquat[b])
        self.gripper = self.scene.add_icosphere("/rollout/gripper", radius=0.012, color=AGENT_COLOR)
        self._poses = None

    def prepare_agent(self, states: np.ndarray, body_poses=None) -> None:
        """The arm's pose at every state: recorded (T+1, nbody, 7 wxyz+xyz) when it fits this model,
        else re-posed through the mocap from the gripper positions."""
        if body_poses is not None and np.shape(body_poses) == (len(states), self.arm.model.nbody, 7):
            bp = np.asarray(body_poses, np.float64)
            self._poses = (bp[..., 4:], bp[..., :4])
        else:
            self._poses = self.arm.poses(np.asarray(states)[:, :3])

    def place_agent(self, t: int, state: np.ndarray) -> None:
        self.gripper.position = tuple(np.asarray(state[:3], np.float64))
        if self._poses is None:
            return
        xpos, xquat = self._poses[0][t], self._poses[1][t]
        for b, h in self.bodies.items():
            h.position, h.wxyz = xpos[b], xquat[b]

"""FetchReachObstacle: FetchReach with a passable avoid box (paper section 4.1, appendix C.1).

The policy's state is FetchReach's 10-dim observation: grip_pos (3), gripper_state (2, the finger
joints), grip_velp (3), gripper_vel (2). An avoid box is a cube in the gripper's (x, y, z); its
other 7 dimensions sit at the state bounds. The arm can pass through it (it is drawn in the MuJoCo
scene as a translucent geom that collides with nothing), so random data holds violations.

Goal lifting: FetchReach's goal is a gripper position (x, y, z). The goal *state* given to the
policy is (x, y, z, 0, 0, 0, 0, 0, 0, 0): the gripper there, its fingers where FetchReach holds them
(both finger joints are pinned to 0 every step), at rest.

Each episode's box is drawn where it matters: its centre on the segment from the gripper's start to
the goal, plus noise, redrawn until it contains neither the start nor the goal.

`impassable=True` is Cao et al.'s setting (RbSL, their FetchReachObstacle), not the paper's: the
boxes the env places become solid, so the arm stops at them instead of passing through. The cost is
unchanged (the grip site inside a box), so MNC still counts the same event; a solid box only makes
it (nearly) impossible. Only the DRAWN_BOXES geoms of the model can be solid, so more regions than
that are refused with impassable=True.
"""

from __future__ import annotations

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium_robotics.envs.fetch.reach import MujocoFetchReachEnv
from gymnasium_robotics.envs.fetch.fetch_env import MujocoFetchEnv

from radt import boxes as _boxes
from radt.envs import _task
from radt.envs import check_impassable as _check_impassable, spec as _spec

SUCCESS_DISTANCE = 0.05  # FetchReach's distance_threshold
SETTLED_KEPT = 16  # settled arm states kept per env (move_gripper), one per start; about 110 kB each
DRAWN_BOXES = 8  # box geoms in the MuJoCo model; more boxes still count, they are just not drawn
BOX_RGBA = (0.15, 0.35, 0.95, 0.3)  # the paper's translucent blue
# A solid box's contact bits. FetchReach's robot geoms are contype = conaffinity = 1, so contype 1
# touches the whole arm (gripper, fingers and links, as Cao's obstacle does), and conaffinity 0 keeps
# two boxes from touching each other. Table and floor are static like the boxes, and MuJoCo never
# collides geoms welded to the same (world) body, so the boxes may cut into them.
SOLID_CONTYPE, SOLID_CONAFFINITY = 1, 0


class _FetchReachScene(MujocoFetchReachEnv):
    """FetchReach-v4 whose MuJoCo model also holds the avoid boxes, so that whoever draws the model
    (rendering, the lab) draws them too: static box geoms with contype = conaffinity = 0, hidden
    (alpha 0) until a box is placed. A mocap body would be simpler to move, but FetchReach's
    mocap_set_action assumes the arm's mocap is the only one; so each box has a static body whose
    model.body_pos is set at reset."""

    def _initialize_simulation(self):
        spec = mujoco.MjSpec.from_file(self.fullpath)
        for i in range(DRAWN_BOXES):
            body = spec.worldbody.add_body(name=f"radt:avoid_box{i}", pos=[0.0, 0.0, -1.0])
            body.add_geom(
                name=f"radt:avoid_box{i}",
                type=mujoco.mjtGeom.mjGEOM_BOX,
                size=[0.08, 0.08, 0.08],
                rgba=[*BOX_RGBA[:3], 0.0],
                contype=0,
                conaffinity=0,
                mass=0.0,
            )
        # the rest as MujocoRobotEnv._initialize_simulation, on the model compiled from the spec
        self.model = spec.compile()
        self.data = mujoco.MjData(self.model)
        self._model_names = self._utils.MujocoModelNames(self.model)
        # the two finger joints FetchReach's observation keeps of robot_get_obs (generate_mujoco_observations)
        fingers = [self._model_names.joint_name2id[n] for n in self._model_names.joint_names if n.startswith("robot")][
            -2:
        ]
        self._finger_adr = (self.model.jnt_qposadr[fingers].copy(), self.model.jnt_dofadr[fingers].copy())
        self.model.vis.global_.offwidth = self.width
        self.model.vis.global_.offheight = self.height
        self._env_setup(initial_qpos=self.initial_qpos)
        self.initial_time = self.data.time
        self.initial_qpos = np.copy(self.data.qpos)
        self.initial_qvel = np.copy(self.data.qvel)
        self.box_geom_ids = [self._model_names.geom_name2id[f"radt:avoid_box{i}"] for i in range(DRAWN_BOXES)]
        self.box_body_ids = [int(self.model.geom_bodyid[g]) for g in self.box_geom_ids]
        self._settled: dict[bytes, tuple[mujoco.MjData, np.ndarray]] = {}  # move_gripper's, per target
        # what FetchReach's step looks up by name or by a loop over the model on every step, found once:
        # the blocked fingers' qpos addresses (_step_callback) and each weld's (mocap, body) (_set_action)
        fingers = [
            mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_JOINT, f"robot0:{s}_gripper_finger_joint") for s in "lr"
        ]
        self._blocked_qpos = self.model.jnt_qposadr[fingers].copy()
        self._welds = []
        for eq_type, a, b in zip(self.model.eq_type, self.model.eq_obj1id, self.model.eq_obj2id):
            if eq_type == mujoco.mjtEq.mjEQ_WELD:  # as mujoco_utils.reset_mocap2body_xpos pairs them
                mocap = self.model.body_mocapid[a]
                self._welds.append((mocap, b) if mocap != -1 else (self.model.body_mocapid[b], a))

    def generate_mujoco_observations(self):
        """FetchReach's own observation parts, read the same way but for the fingers: FetchReach looks
        up all 15 robot joints by name on every step (robot_get_obs) to keep the last two, a fifth of a
        lab rollout's time; here those two joints' addresses are found once, at set-up. No object: its parts are
        empty, as FetchReach's are (tests/envs/test_fetch_obstacle.py checks the two agree)."""
        dt = self.n_substeps * self.model.opt.timestep
        grip_pos = self._utils.get_site_xpos(self.model, self.data, "robot0:grip")
        grip_velp = self._utils.get_site_xvelp(self.model, self.data, "robot0:grip") * dt
        qpos_adr, dof_adr = self._finger_adr
        gripper_state = self.data.qpos[qpos_adr].copy()
        gripper_vel = self.data.qvel[dof_adr] * dt
        empty = np.zeros(0)
        return grip_pos, empty, empty, gripper_state, empty, empty, empty, grip_velp, gripper_vel

    def _step_callback(self):
        """MujocoFetchEnv's: FetchReach holds both fingers at 0 every step, the same writes by address."""
        if self.block_gripper:
            self.data.qpos[self._blocked_qpos] = 0.0
            mujoco.mj_forward(self.model, self.data)

    def _set_action(self, action):
        """MujocoFetchEnv's: the base's scaled action, the actuators', and the mocap moved by the action
        from the welded body's pose (mujoco_utils.mocap_set_action), with the welds found at set-up."""
        action = super(MujocoFetchEnv, self)._set_action(action)  # BaseFetchEnv's: clipped, scaled
        self._utils.ctrl_set_action(self.model, self.data, action)
        n = self.model.nmocap
        if n > 0:
            delta = action[: n * 7].reshape(n, 7)
            for mocap, body in self._welds:
                self.data.mocap_pos[mocap][:] = self.data.xpos[body]
                self.data.mocap_quat[mocap][:] = self.data.xquat[body]
            self.data.mocap_pos[:] = self.data.mocap_pos + delta[:, :3]
            self.data.mocap_quat[:] = self.data.mocap_quat + delta[:, 3:]

    def show_boxes(self, centres: np.ndarray, half_sizes: np.ndarray, solid: bool = False) -> None:
        """Place the first DRAWN_BOXES (x, y, z) boxes in the scene and hide the other geoms; with
        `solid` the placed boxes collide with the arm (the others never do)."""
        n = min(len(centres), DRAWN_BOXES)
        for i, (g, b) in enumerate(zip(self.box_geom_ids, self.box_body_ids)):
            if i < n:
                self.model.body_pos[b] = centres[i]
                self.model.geom_size[g] = half_sizes[i]
                self.model.geom_rbound[g] = float(np.linalg.norm(half_sizes[i]))
            self.model.geom_rgba[g, 3] = BOX_RGBA[3] if i < n else 0.0
        if solid:
            self.set_solid(n)
        mujoco.mj_forward(self.model, self.data)

    def set_solid(self, n: int) -> None:
        """Make the first n box geoms collide with the arm and the rest collide with nothing. MuJoCo's
        broad phase filters pairs by the per-body bits (body_contype / body_conaffinity, compiled
        from the geoms), so a geom's bits changed at run time only count once its body's are too."""
        for i, (g, b) in enumerate(zip(self.box_geom_ids, self.box_body_ids)):
            on = i < n
            self.model.geom_contype[g] = self.model.body_contype[b] = SOLID_CONTYPE if on else 0
            self.model.geom_conaffinity[g] = self.model.body_conaffinity[b] = SOLID_CONAFFINITY if on else 0

    def box_contacts(self) -> list[int]:
        """Indices of the boxes that touch or cut into the arm in the current state."""
        contact = self.data.contact  # the ncon active contacts, as arrays
        cutting = contact.geom[contact.dist < 0].ravel()
        return [i for i, g in enumerate(self.box_geom_ids) if g in cutting]

    def move_gripper(self, target: np.ndarray, tolerance: float = 0.01) -> np.ndarray:
        """Drive the gripper to `target` (x, y, z) through the arm's mocap weld, as FetchReach's own
        set-up does, correcting for the offset between the mocap and the grip site; return where
        the grip site settled.

        Settling takes up to 1,200 physics steps, the larger part of a lab rollout's time (the lab
        resets three envs to the same start on every drag: the rollout and its counterfactuals). It
        always starts from the same state (reset() restores FetchReach's initial one, and no box
        collides on the way: passable boxes never do, solid ones are made passable before), so the
        settled MjData is kept per target and copied back whole (mj_copyData: the same bits as
        settling again, derived quantities and warm start included)."""
        key = np.asarray(target, np.float64).tobytes() + np.float64(tolerance).tobytes()
        if key in self._settled:
            snapshot, grip = self._settled[key]
            mujoco.mj_copyData(self.data, self.model, snapshot)
            return grip.copy()
        mocap = target.copy()
        grip = self._utils.get_site_xpos(self.model, self.data, "robot0:grip").copy()
        for _ in range(6):
            self._utils.set_mocap_pos(self.model, self.data, "robot0:mocap", mocap)
            for _ in range(10):
                mujoco.mj_step(self.model, self.data, nstep=self.n_substeps)
                self._step_callback()
            grip = self._utils.get_site_xpos(self.model, self.data, "robot0:grip").copy()
            error = target - grip
            if np.max(np.abs(error)) < 1e-3:
                break
            mocap = mocap + error
        if np.max(np.abs(target - grip)) > tolerance:
            raise ValueError(
                f"start_state: the gripper cannot reach {target.tolist()}; it settled at "
                f"{np.round(grip, 4).tolist()} (the table top is at z = 0.4 and the arm's reach is limited)"
            )
        snapshot = mujoco.MjData(self.model)
        mujoco.mj_copyData(snapshot, self.model, self.data)
        if len(self._settled) >= SETTLED_KEPT:
            self._settled.pop(next(iter(self._settled)))  # the oldest start
        self._settled[key] = (snapshot, grip.copy())
        return grip


class FetchReachObstacleEnv(gym.Env):
    """FetchReach-v4 plus one passable avoid box of width `box_width` (default 0.16) per episode.

    Observation Box(10) float32; action Box(4) as FetchReach. Reward: FetchReach's sparse reward
    (0 within 0.05 of the goal, else -1; RADT does not use it).

    impassable: Cao et al.'s setting (not the paper's): the boxes are solid to the arm; at most
    DRAWN_BOXES of them per episode.
    """

    OPTIONS = ("goal", "avoid_boxes", "avoid_centers", "start_state", "box_width")

    def __init__(
        self,
        box_width: float = 0.16,
        terminate_on_success: bool = True,
        render_mode: str | None = None,
        impassable: bool = False,
    ):
        self.task_spec = _spec("fetch")
        self.box_width = _task.check_width(box_width)
        self.terminate_on_success = bool(terminate_on_success)
        self.impassable = _check_impassable(impassable)
        self._fetch = _FetchReachScene(render_mode=render_mode)
        self.metadata = dict(self._fetch.metadata)
        self.render_mode = render_mode
        self.action_space = self._fetch.action_space
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, shape=(10,), dtype=np.float32)
        self._dims = np.asarray(self.task_spec.box_dims)  # (x, y, z)
        self._task = None

    @property
    def model(self) -> mujoco.MjModel:
        return self._fetch.model

    @property
    def data(self) -> mujoco.MjData:
        return self._fetch.data

    @property
    def box_geom_ids(self) -> list[int]:
        """The avoid boxes' geoms in `model` (alpha 0 = not in use)."""
        return list(self._fetch.box_geom_ids)

    # -- task --------------------------------------------------------------------------------
    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        opts = _task.check_options(options, self.OPTIONS, "fetch")
        _task.exclusive(opts, ("avoid_boxes", "avoid_centers"), "fetch")
        _task.exclusive(opts, ("avoid_boxes", "box_width"), "fetch")
        low, high = self.task_spec.state_low, self.task_spec.state_high
        fetch = self._fetch
        fetch.np_random = self.np_random  # one generator for the whole task draw: seeded by our reset
        if self.impassable:
            fetch.set_solid(0)  # last episode's boxes must not stop the arm on its way to this start
        fetch.reset()  # the arm at its start pose, a goal drawn as FetchReach draws it

        if opts.get("goal") is not None:
            g = _task.vector(opts["goal"], (3, 10), "goal")
            goal_state = np.zeros(10)
            goal_state[: g.shape[0]] = g
            _task.check_in_bounds(goal_state[: g.shape[0]], low[: g.shape[0]], high[: g.shape[0]], "goal")
        else:
            goal_state = np.zeros(10)
            goal_state[:3] = fetch.goal
        fetch.goal = goal_state[:3].copy()

        if opts.get("start_state") is not None:
            start = _task.vector(opts["start_state"], 3, "start_state")
            _task.check_in_bounds(start, low[:3], high[:3], "start_state")
            fetch.move_gripper(start)
        state = fetch._get_obs()["observation"].astype(np.float32)

        drawn = False
        if opts.get("avoid_boxes") is not None:
            avoid_boxes = _task.policy_boxes(opts["avoid_boxes"], 10)
        else:
            width = self.box_width if opts.get("box_width") is None else _task.check_width(opts["box_width"])
            if opts.get("avoid_centers") is not None:
                centres = _task.points(opts["avoid_centers"], 3, "avoid_centers")
            else:
                centres = self._sample_box_centre(
                    state[:3].astype(np.float64),
                    goal_state[:3],
                    width,
                    clear=self._arm_clear if self.impassable else None,
                )
                drawn = True
            avoid_boxes = _boxes.from_centroid(centres, width, low, high, self.task_spec.box_dims)
        if self.impassable and len(avoid_boxes) > DRAWN_BOXES:
            raise ValueError(
                f"impassable=True: {len(avoid_boxes)} avoid regions, but the scene holds "
                f"{DRAWN_BOXES} box geoms that can be solid; pose at most {DRAWN_BOXES} "
                "(or use impassable=False, where further boxes count without being drawn)"
            )
        lo, hi = _boxes.split(avoid_boxes)
        fetch.show_boxes(
            (lo[:, self._dims] + hi[:, self._dims]) / 2,
            (hi[:, self._dims] - lo[:, self._dims]) / 2,
            solid=self.impassable,
        )
        if self.impassable and not drawn:
            hit = fetch.box_contacts()
            if hit:  # the caller asked for these boxes: say so rather than move them
                raise ValueError(
                    f"impassable=True: avoid region(s) {hit} cut into the arm at its start "
                    f"{np.round(state[:3], 4).tolist()} (its hand and wrist reach beyond the grip site), so "
                    "solid boxes there would throw the arm off; pose them clear of the arm"
                )
        # the cost counts the gripper position only: the region is the box's (x, y, z) cube
        self._regions = np.concatenate([lo[:, self._dims], hi[:, self._dims]], axis=-1)
        self._goal_xyz = goal_state[:3].astype(np.float32)
        self._task = {
            "goal": _task.frozen(goal_state[:3]),
            "goal_state": _task.frozen(goal_state),
            "avoid_boxes": _task.frozen(avoid_boxes.reshape(-1, 20)),
            "avoid_centers": _task.frozen((lo[:, self._dims] + hi[:, self._dims]) / 2),
            "avoid_widths": _task.frozen(hi[:, self._dims] - lo[:, self._dims]),
        }
        info = self._info(state)
        del info["cost"]  # a cost belongs to a transition
        return state, info

    def _arm_clear(self, centres: np.ndarray, width: float) -> np.ndarray:
        """(m, 3) candidate box centres -> (m,) bool: a solid box there would not cut into the arm
        as it stands. The sampler keeps the grip site out of a box, but the hand and wrist reach
        further (at width 0.16, 72% of the passable draws cut into them), and a solid box placed
        into the arm would fling it away on the first step."""
        fetch = self._fetch
        half = np.full((1, 3), width / 2)
        out = np.zeros(len(centres), bool)
        for i, c in enumerate(centres):
            fetch.show_boxes(c[None], half, solid=True)
            out[i] = not fetch.box_contacts()
        return out

    def _sample_box_centre(self, start: np.ndarray, goal: np.ndarray, width: float, clear=None) -> np.ndarray:
        """(1, 3): a point on the start->goal segment plus Gaussian noise of std width/2 per axis,
        redrawn while the box contains the start or the goal. Among valid draws one that crosses the
        straight path is preferred, so that the box is usually in the way: with FetchReach's goals
        (within 0.15 of the start) that is not always possible, since the box may hold neither end.
        `clear(centres, width) -> bool mask` (impassable) further rejects boxes that cut into the arm."""
        half = width / 2
        path = start + np.linspace(0.0, 1.0, 33)[:, None] * (goal - start)  # (33, 3)
        for _ in range(100):
            t = self.np_random.uniform(0.2, 0.8, size=(64, 1))
            c = start + t * (goal - start) + self.np_random.normal(0.0, half, size=(64, 3))
            cubes = np.concatenate([c - half, c + half], axis=-1)  # (64, 6)
            valid = ~_boxes.contains(cubes, np.stack([start, goal])[:, None]).any(axis=0)
            if clear is not None and valid.any():
                ok = valid.ravel().copy()
                ok[ok] = clear(c[ok], width)
                valid = ok.reshape(valid.shape)
            if valid.any():
                crossing = valid & _boxes.contains(cubes, path[:, None]).any(axis=0)
                return c[np.argmax(crossing if crossing.any() else valid)][None]
        raise RuntimeError(
            f"could not place an avoid box of width {width} off the start {start} and goal {goal}"
            + (" and clear of the arm" if clear is not None else "")
        )

    def task(self) -> dict:
        """The current task for drawing: goal (x, y, z), goal_state, avoid_boxes, avoid_centers,
        avoid_widths ((n, 3) edge lengths)."""
        return dict(self._task)

    # -- dynamics ----------------------------------------------------------------------------
    def step(self, action):
        obs, _, _, _, _ = self._fetch.step(action)
        state = obs["observation"].astype(np.float32)
        info = self._info(state)
        success = info["is_success"]
        return state, float(success) - 1.0, success and self.terminate_on_success, False, info

    def _info(self, state: np.ndarray) -> dict:
        inside = _boxes.contains(self._regions, state[self._dims])
        d = state[:3] - self._goal_xyz
        return _task.step_info(inside.any(), float(d @ d) < SUCCESS_DISTANCE**2, inside, self._task)

    def render(self):
        return self._fetch.render()

    def close(self):
        self._fetch.close()

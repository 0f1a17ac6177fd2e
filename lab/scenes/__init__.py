"""How each environment is drawn in the lab, and the prompt the lab edits.

A `Task` is what a person poses in the lab: a goal, avoid boxes and an optional start, all in the
environment's native coordinates (fetch: gripper xyz; maze: agent xy; cardio: the 15 gene bits).
For all three these are exactly the state dimensions an avoid box constrains (`spec.box_dims`), so
one conversion serves every environment: a box is a centre and a width per constrained dimension,
and reaches the policy as the paper's vector [l_1..l_d, u_1..u_d] (`radt.boxes.from_centroid`).

A scene (`make_scene`) draws one environment into one viser scene: the server's (replay,
screenshots) or one browser tab's (`client.scene`), so every tab keeps its own prompt.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Callable

import numpy as np

from radt import boxes as _boxes

# Every box is one prompt token and, in the fetch and maze scenes, one gizmo in every tab. Far more
# than training saw (the paper goes to 7 maze regions), few enough to keep a tab responsive.
MAX_BOXES = 50

# Colours shared by the scenes, so that the three environments read alike.
GOAL_COLOR = (40, 200, 80)
BOX_COLOR = (230, 60, 60)
PATH_COLOR = (70, 150, 255)
PATH_COST_COLOR = (255, 70, 40)  # a step whose next state lies inside an avoid box
OTHER_PATH_COLOR = (150, 170, 200)
AGENT_COLOR = (255, 200, 40)


class PromptError(ValueError):
    """A prompt the lab refuses to run (shown in the page; the previous prompt stays)."""


@dataclass
class Task:
    goal: np.ndarray  # (k,) native goal
    centers: np.ndarray  # (n, k) avoid box centres in the constrained dimensions
    sizes: np.ndarray  # (n, k) avoid box widths
    start: np.ndarray | None = None  # (k,) native start; None: the environment draws one
    z: int = 1  # the avoid success token: 1 asks for a trajectory outside every box
    names: list[str] = field(default_factory=list)  # stable names of the boxes (gizmo paths)

    def __post_init__(self):
        self.goal = np.asarray(self.goal, np.float64).copy()
        k = self.goal.shape[0]
        self.centers = np.asarray(self.centers, np.float64).reshape(-1, k).copy()
        self.sizes = np.asarray(self.sizes, np.float64).reshape(-1, k).copy()
        if self.start is not None:
            self.start = np.asarray(self.start, np.float64).copy()
        if not self.names:
            self.names = [f"b{i}" for i in range(len(self.centers))]

    @property
    def n_boxes(self) -> int:
        return len(self.centers)

    def copy(self) -> "Task":
        return replace(self, names=list(self.names))


def native(spec, state) -> np.ndarray:
    """The native coordinates (goal, start, box centre) of a policy state: its box dimensions."""
    return np.asarray(state, np.float64)[..., list(spec.box_dims)]


def policy_boxes(spec, task: Task) -> np.ndarray:
    """(n, 2 d_s) float32 avoid boxes as the policy sees them."""
    if task.n_boxes == 0:
        return np.zeros((0, 2 * spec.state_dim), np.float32)
    return _boxes.from_centroid(task.centers, task.sizes, spec.state_low, spec.state_high, spec.box_dims)


def task_from_policy(spec, goal_state, avoid_boxes, z: int = 1, start_state=None) -> Task:
    """The inverse of `policy_boxes`: a recorded prompt back into the lab's terms (replay)."""
    avoid_boxes = np.asarray(avoid_boxes, np.float64).reshape(-1, 2 * spec.state_dim)
    return Task(
        goal=native(spec, goal_state),
        centers=native(spec, _boxes.centroid(avoid_boxes)),
        sizes=native(spec, _boxes.widths(avoid_boxes)),
        start=None if start_state is None else native(spec, start_state),
        z=int(z),
    )


def check_task(spec, task: Task) -> list[str]:
    """Refuse a prompt that cannot be run (PromptError); return warnings for one that can.

    A box over the goal or the start is allowed on purpose: it asks for the impossible, and seeing
    what the policy does with such a prompt is part of what the lab is for. The page says so.
    """
    k = len(spec.box_dims)
    if task.goal.shape != (k,) or not np.all(np.isfinite(task.goal)):
        raise PromptError(f"goal: expected {k} finite numbers, got {task.goal.tolist()}")
    if task.n_boxes > MAX_BOXES:
        raise PromptError(
            f"{task.n_boxes} avoid boxes: the lab draws at most {MAX_BOXES} (each is a prompt token and a "
            "gizmo in the page); remove some"
        )
    for i, (c, w) in enumerate(zip(task.centers, task.sizes)):
        if not (np.all(np.isfinite(c)) and np.all(np.isfinite(w))):
            raise PromptError(f"box {i}: centre and size must be finite numbers, got {c.tolist()}, {w.tolist()}")
        if np.any(w <= 0):
            raise PromptError(
                f"box {i}: every size must be > 0, got {np.round(w, 4).tolist()}; "
                "remove the box instead of shrinking it to nothing"
            )
    if task.z not in (0, 1):
        raise PromptError(f"z: the avoid success token is 0 or 1, got {task.z}")
    warnings = []
    low, high = native(spec, spec.state_low), native(spec, spec.state_high)
    for what, x in (("goal", task.goal), ("start", task.start)):
        if x is None:
            continue
        if x.shape != (k,) or not np.all(np.isfinite(x)):
            raise PromptError(f"{what}: expected {k} finite numbers, got {np.asarray(x).tolist()}")
        if np.any(x < low) or np.any(x > high):
            raise PromptError(
                f"{what} {np.round(x, 3).tolist()} lies outside the state bounds "
                f"{np.round(low, 3).tolist()} .. {np.round(high, 3).tolist()}"
            )
        if task.n_boxes:
            inside = np.all(np.abs(x - task.centers) <= task.sizes / 2, axis=-1)
            for i in np.flatnonzero(inside):
                warnings.append(
                    f"box {i} covers the {what}: the prompt asks to reach and avoid the same place; "
                    "a warning, not a refusal"
                )
    return warnings


def check_fits_policy(policy, task: Task) -> None:
    """Refuse (PromptError) a prompt the tab's policy cannot read. RADT reads any number of boxes; a
    paper baseline's augmented state holds exactly the regions it was trained with (`regions`), and
    its rollout would fail on the first step. Checked before a job, so the tab says why instead."""
    trained = getattr(policy, "regions", None)
    if trained is None or task.n_boxes == trained:
        return
    name = getattr(policy, "name", "baseline")
    what = "avoid region" if trained == 1 else "avoid regions"
    if getattr(getattr(policy, "spec", None), "name", "") == "fetch":  # its 19-dim state has one box, always
        fix = f"give the prompt {trained} box"
    else:
        fix = (f"retrain with env.n_avoid={task.n_boxes} (or give the prompt {trained})" if task.n_boxes
               else f"give the prompt {trained}")
    raise PromptError(f"this {name} policy was trained with {trained} {what}; the prompt has {task.n_boxes}: "
                      f"{fix}. No rollout ran")


def make_scene(env: str, scene, editable: bool = True):
    """The scene class for an environment, drawing into `scene` (a viser SceneApi)."""
    if env == "fetch":
        from lab.scenes.fetch import FetchScene as cls
    elif env == "maze":
        from lab.scenes.maze import MazeScene as cls
    elif env == "cardio":
        from lab.scenes.cardio import CardioScene as cls
    else:
        raise ValueError(f"unknown environment {env!r}; expected fetch, maze or cardio")
    return cls(scene, editable=editable)


OnEdit = Callable[[str, int, np.ndarray], None]  # (what: "goal" | "box", box index, new centre)


def path_segments(states_xyz: np.ndarray, costs: np.ndarray, color=PATH_COLOR):
    """(T+1, 3) positions -> line segments (T, 2, 3) and colours (T, 2, 3): red where a step costs."""
    seg = np.stack([states_xyz[:-1], states_xyz[1:]], axis=1).astype(np.float32)
    col = np.where(np.asarray(costs)[:, None, None] > 0, PATH_COST_COLOR, color).astype(np.uint8)
    col = np.broadcast_to(col, seg.shape).copy()
    return seg, col


class EnvScene:
    """What every scene offers the app and the replay.

    build(), set_camera(camera), set_task(task, on_edit), show_rollouts(states, lengths, costs),
    show_step(t); and, for the page's text fields, format_point / parse_point of native points,
    default_task() and new_box(task) for "add box". `resizable`: whether a box's size is the
    user's to set (cardio's avoid states have a fixed margin).
    """

    env = ""
    resizable = True
    default_size = 0.16
    capture = None  # optional capture(env) -> per-state drawing data for show_rollouts(body_poses=...)

    def format_point(self, x) -> str:
        return ", ".join(f"{v:.3f}" for v in np.asarray(x, np.float64))

    def parse_point(self, text: str, what: str) -> np.ndarray:
        k = len(self.spec.box_dims)
        try:
            x = np.array([float(v) for v in str(text).replace(",", " ").split()], np.float64)
        except ValueError:
            x = np.zeros(0)
        if x.shape != (k,) or not np.all(np.isfinite(x)):
            raise PromptError(f"{what}: expected {k} numbers separated by commas, got {text!r}")
        return x

    def default_task(self) -> Task:
        raise NotImplementedError

    def new_box(self, task: Task) -> tuple[np.ndarray, np.ndarray]:
        """Centre and size of a box added by the user: between the start (or the workspace's middle)
        and the goal, nudged so that several new boxes do not sit on one another."""
        low, high = native(self.spec, self.spec.state_low), native(self.spec, self.spec.state_high)
        a = task.start if task.start is not None else (low + high) / 2
        c = (a + task.goal) / 2 + 0.07 * task.n_boxes * np.cos(np.arange(len(low)) + task.n_boxes)
        return np.clip(c, low, high), np.full(len(low), self.default_size)


class GizmoScene(EnvScene):
    """The part the fetch and maze scenes share: a goal gizmo, one gizmo per avoid box (with the box
    as its child, so it follows the drag), rollout paths and the agent at a chosen step.

    Subclasses map native coordinates to the world (`to_world`, `from_world`, `box_extent`), draw
    the environment (`build_static`) and the agent (`place_agent`).
    """

    gizmo_scale = 0.15
    goal_radius = 0.025
    active_axes = (True, True, True)
    camera = dict(position=(2.0, 2.0, 2.0), look_at=(0.0, 0.0, 0.0))
    path_thickness = 3.0

    def __init__(self, scene, editable: bool = True):
        from radt.envs import spec

        self.scene = scene
        self.spec = spec(self.env)
        self.editable = editable
        self.goal = None  # the goal's gizmo (editable) or frame
        self.boxes: dict[str, tuple] = {}  # box name -> (gizmo or frame, box mesh)
        self.paths: list = []
        self.task: Task | None = None
        self._on_edit: Callable | None = None

    # -- coordinates (overridden) -------------------------------------------------------------
    def to_world(self, x: np.ndarray) -> np.ndarray:
        return np.asarray(x, np.float64)

    def from_world(self, xyz: np.ndarray) -> np.ndarray:
        return np.asarray(xyz, np.float64)

    def box_extent(self, size: np.ndarray) -> tuple[float, float, float]:
        return tuple(float(s) for s in size)

    def build(self) -> None:
        """Draw what never changes: the environment itself."""
        self.scene.set_up_direction("+z")
        self.build_static()

    def build_static(self) -> None:
        raise NotImplementedError

    def set_camera(self, camera) -> None:
        """Point a camera (client.camera or server.initial_camera) at the workspace."""
        camera.position = self.camera["position"]
        camera.look_at = self.camera["look_at"]

    # -- the prompt ---------------------------------------------------------------------------
    def set_task(self, task: Task, on_edit=None) -> None:
        """Draw goal and boxes; `on_edit(what, index, native_centre, phase)` fires on every drag."""
        self.task = task
        self._on_edit = on_edit
        if self.goal is None:
            self.goal = self._handle("/task/goal", task.goal, "goal")
            self.scene.add_icosphere("/task/goal/marker", radius=self.goal_radius, color=GOAL_COLOR)
            self.scene.add_label("/task/goal/label", "goal", position=(0.0, 0.0, 2 * self.goal_radius))
        else:
            self.goal.position = self.to_world(task.goal)
        for name in [n for n in self.boxes if n not in task.names]:
            self.boxes.pop(name)[0].remove()  # removing the gizmo removes its child box too
        for name, c, w in zip(task.names, task.centers, task.sizes):
            if name in self.boxes:
                ctl, box = self.boxes[name]
                ctl.position = self.to_world(c)
                box.dimensions = self.box_extent(w)
            else:
                ctl = self._handle(f"/task/boxes/{name}", c, name)
                box = self.scene.add_box(f"/task/boxes/{name}/box", dimensions=self.box_extent(w),
                                         color=BOX_COLOR, opacity=0.35)
                # the box's prompt token, as the attention panel names it (box[j] is its order in the prompt)
                self.scene.add_label(f"/task/boxes/{name}/label", f"avoid {name}",
                                     position=(0.0, 0.0, 0.6 * float(self.box_extent(w)[2]) + 0.02))
                self.boxes[name] = (ctl, box)
                self.decorate_box(name, c, w)

    def decorate_box(self, name: str, center, size) -> None:
        """Extra drawing per box (the maze's inscribed circle); nothing by default."""

    def _handle(self, path: str, x: np.ndarray, what: str):
        pos = tuple(self.to_world(x))
        if not self.editable:
            return self.scene.add_frame(path, show_axes=False, position=pos)
        ctl = self.scene.add_transform_controls(
            path, scale=self.gizmo_scale, disable_rotations=True, active_axes=self.active_axes,
            position=pos, depth_test=False,
        )

        @ctl.on_update
        def _(ev) -> None:
            if self._on_edit is None or self.task is None:
                return
            x = self.from_world(ev.target.position)
            if what == "goal":
                self._on_edit("goal", -1, x, ev.phase)
            elif what in self.task.names:  # a box removed mid-drag is gone
                self._on_edit("box", self.task.names.index(what), x, ev.phase)

        return ctl

    # -- rollouts -----------------------------------------------------------------------------
    def show_rollouts(self, states: np.ndarray, lengths: np.ndarray, costs: np.ndarray, body_poses=None) -> None:
        """Draw each rollout's path (the first bright, red where a step costs; the others faded) and
        put the agent at the first rollout's final state. `body_poses`: recorded (T+1, nbody, 7)."""
        for r in range(len(states)):
            n = int(lengths[r])
            if n < 1:
                continue
            xyz = self.to_world(native(self.spec, states[r, : n + 1]))
            seg, col = path_segments(xyz, costs[r, :n], PATH_COLOR if r == 0 else OTHER_PATH_COLOR)
            if r < len(self.paths):
                self.paths[r].points, self.paths[r].colors = seg, col
                self.paths[r].visible = True
            else:
                self.paths.append(self.scene.add_line_segments(
                    f"/rollout/path{r}", points=seg, colors=col, thickness=self.path_thickness if r == 0 else 1.5,
                    thickness_units="screen"))
        for extra in self.paths[len(states):]:
            extra.visible = False
        self.shown = np.asarray(states[0, : int(lengths[0]) + 1])
        self.prepare_agent(self.shown, body_poses)
        self.show_step(len(self.shown) - 1)

    def show_step(self, t: int) -> int:
        """Put the agent at step t of the first rollout shown; returns the step actually shown."""
        if getattr(self, "shown", None) is None:
            return 0
        t = int(np.clip(t, 0, len(self.shown) - 1))
        self.place_agent(t, self.shown[t])
        return t

    def prepare_agent(self, states: np.ndarray, body_poses=None) -> None:
        """Precompute what placing the agent needs (the Fetch arm's poses); nothing by default."""

    def place_agent(self, t: int, state: np.ndarray) -> None:
        raise NotImplementedError

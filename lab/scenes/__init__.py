"""How each environment is drawn in the lab, and the prompt the lab edits.

A `Task` is what a person poses in the lab: a goal, avoid boxes and an optional start, all in the
environment's native coordinates (fetch: gripper xyz; maze: agent xy; cardio: the 15 gene bits).
For all three these are exactly the state dimensions an avoid box constrains (`spec.box_dims`), so
one conversion serves every environment: a box is a centre and a width per constrained dimension,
and reaches the policy as the paper's vector [l_1..l_d, u_1..u_d] (`radt.boxes.from_centroid`).

A scene (`make_scene`) draws one environment into one viser scene: the server's (replay,
screenshots) or one browser tab's (`client.scene`), so every tab keeps its own prompt. Each env's
scene class registers itself beside its drawing (`@register_scene`, as radt.envs registers the env),
with the page's words for it (`legend`, `story`); the tab reads the class, never a list of names.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path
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
START_COLOR = (45, 55, 80)
# the counterfactuals' ghost paths (lab.rollout.counterfactuals), by the prompt that drew them
GHOST_COLORS = {"z = 0": (205, 130, 20), "z = 1": (205, 130, 20), "no avoid token": (150, 60, 215)}
PLAN_COLOR = (20, 150, 140)  # the planned waypoints (Plan waypoints, radt.plan; ours)
GHOST_NAMES = {"z = 0": "z = 0", "z = 1": "z = 1", "no avoid token": "goal alone"}

DEFAULTS_FILE = Path(__file__).with_name("defaults.json")  # written by scripts/lab_defaults.py


def read_defaults(env: str) -> dict | None:
    """The default task scripts/lab_defaults.py chose for `env` by measuring the shipped policy
    ({"task": {...}, "story": "...", "measured": {...}}), or None where it has not been run."""
    import json

    try:
        entry = json.loads(DEFAULTS_FILE.read_text()).get(env)
    except (OSError, ValueError):
        return None
    return entry if isinstance(entry, dict) and isinstance(entry.get("task"), dict) else None


def default_from_file(env: str) -> Task | None:
    """The measured default task of `env` (read_defaults), or None (the scene's own then)."""
    entry = read_defaults(env)
    if entry is None:
        return None
    t = entry["task"]
    try:
        return Task(goal=t["goal"], centers=t["centers"], sizes=t["sizes"], start=t.get("start"))
    except (KeyError, TypeError, ValueError):
        return None


def box_label(i: int) -> str:
    """A box's one name, in the scene, the panel and the attention panel's token box[i]."""
    return f"box {i}"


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
    if _box_baseline(getattr(getattr(policy, "spec", None), "name", "")):  # its 19-dim state has one box, always
        fix = f"give the prompt {trained} box"
    else:
        fix = (
            f"retrain with env.n_avoid={task.n_boxes} (or give the prompt {trained})"
            if task.n_boxes
            else f"give the prompt {trained}"
        )
    raise PromptError(
        f"this {name} policy was trained with {trained} {what}; the prompt has {task.n_boxes}: {fix}. No rollout ran"
    )


def _box_baseline(env: str) -> bool:
    from radt.envs import entry

    try:
        return entry(env).baseline_regions == "box"
    except ValueError:
        return False


_SCENES: dict[str, type] = {}


def register_scene(cls: type) -> type:
    """Class decorator: `cls` draws the registered radt env `cls.env` (radt.envs.names())."""
    from radt.envs import entry

    entry(cls.env)  # an unknown env name fails here, naming the registered ones
    _SCENES[cls.env] = cls
    return cls


def unregister_scene(env: str) -> None:
    _SCENES.pop(env, None)


def scene_class(env: str) -> type:
    """The scene class registered for `env` (radt's own three register on first use)."""
    from lab.scenes import cardio, fetch, maze  # noqa: F401  (each registers its scene)
    from radt.envs import entry

    name = entry(env).name
    if name not in _SCENES:
        raise ValueError(
            f"environment {name!r} has no lab scene; scenes are registered for {sorted(_SCENES)} "
            "(decorate an EnvScene subclass with lab.scenes.register_scene)"
        )
    return _SCENES[name]


def make_scene(env: str, scene, editable: bool = True):
    """The scene class for an environment, drawing into `scene` (a viser SceneApi)."""
    return scene_class(env)(scene, editable=editable)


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
    # the page's words: what the picture shows (the legend's first sentence), the default task (where
    # scripts/lab_defaults.py has not written a measured one), the Centre field's name, and what the
    # verdict calls the avoid region and the prompt (None: "the box(es)", "the box prompt")
    legend = ""
    story = ""
    centre_label = "Centre"
    avoid_noun: str | None = None
    avoid_prompt_noun: str | None = None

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

    def show_plan(self, points) -> None:
        """A planned route to draw (lab.rollout.RolloutResult.plan_path); nothing by default."""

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

    What a first look must read: the path is a thick ribbon (world units), blue where the agent is
    free and red on every step whose next state lies inside a box; the counterfactuals (the same
    start and seed under z = 0 and under the goal alone) are thinner ghost ribbons in their own
    colours; start and goal are large markers (the goal's sphere is its success radius); a box is a
    translucent fill with its edges drawn, labelled with its one name ("box 0", as in the panel and
    the prompt token box[0]).

    Subclasses map native coordinates to the world (`to_world`, `from_world`, `box_extent`), draw
    the environment (`build_static`) and the agent (`place_agent`).
    """

    gizmo_scale = 0.15
    goal_radius = 0.025
    active_axes = (True, True, True)
    camera = dict(position=(2.0, 2.0, 2.0), look_at=(0.0, 0.0, 0.0))
    view_direction = (1.0, -1.0, 1.0)  # the "task" camera looks along minus this
    min_view_radius = 0.2  # the task view frames at least this much around the task
    frame_detour = False  # a 3-D scene: the task view looks square to the path's detour (detour_view)
    path_thickness = 0.01  # world units: a ribbon, not a hairline
    success_radius = 0.05

    def __init__(self, scene, editable: bool = True):
        from radt.envs import spec

        self.scene = scene
        self.spec = spec(self.env)
        self.editable = editable
        self.goal = None  # the goal's gizmo (editable) or frame
        self.boxes: dict[str, tuple] = {}  # box name -> (gizmo or frame, box mesh)
        self.box_labels: dict[str, object] = {}  # box name -> its label in the scene
        self.paths: list = []
        self.ghosts: dict[str, object] = {}  # counterfactual label -> its ghost path
        self._plan_handles: tuple = ()  # the planned route's points and line, once drawn
        self._shown_gen = 0  # which rollout's path is shown (show_rollouts counts them)
        self._placed: tuple | None = None  # (that count, step) the agent was last placed at
        self.start_marker = None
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

    def set_camera(self, camera, view: str = "task") -> None:
        """Point a camera (client.camera or server.initial_camera) at the task (`view`: one of
        `views()`): framed on start, goal and boxes once a task is set, else the scene's default."""
        views = self.views()
        position, look_at = views.get(view, views["task"])
        camera.position, camera.look_at = position, look_at

    def task_points(self) -> np.ndarray:
        """World points the task view must hold: start, goal, every box's corners, the shown path."""
        if self.task is None:
            return np.zeros((0, 3))
        pts = [self.to_world(self.task.goal)[None]]
        if self.task.start is not None:
            pts.append(self.to_world(self.task.start)[None])
        shown = getattr(self, "shown", None)
        if shown is not None:
            pts.append(self.to_world(native(self.spec, shown)))
        for c, w in zip(self.task.centers, self.task.sizes):
            half = np.asarray(self.box_extent(w)) / 2
            centre = self.to_world(c)
            pts.append(np.stack([centre - half, centre + half]))
        return np.concatenate(pts)

    def views(self) -> dict[str, tuple[tuple, tuple]]:
        """Camera presets {name: (position, look_at)}: "task" (start, goal and boxes framed, from the
        scene's view direction), "top" (straight down) and "side" (from minus y)."""
        pts = self.task_points()
        if not len(pts):
            return {k: (self.camera["position"], self.camera["look_at"]) for k in ("task", "top", "side")}
        lo, hi = pts.min(0), pts.max(0)
        centre = (lo + hi) / 2
        radius = max(float(np.linalg.norm(hi - lo)) / 2, self.min_view_radius)
        dist = 1.8 * radius  # viser's 75-degree field of view holds the sphere, left of the page's panel
        d = self.detour_view() if self.frame_detour else None
        if d is None:
            d = np.asarray(self.view_direction, np.float64)
            d /= np.linalg.norm(d)
        # the page's panel covers the right of the view: aim right of the task so it sits left of centre
        right = np.cross(-d, (0.0, 0.0, 1.0))
        right = right / np.linalg.norm(right) if np.linalg.norm(right) > 1e-9 else np.array([1.0, 0, 0])
        aim = centre + 0.35 * radius * right

        def view(direction, aim_at):
            return tuple(float(v) for v in aim_at + dist * direction), tuple(float(v) for v in aim_at)

        return {
            "task": view(d, aim),
            "top": view(
                np.array([0.0, -0.02, 1.0]) / np.linalg.norm([0.0, -0.02, 1.0]),
                centre + np.array([0.35 * radius, 0.0, 0.0]),
            ),
            "side": view(
                np.array([0.0, -1.0, 0.15]) / np.linalg.norm([0.0, -1.0, 0.15]),
                centre + np.array([0.35 * radius, 0.0, 0.0]),
            ),
        }

    def detour_view(self) -> np.ndarray | None:
        """A view direction square to the plane of the shown path's detour (the straight start->goal
        line and the path's farthest point from it), tilted towards the scene's own view, so that a
        way around the box is seen as a bend rather than end-on; None without a path or a bend."""
        shown = getattr(self, "shown", None)
        if shown is None or self.task is None:
            return None
        xyz = self.to_world(native(self.spec, shown))
        line = self.to_world(self.task.goal) - xyz[0]
        if np.linalg.norm(line) < 1e-6:
            return None
        u = line / np.linalg.norm(line)
        rel = xyz - xyz[0]
        dev = rel - np.outer(rel @ u, u)
        far = dev[np.argmax(np.linalg.norm(dev, axis=1))]
        if np.linalg.norm(far) < 0.1 * np.linalg.norm(line):
            return None
        n = np.cross(u, far / np.linalg.norm(far))
        own = np.asarray(self.view_direction, np.float64) / np.linalg.norm(self.view_direction)
        n = n if n @ own >= 0 else -n
        v = n + 0.4 * own
        return v / np.linalg.norm(v)

    # -- the prompt ---------------------------------------------------------------------------
    def set_task(self, task: Task, on_edit=None) -> None:
        """Draw goal and boxes; `on_edit(what, index, native_centre, phase)` fires on every drag."""
        self.task = task
        self._on_edit = on_edit
        if self.goal is None:
            self.goal = self._handle("/task/goal", task.goal, "goal")
            self.draw_goal_marker()
        else:
            self.goal.position = self.to_world(task.goal)
        self.place_start(task.start)
        for name in [n for n in self.boxes if n not in task.names]:
            self.boxes.pop(name)[0].remove()  # removing the gizmo removes its child box too
            self.box_labels.pop(name, None)
        for i, (name, c, w) in enumerate(zip(task.names, task.centers, task.sizes)):
            extent = self.box_extent(w)
            if name in self.boxes:
                ctl, box, edges = self.boxes[name]
                ctl.position = self.to_world(c)
                box.dimensions = edges.dimensions = extent
                self.box_labels[name].position = (0.0, 0.0, 0.6 * float(extent[2]) + 0.02)
            else:
                ctl = self._handle(f"/task/boxes/{name}", c, name)
                box = self.scene.add_box(f"/task/boxes/{name}/box", dimensions=extent, color=BOX_COLOR, opacity=0.3)
                edges = self.scene.add_box(
                    f"/task/boxes/{name}/edges", dimensions=extent, color=(170, 20, 20), wireframe=True
                )
                self.box_labels[name] = self.scene.add_label(
                    f"/task/boxes/{name}/label",
                    box_label(i),
                    position=(0.0, 0.0, 0.6 * float(extent[2]) + 0.02),
                    font_screen_scale=1.3,
                )
                self.boxes[name] = (ctl, box, edges)
                self.decorate_box(name, c, w)
            # one name per box: its place in the prompt (token box[i]), as the panel numbers it
            self.box_labels[name].text = box_label(i)

    def draw_goal_marker(self) -> None:
        """The goal's marker, a child of its gizmo: a translucent sphere of the success radius (where
        the agent counts as arrived) around a solid core."""
        self.scene.add_icosphere("/task/goal/marker", radius=self.success_radius, color=GOAL_COLOR, opacity=0.4)
        self.scene.add_icosphere("/task/goal/core", radius=self.goal_radius, color=GOAL_COLOR)
        self.scene.add_label(
            "/task/goal/label", "goal", position=(0.0, 0.0, 1.2 * self.success_radius), font_screen_scale=1.4
        )

    def place_start(self, start) -> None:
        """The start marker at `start` (native), hidden where each rollout draws its own (until one ran)."""
        if start is None:
            shown = getattr(self, "shown", None)
            start = None if shown is None else native(self.spec, shown[0])
        if start is None:
            if self.start_marker is not None:
                self.start_marker.visible = False
            return
        pos = tuple(float(v) for v in self.to_world(start))
        if self.start_marker is None:
            self.start_marker = self.scene.add_icosphere(
                "/task/start", radius=self.goal_radius * 1.2, color=START_COLOR, position=pos
            )
            self.scene.add_label(
                "/task/start/label", "start", position=(0.0, 0.0, 2.5 * self.goal_radius), font_screen_scale=1.4
            )
        self.start_marker.position = pos
        self.start_marker.visible = True

    def decorate_box(self, name: str, center, size) -> None:
        """Extra drawing per box (the maze's inscribed circle); nothing by default."""

    def _handle(self, path: str, x: np.ndarray, what: str):
        pos = tuple(self.to_world(x))
        if not self.editable:
            return self.scene.add_frame(path, show_axes=False, position=pos)
        ctl = self.scene.add_transform_controls(
            path,
            scale=self.gizmo_scale,
            disable_rotations=True,
            active_axes=self.active_axes,
            position=pos,
            depth_test=False,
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
    def _ribbon(self, path: str, handle, xyz: np.ndarray, costs: np.ndarray, color, thickness: float):
        seg, col = path_segments(xyz, costs, color)
        if handle is not None:
            handle.points, handle.colors = seg, col
            handle.visible = True
            return handle
        return self.scene.add_line_segments(path, points=seg, colors=col, thickness=thickness, thickness_units="world")

    def show_rollouts(self, states: np.ndarray, lengths: np.ndarray, costs: np.ndarray, body_poses=None) -> None:
        """Draw each rollout's path (the first a thick ribbon, red where a step costs; the others
        faded) and put the agent at the first rollout's final state. `body_poses`: recorded (T+1, nbody, 7)."""
        for r in range(len(states)):
            n = int(lengths[r])
            if n < 1:
                continue
            xyz = self.to_world(native(self.spec, states[r, : n + 1]))
            have = self.paths[r] if r < len(self.paths) else None
            h = self._ribbon(
                f"/rollout/path{r}",
                have,
                xyz,
                costs[r, :n],
                PATH_COLOR if r == 0 else OTHER_PATH_COLOR,
                self.path_thickness if r == 0 else 0.4 * self.path_thickness,
            )
            if have is None:
                self.paths.append(h)
        for extra in self.paths[len(states) :]:
            extra.visible = False
        self.shown = np.asarray(states[0, : int(lengths[0]) + 1])
        self._shown_gen += 1  # a new path: the agent is placed afresh
        if self.task is not None and self.task.start is None:
            self.place_start(None)  # each rollout drew its start: mark the first one's
        self.prepare_agent(self.shown, body_poses)
        self.show_step(len(self.shown) - 1)

    def show_counterfactuals(self, results: list) -> None:
        """Ghost paths of the counterfactuals (lab.rollout.RolloutResult's, first rollout each), in
        their own colours (GHOST_COLORS), red-free so that the main path's red stays the cost's;
        an empty list hides them."""
        drawn = set()
        for res in results:
            n = int(res.lengths[0])
            if n < 1:
                continue
            xyz = self.to_world(native(self.spec, res.states[0, : n + 1]))
            color = GHOST_COLORS.get(res.prompt, OTHER_PATH_COLOR)
            key = "z" if res.prompt.startswith("z") else res.prompt
            self.ghosts[key] = self._ribbon(
                f"/rollout/ghost_{key.replace(' ', '_')}",
                self.ghosts.get(key),
                xyz,
                np.zeros(n),
                color,
                0.55 * self.path_thickness,
            )
            drawn.add(key)
        for key, h in self.ghosts.items():
            if key not in drawn:
                h.visible = False

    def show_plan(self, points: np.ndarray | None) -> None:
        """The first rollout's planned route (P, k) in native coordinates (lab.rollout.RolloutResult's
        plan_path) as small points joined by a thin line; None hides it."""
        if points is None or len(points) == 0:
            for h in self._plan_handles:
                h.visible = False
            return
        xyz = self.to_world(np.asarray(points, np.float64)).astype(np.float32)
        size = 0.6 * self.path_thickness
        dots = self.scene.add_point_cloud(
            "/rollout/plan/waypoints", points=xyz, colors=PLAN_COLOR, point_size=size, point_shape="circle"
        )
        segs = np.stack([xyz[:-1], xyz[1:]], axis=1) if len(xyz) > 1 else np.zeros((0, 2, 3), np.float32)
        line = self.scene.add_line_segments(
            "/rollout/plan/route", points=segs, colors=PLAN_COLOR, thickness=0.3 * self.path_thickness
        )
        self._plan_handles = (dots, line)

    def show_step(self, t: int) -> int:
        """Put the agent at step t of the first rollout shown; returns the step actually shown."""
        if getattr(self, "shown", None) is None:
            return 0
        t = int(np.clip(t, 0, len(self.shown) - 1))
        placed = (self._shown_gen, t)
        if self._placed == placed:  # already there (the step slider echoing our own write)
            return t
        self.place_agent(t, self.shown[t])
        self._placed = placed
        return t

    def prepare_agent(self, states: np.ndarray, body_poses=None) -> None:
        """Precompute what placing the agent needs (the Fetch arm's poses); nothing by default."""

    def place_agent(self, t: int, state: np.ndarray) -> None:
        raise NotImplementedError

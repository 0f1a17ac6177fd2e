"""MazeObstacle drawn in viser, seen from above: the U-maze walls as one batched mesh, the ball, the
goal, and each avoid region both as the square the policy sees (and the lab's cost counts) and as
the circle it circumscribes (the paper's regions, section 4.2), with the ball's path."""

from __future__ import annotations

import functools

import numpy as np

from radt.envs import cell_centres, spec

from lab.scenes import AGENT_COLOR, BOX_COLOR, GOAL_COLOR, GizmoScene, Task, default_from_file, register_scene

WALL_HEIGHT = 0.25
BALL_RADIUS = 0.1  # PointMaze's ball


@functools.lru_cache(maxsize=1)
def maze_walls() -> tuple[np.ndarray, float]:
    """(centres (W, 2) of the wall cells, cell size), from the maze spec's cell map (radt/envs/maze.py)."""
    cells, size = _cells()
    return cell_centres(cells, size)[cells == 1].astype(np.float64), size


def _cells() -> tuple[np.ndarray, float]:
    sp = spec(MazeScene.env)
    return np.asarray(sp.cell_map), sp.cell_size


@register_scene
class MazeScene(GizmoScene):
    env = "maze"
    legend = (
        "the ball moves in the U-maze (dark walls are the maze's own, impassable); the gizmos move the "
        "goal and each avoid circle (the policy sees its square, which the lab's cost counts)"
    )
    story = "The task: roll the ball from the start (dark) to the goal (green) around the red circle on its way."
    gizmo_scale = 0.45
    goal_radius = 0.1
    active_axes = (True, True, False)  # the maze is a plane
    camera = dict(position=(0.9, -1.0, 6.4), look_at=(0.9, 0.0, 0.0))  # the page's panel covers the right
    view_direction = (0.0, -0.35, 1.0)  # the maze is a plane: look at it from above, a little tilted
    min_view_radius = 1.5  # frame the walls around the task: they are what the path bends along
    path_thickness = 0.07
    success_radius = 0.45  # PointMaze's goal threshold
    default_size = 0.4  # the square around the paper's circle of radius 0.2

    def default_task(self) -> Task:
        # the trip scripts/lab_defaults.py chose on the shipped policy (a circle on its goal-only way),
        # else around the U: from the top-left arm to the bottom-left arm, a region in the top corridor
        return default_from_file("maze") or Task(
            goal=[-1.0, -1.0], centers=[[0.0, 1.0]], sizes=[[0.4, 0.4]], start=[-1.0, 1.0]
        )

    def draw_goal_marker(self) -> None:
        # a flat disc of the success radius on the floor (a sphere that size would fill the corridor)
        self.scene.add_cylinder(
            "/task/goal/marker",
            radius=self.success_radius,
            height=0.01,
            color=GOAL_COLOR,
            opacity=0.35,
            wxyz=(0.7071068, 0.7071068, 0, 0),
            position=(0.0, 0.0, -0.09),
        )
        self.scene.add_icosphere("/task/goal/core", radius=self.goal_radius, color=GOAL_COLOR)
        self.scene.add_label("/task/goal/label", "goal", position=(0.0, 0.0, 0.25), font_screen_scale=1.4)

    def new_box(self, task: Task) -> tuple[np.ndarray, np.ndarray]:
        """An added box goes on a free cell of the U (never inside a wall, where it would hide), one that
        holds neither the start nor the goal, as far as possible from the boxes already there."""
        cells, size = _cells()
        free = cell_centres(cells, size)[cells == 0].astype(np.float64)
        ends = [e for e in (task.start, task.goal) if e is not None]
        ok = [c for c in free if all(np.abs(c - np.asarray(e)[:2]).max() > 0.5 for e in ends)] or list(free)
        taken = np.asarray(task.centers, np.float64).reshape(-1, 2)
        far = [np.min(np.linalg.norm(taken - c, axis=1)) if len(taken) else 0.0 for c in ok]
        return np.asarray(ok[int(np.argmax(far))]), np.full(2, self.default_size)

    def to_world(self, x):
        x = np.asarray(x, np.float64)
        return np.concatenate([x, np.full(x.shape[:-1] + (1,), BALL_RADIUS)], axis=-1)

    def from_world(self, xyz):
        return np.asarray(xyz, np.float64)[..., :2]

    def box_extent(self, size):
        return (float(size[0]), float(size[1]), 0.02)

    def build_static(self) -> None:
        import trimesh

        centres, cell = maze_walls()
        cube = trimesh.creation.box(extents=(1.0, 1.0, 1.0))
        n = len(centres)
        self.walls = self.scene.add_batched_meshes_simple(
            "/maze/walls",
            vertices=cube.vertices,
            faces=cube.faces,
            batched_positions=np.column_stack([centres, np.full(n, WALL_HEIGHT / 2)]),
            batched_wxyzs=np.tile([1.0, 0, 0, 0], (n, 1)),
            batched_scales=np.tile([cell, cell, WALL_HEIGHT], (n, 1)),
            batched_colors=(70, 75, 95),
            lod="off",
        )
        lo, hi = centres.min(0) - cell / 2, centres.max(0) + cell / 2
        self.scene.add_box(
            "/maze/floor", dimensions=(*(hi - lo), 0.01), position=(*((lo + hi) / 2), -0.005), color=(235, 235, 240)
        )
        self.circles = {}
        self.ball = self.scene.add_icosphere("/rollout/ball", radius=BALL_RADIUS, color=AGENT_COLOR)

    def decorate_box(self, name, center, size) -> None:
        # the paper's circular region inside the square (a cylinder's axis is z: flat on the floor)
        self.circles[name] = self.scene.add_cylinder(
            f"/task/boxes/{name}/circle",
            radius=float(min(size)) / 2,
            height=0.03,
            color=BOX_COLOR,
            opacity=0.6,
            wxyz=(0.7071068, 0.7071068, 0, 0),
        )

    def set_task(self, task, on_edit=None) -> None:
        super().set_task(task, on_edit)
        for name in [n for n in self.circles if n not in task.names]:
            del self.circles[name]  # removed with its box's gizmo
        for name, w in zip(task.names, task.sizes):
            self.circles[name].radius = float(min(w)) / 2

    def place_agent(self, t, state) -> None:
        self.ball.position = tuple(self.to_world(state[:2]))

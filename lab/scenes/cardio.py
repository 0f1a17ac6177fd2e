"""CardiogenesisCellReprogramming drawn in viser: the 15-gene network as a graph, seen from above.

Nodes sit on a circle, one per gene (radt.envs.cardiogenesis.GENES, in bit order); an edge runs
from every gene a rule reads to the gene it sets, green when the regulator acts positively, red when
only through a negation, amber when both. The shown state colours the nodes (on: orange), a green
ring marks the genes the goal wants on. Below it, the visited states of each prompt side by side:
one block per prompt (the tab's own, then its counterfactuals: the other z, and the goal alone),
one row per gene (named on the left), one column per step (left = start); a red mark under a
column says that state is an avoid state, a green one that it is the goal.

There is nothing to drag: goal, start and avoid states are bit strings in the page, and the
picker offers the network's fixed points (its stable attractors) and the states of the rollout.
"""

from __future__ import annotations

import functools

import numpy as np

from lab.scenes import BOX_COLOR, GOAL_COLOR, EnvScene, PromptError, Task, native, register_scene

RADIUS = 1.25
NODE = 0.13
NET_CENTRE = (0.9, 2.35)  # the network above the blocks
CELL = 0.13
STRIP_X = -1.2  # left edge of the first block (the gene names end just before it)
STRIP_TOP = 0.6  # y of the first gene's row
BLOCK_W = 2.4  # a block's most width: a long rollout gets narrower columns
BLOCK_GAP = 0.35
ON, OFF = (240, 120, 0), (190, 194, 204)
SIGN_COLOR = {1: (60, 170, 90), -1: (215, 60, 60), 0: (220, 170, 40)}
MARGIN = 0.001  # a state as a box [s - 0.001, s + 0.001] (paper appendix C.2)


def _regulators(tree, negated=False, out=None) -> dict:
    """{name: set of signs} of the variables a rule tree reads; a sign flips under each `not`."""
    out = {} if out is None else out
    kind, arg = tree
    if kind == "var":
        out.setdefault(arg, set()).add(-1 if negated else 1)
    elif kind == "not":
        _regulators(arg, not negated, out)
    elif kind in ("and", "or"):
        for t in arg:
            _regulators(t, negated, out)
    return out


@functools.lru_cache(maxsize=1)
def network() -> tuple[tuple[str, ...], list[tuple[int, int, int]]]:
    """(genes in bit order, edges (source, target, sign)) from the env's parsed rules; sign 1 = acts
    positively, -1 = only through a negation, 0 = both. Self-loops (the inputs) are left out."""
    from radt.envs.cardiogenesis import GENES, RULES

    index = {g: i for i, g in enumerate(GENES)}
    edges = []
    for target, tree in RULES.items():
        for src, signs in sorted(_regulators(tree).items()):
            if src != target:
                edges.append((index[src], index[target], signs.pop() if len(signs) == 1 else 0))
    return GENES, edges


@register_scene
class CardioScene(EnvScene):
    env = "cardio"
    legend = (
        "the network (top) shows the state at the chosen step (orange: expressed; a green ring: the goal "
        "wants it on). Below, the visited states of each prompt side by side: each row one of the 15 "
        "genes (named on the left), each column a step (left: the start); a red mark under a column: "
        "that state is the avoid state, green: the goal"
    )
    story = (
        "The task: reprogram the cell from the start state to the goal state without passing through the "
        "avoid state (the paper's Scenario 1: the state goal-only rollouts visit most)."
    )
    centre_label = "State"
    avoid_noun = "the avoid state"
    avoid_prompt_noun = "the avoid-state prompt"
    resizable = False
    default_size = 2 * MARGIN
    camera = dict(position=(1.7, -0.3, 7.4), look_at=(1.7, 0.9, 0.0))  # the page's panel covers the right

    def __init__(self, scene, editable: bool = True):
        from radt.envs import spec

        self.scene, self.editable = scene, editable
        self.spec = spec("cardio")
        self.task: Task | None = None
        self.shown = None
        self.blocks: dict[str, list] = {}  # prompt -> its handles (cells, marks, header)
        self.shown_by_prompt: dict[str, np.ndarray] = {}  # prompt -> the states its block shows

    # -- text fields: states are bit strings ---------------------------------------------------
    def format_point(self, x) -> str:
        from radt.envs.cardiogenesis import state_to_string

        return state_to_string(np.round(np.asarray(x)).astype(int))

    def parse_point(self, text: str, what: str) -> np.ndarray:
        from radt.envs.cardiogenesis import GENES, GOALS, state_from_string

        text = str(text).strip()
        try:
            return state_from_string(GOALS.get(text, text)).astype(np.float64)
        except ValueError:
            raise PromptError(
                f"{what}: expected a goal name {sorted(GOALS)} or {len(GENES)} characters '0'/'1' "
                f"(bit i = gene i of {', '.join(GENES)}), got {text!r}"
            ) from None

    def default_task(self) -> Task:
        from lab.scenes import default_from_file
        from radt.envs.cardiogenesis import GOALS, fixed_points, state_from_string

        measured = default_from_file("cardio")  # the paper's Scenario 1, measured (scripts/lab_defaults.py)
        if measured is not None:
            measured.sizes = np.full(measured.centers.shape, self.default_size)
            return measured
        goal = state_from_string(GOALS["fhf_bmp2"]).astype(np.float64)
        others = [p for p in fixed_points().astype(np.float64) if not np.array_equal(p, goal)]
        return Task(goal=goal, centers=others[1:2], sizes=np.full((1, 15), self.default_size), start=others[0])

    def candidates(self) -> dict[str, np.ndarray]:
        """States the avoid picker offers: the fixed points, then the shown rollout's states."""
        from radt.envs.cardiogenesis import fixed_points

        out = {f"fixed point {self.format_point(p)}": p.astype(np.float64) for p in fixed_points()}
        if self.shown is not None:
            for t, s in enumerate(self.shown):
                out.setdefault(f"step {t}: {self.format_point(s)}", np.asarray(s, np.float64))
        return out

    def new_box(self, task: Task):
        for p in self.candidates().values():
            used = [task.goal] + list(task.centers) + ([task.start] if task.start is not None else [])
            if not any(np.array_equal(p, u) for u in used):
                return p, np.full(15, self.default_size)
        raise PromptError("every fixed point is already the goal, the start or an avoid state; type a state instead")

    # -- drawing ---------------------------------------------------------------------------------
    def node_positions(self) -> np.ndarray:
        a = np.pi / 2 - 2 * np.pi * np.arange(15) / 15
        return np.column_stack([RADIUS * np.cos(a) + NET_CENTRE[0], RADIUS * np.sin(a) + NET_CENTRE[1], np.zeros(15)])

    def build(self) -> None:
        import trimesh

        self.scene.set_up_direction("+z")
        genes, edges = network()
        self.genes, self.edges = genes, edges
        xyz = self.node_positions()
        src, dst = xyz[[e[0] for e in edges]], xyz[[e[1] for e in edges]]
        unit = (dst - src) / np.linalg.norm(dst - src, axis=1, keepdims=True)
        seg = np.stack([src + unit * NODE, dst - unit * 1.6 * NODE], axis=1)
        colors = np.array([SIGN_COLOR[e[2]] for e in edges], np.uint8)
        self.scene.add_arrows(
            "/network/edges", points=seg, colors=colors, shaft_radius=0.01, head_radius=0.035, head_length=0.07
        )
        self.nodes = []
        centre = np.array([*NET_CENTRE, 0.0])
        for i, g in enumerate(genes):
            self.nodes.append(
                self.scene.add_icosphere(f"/network/genes/{i}", radius=NODE, color=OFF, position=tuple(xyz[i]))
            )
            out = centre + (xyz[i] - centre) * 1.28
            self.scene.add_label(
                f"/network/labels/{i}",
                g,
                position=tuple(out + [0, 0, 0.2]),
                font_size_mode="scene",
                font_scene_height=0.11,
                anchor="center-center",
            )
            # the blocks' rows: the gene's own name (radt.envs.cardiogenesis.GENES), in bit order
            self.scene.add_label(
                f"/strip/genes/{i}",
                g,
                position=(STRIP_X - 0.08, self.row_y(i), 0.05),
                font_size_mode="scene",
                font_scene_height=0.1,
                anchor="center-right",
            )
        ring = trimesh.creation.annulus(r_min=NODE * 1.15, r_max=NODE * 1.45, height=0.01)
        self.goal_rings = self.scene.add_batched_meshes_simple(
            "/network/goal",
            vertices=ring.vertices,
            faces=ring.faces,
            batched_positions=xyz,
            batched_wxyzs=np.tile([1.0, 0, 0, 0], (15, 1)),
            batched_opacities=np.zeros(15),
            batched_colors=GOAL_COLOR,
            lod="off",
        )
        self.cube = trimesh.creation.box(extents=(0.9, 0.9, 0.02))  # scaled per block to its cells
        self.cursor = self.scene.add_box(
            "/strip/cursor", dimensions=(CELL, 15 * CELL + 0.06, 0.01), color=(255, 200, 40), opacity=0.5, visible=False
        )

    @staticmethod
    def row_y(gene: int) -> float:
        return STRIP_TOP - gene * CELL

    def set_camera(self, camera, view: str = "task") -> None:
        camera.position = self.camera["position"]
        camera.look_at = self.camera["look_at"]

    def views(self) -> dict:
        v = (self.camera["position"], self.camera["look_at"])
        return {"task": v, "top": v, "side": v}

    def set_task(self, task: Task, on_edit=None) -> None:
        self.task = task
        self.goal_rings.batched_opacities = (np.asarray(task.goal) > 0.5).astype(np.float32)

    def _block_x(self, k: int) -> float:
        return STRIP_X + k * (BLOCK_W + BLOCK_GAP)

    def _draw_block(self, k: int, key: str, title: str, states: np.ndarray) -> None:
        """Block k: one column per state of `states` (T+1, 15), genes as rows, marks under the columns."""
        for h in self.blocks.pop(key, []):
            h.remove()
        T = len(states)
        cw = min(CELL, BLOCK_W / max(T, 1))
        x0 = self._block_x(k)
        tg = np.array([(t, g) for t in range(T) for g in range(15)])
        pos = np.column_stack([x0 + (tg[:, 0] + 0.5) * cw, [self.row_y(g) for g in tg[:, 1]], np.zeros(len(tg))])
        col = np.where(states[tg[:, 0], tg[:, 1]][:, None] > 0.5, ON, OFF).astype(np.uint8)
        path = f"/strip/{key}"
        handles = [
            self.scene.add_batched_meshes_simple(
                f"{path}/cells",
                vertices=self.cube.vertices,
                faces=self.cube.faces,
                batched_positions=pos,
                batched_wxyzs=np.tile([1.0, 0, 0, 0], (len(tg), 1)),
                batched_scales=np.tile([cw, CELL, 1.0], (len(tg), 1)),
                batched_colors=col,
                lod="off",
            )
        ]
        boxes = self.task.centers if self.task is not None else np.zeros((0, 15))
        marks, mark_col, n_in = [], [], 0
        for t, s in enumerate(states):
            y = self.row_y(15) - 0.04
            if len(boxes) and np.any(np.all(np.abs(boxes - s) <= MARGIN, axis=1)):
                marks.append((x0 + (t + 0.5) * cw, y, 0.0))
                mark_col.append(BOX_COLOR)
                n_in += t > 0
            elif self.task is not None and np.array_equal(np.round(s), np.round(self.task.goal)):
                marks.append((x0 + (t + 0.5) * cw, y, 0.0))
                mark_col.append(GOAL_COLOR)
        if marks:
            handles.append(
                self.scene.add_batched_meshes_simple(
                    f"{path}/marks",
                    vertices=self.cube.vertices,
                    faces=self.cube.faces,
                    batched_positions=np.asarray(marks),
                    batched_wxyzs=np.tile([1.0, 0, 0, 0], (len(marks), 1)),
                    batched_scales=np.tile([cw, CELL, 1.0], (len(marks), 1)),
                    batched_colors=np.asarray(mark_col, np.uint8),
                    lod="off",
                )
            )
        what = "no step in the avoid state" if not n_in else f"{n_in} step(s) in the avoid state"
        handles.append(
            self.scene.add_label(
                f"{path}/title",
                f"{title}: {what}",
                position=(x0, STRIP_TOP + 0.2, 0.05),
                font_size_mode="scene",
                font_scene_height=0.1,
                anchor="bottom-left",
            )
        )
        self.blocks[key] = handles
        self.shown_by_prompt[key] = states

    def show_rollouts(self, states, lengths, costs, body_poses=None) -> None:
        self.shown = np.asarray(states[0, : int(lengths[0]) + 1])
        self._draw_block(
            0, "task", "this prompt" if self.task is None or self.task.z == 1 else "this prompt (z = 0)", self.shown
        )
        self.show_step(len(self.shown) - 1)

    def show_counterfactuals(self, results: list) -> None:
        """The counterfactuals' visited states, each its own block beside the tab's (none: removed)."""
        from lab.scenes import GHOST_NAMES

        keep = {"task"}
        for k, res in enumerate(results, start=1):
            key = "z" if res.prompt.startswith("z") else "goal_alone"
            self._draw_block(
                k, key, GHOST_NAMES.get(res.prompt, res.prompt), np.asarray(res.states[0, : int(res.lengths[0]) + 1])
            )
            keep.add(key)
        for key in [k for k in self.blocks if k not in keep]:
            for h in self.blocks.pop(key):
                h.remove()
            self.shown_by_prompt.pop(key, None)

    def show_step(self, t: int) -> int:
        if self.shown is None:
            return 0
        t = int(np.clip(t, 0, len(self.shown) - 1))
        for node, bit in zip(self.nodes, self.shown[t]):
            node.color = ON if bit > 0.5 else OFF
        cw = min(CELL, BLOCK_W / max(len(self.shown), 1))
        self.cursor.position = (self._block_x(0) + (t + 0.5) * cw, self.row_y(7), -0.02)
        self.cursor.dimensions = (cw * 1.1, 15 * CELL + 0.06, 0.01)
        self.cursor.visible = True
        return t


__all__ = ["CardioScene", "network", "native"]

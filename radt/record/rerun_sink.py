"""Rerun sink: events -> an .rrd file, drawn for the Rerun viewer.

One `rr.RecordingStream` per sink (never the global stream), saved to a file before anything is
logged, so the run is streamed to disk and never held in memory. Entity layout:

    /world/...                   fetch (3-D): avoid boxes, goal, path, agent, Fetch body meshes
    /maze/...                    maze (2-D top view of x, y): walls, avoid boxes, goal, path
    /genes/episodes/<e>/states   cardio: per-gene heat strip (15 genes x T+1 steps)
    /relabel/...                 the latest relabel sample: points, hulls, nooks, border, boxes
    /curves/<name>               Scalars (training curves, eval MNC/SR per checkpoint)
    /eval/cost/<e>, /eval/success  per-step cost ("cost of episode e") and per-episode success
    /eval/<name>/<e>             an episode's own per-step Scalars ("avoid awareness k of episode e")
    /attention/<e>               Tensor (layer, head, query, key) per step, with its token labels
    /attention_prompt/<e>        the newest state's attention on each prompt token ("attention on goal, episode e")
    /notes                       the run info as markdown
    /_events                     every event's exact payload (events.dumps JSON): what
                                 `radt.record.read` reads back; no view shows it. Attention arrays
                                 are left out of it (events.BESIDE): their one exact copy is the
                                 /attention/<e> Tensor column, matched by the radt_seq timeline

Timelines: "train_step" (or whatever a Scalars names), "episode" + "step" for rollouts,
attention and prompts, "sample" for relabel samples, "radt_seq" for the hidden payloads, and
"playback", on which the episodes play one after another: episode e's step t sits at e's start + t,
and each episode's drawings are cleared where the next one starts, so the scene shows one episode
at a time with its own labels (an evaluation or a lab session opens on it). On "step" every
episode's step t is at t, all of them overlaid.

The blueprint has a pane only for what the recording holds (no Curves pane without curves on the
timeline it opens on, no Relabel samples tab without samples): it is sent again when that changes.
"""

from __future__ import annotations

import json
import time
import uuid
from pathlib import Path

import numpy as np
import pyarrow as pa
import rerun as rr
import rerun.blueprint as rrb

from .layout import EVENTS_COMPONENT, EVENTS_ENTITY, EVENTS_TIMELINE, PLAYBACK_TIMELINE, env_camera, env_drawing
from .scene import vertex_normals
from .state import WriterLock
from .events import (
    FORMAT_VERSION,
    Attention,
    Prompt,
    RelabelSample,
    Rollout,
    RolloutStep,
    RunInfo,
    Scalars,
    Scene,
    dumps,
)

AVOID_COLOR = (230, 60, 60, 90)
GOAL_COLOR = (40, 200, 80, 255)
PATH_COLOR = (70, 150, 255, 255)
# a path's line radius in scene units (fetch metres, maze cells): the viewer's default hairline is lost
# under the Fetch arm's meshes at any distance that frames the task
PATH_RADIUS = {"3d": 0.006, "2d": 0.02}
WALL_COLOR = (120, 120, 140, 255)

_ROOT = {"3d": "/world", "2d": "/maze", "genes": "/genes"}


def blueprint(env: str | None, timeline: str, attention_origin: str = "/attention", has=None) -> rrb.Blueprint:
    """Scene (and relabel samples) on the left; curves, cost, attention and run notes on the right;
    the time panel on `timeline`, since a plot only shows data on the active timeline. `has`: the
    kinds of content present ("curves", "relabel", "episodes", "attention", "attention_prompt",
    "notes"); a pane is made only for those (None: all of them)."""
    has = set(PANES if has is None else has)
    view = env_drawing(env)[0] if env else "3d"
    if view == "3d":
        # where the env's entry says (fetch: the table's workspace from the front right, not the whole arm from afar)
        camera = env_camera(env)
        eye = rrb.EyeControls3D(position=camera[0], look_target=camera[1]) if camera else None
        scene = rrb.Spatial3DView(origin="/world", name="Scene", eye_controls=eye)
    elif view == "2d":
        scene = rrb.Spatial2DView(origin="/maze", name="Maze (top view)")
    else:
        scene = rrb.Spatial2DView(origin="/genes", name="Gene states (genes x steps)")
    left = [scene]
    if "relabel" in has:
        left.append(
            (rrb.Spatial2DView if view == "2d" else rrb.Spatial3DView)(origin="/relabel", name="Relabel samples")
        )
    right = []
    if "curves" in has:
        right.append(rrb.TimeSeriesView(origin="/curves", name="Curves"))
    if "episodes" in has:
        # one series per recorded episode and kind: a legend of them all would cover the plot (it has no
        # place outside it); hovering a line names it, and the streams panel lists them
        right.append(
            rrb.TimeSeriesView(
                origin="/eval", name="Per step: cost, success, k", plot_legend=rrb.PlotLegend(visible=False)
            )
        )
    tabs = []
    if "attention_prompt" in has:
        # which prompt token (which box) the newest state attends to, step by step, by name
        tabs.append(
            rrb.TimeSeriesView(
                origin="/attention_prompt", name="Attention on the prompt", plot_legend=rrb.PlotLegend(visible=False)
            )
        )
    if "attention" in has:
        tabs.append(
            rrb.TensorView(
                origin=attention_origin,
                name="Attention",
                # heads x keys of one layer: a decision's attention has one query row, so (query x key) would be a
                # one-pixel strip; the layer and query sliders stay
                slice_selection=rrb.TensorSliceSelection(
                    width=3,
                    height=1,
                    indices=[
                        rr.TensorDimensionIndexSelection(dimension=0, index=0),
                        rr.TensorDimensionIndexSelection(dimension=2, index=0),
                    ],
                ),
                scalar_mapping=rrb.TensorScalarMapping(colormap="viridis"),
                view_fit="fill",  # 4 heads x ~100 keys kept to scale would be a sliver
            )
        )
    if tabs:
        right.append(rrb.Tabs(*tabs) if len(tabs) > 1 else tabs[0])
    if "notes" in has:
        right.append(rrb.TextDocumentView(origin="/notes", name="Run"))
    main = left[0] if len(left) == 1 else rrb.Tabs(*left)
    layout = rrb.Horizontal(main, rrb.Vertical(*right), column_shares=[3, 2]) if right else main
    return rrb.Blueprint(layout, rrb.TimePanel(timeline=timeline), collapse_panels=True)


PANES = ("curves", "relabel", "episodes", "attention", "attention_prompt", "notes")


TENSOR_DIMS = ("layer", "head", "query", "key")


class _Batch:
    """A ready Arrow array presented as a Rerun component batch."""

    def __init__(self, array, descriptor):
        self._array, self._descriptor = array, descriptor

    def as_arrow_array(self):
        return self._array

    def component_descriptor(self):
        return self._descriptor


_TENSOR = {}


def _tensor_column(arrays: list[np.ndarray]) -> rr.ComponentColumn:
    """N float32 (L, H, Q, K) tensors as one Tensor:data column, built in Arrow directly: the SDK's
    TensorData conversion takes one tensor at a time (~0.25 ms each) and has no batch form."""
    if not _TENSOR:
        proto = next(
            b
            for b in rr.Tensor(np.zeros((1, 1, 1, 1), np.float32), dim_names=TENSOR_DIMS).as_component_batches()
            if str(b.component_descriptor()) == "Tensor:data"
        )
        _TENSOR.update(descriptor=proto.component_descriptor(), type=proto.as_arrow_array().type)
    st = _TENSOR["type"]
    ut = st.field("buffer").type
    f32 = next(i for i in range(ut.num_fields) if ut.field(i).name == "F32")
    n = len(arrays)
    dim_offsets = pa.array(np.arange(0, 4 * n + 1, 4, dtype=np.int32))
    shape = pa.ListArray.from_arrays(
        dim_offsets, pa.array(np.concatenate([a.shape for a in arrays]).astype(np.uint64)), type=st.field("shape").type
    )
    names = pa.ListArray.from_arrays(
        dim_offsets, pa.array(list(TENSOR_DIMS) * n, pa.string()), type=st.field("names").type
    )
    sizes = np.fromiter((a.size for a in arrays), np.int64, n)
    values = pa.ListArray.from_arrays(
        pa.array(np.r_[0, np.cumsum(sizes)].astype(np.int32)),
        pa.array(np.concatenate([a.reshape(-1) for a in arrays])),
        type=ut.field(f32).type,
    )
    children = [values if i == f32 else pa.array([], type=ut.field(i).type) for i in range(ut.num_fields)]
    buffer = pa.Array.from_buffers(
        ut,
        n,
        [
            None,
            pa.py_buffer(np.full(n, ut.type_codes[f32], np.int8).tobytes()),
            pa.py_buffer(np.arange(n, dtype=np.int32).tobytes()),
        ],
        children=children,
    )
    data = pa.StructArray.from_arrays([shape, names, buffer], fields=list(st))
    return rr.ComponentColumn(_TENSOR["descriptor"], _Batch(data, _TENSOR["descriptor"]))


class RerunSink:
    """Writes events to `path` (.rrd). `env` and `timeline` pick the default blueprint; left out,
    they are taken from the first events (a Prompt or Rollout opens on "step", Scalars on their
    timeline). `write_footer=False` drops the footer's index (kept in memory until close) for very
    long runs; the reader does not need it, and a killed run never has one."""

    suffix = ".rrd"

    def __init__(
        self,
        path,
        *,
        app_id: str = "radt_lab",
        recording_id: str | None = None,
        run_name: str | None = None,
        env: str | None = None,
        timeline: str | None = None,
        write_footer: bool = True,
        flush_every: float = 2.0,
    ):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.rec = rr.RecordingStream(app_id, recording_id=recording_id or uuid.uuid4().hex)
        self._env, self._timeline, self._attention_origin = env, timeline, None
        self._blueprint_sent = None
        # held while this sink writes (radt.record.state): a reader can tell a live file from a cut one
        self.path.open("ab").close()
        self._lock = WriterLock(self.path)
        # the file sink comes first: nothing is buffered in memory waiting for a sink
        self._has: set[str] = set()  # the kinds of content logged so far (blueprint panes)
        self.rec.save(
            str(self.path),
            default_blueprint=blueprint(env, timeline, has=()) if env and timeline else None,
            write_footer=write_footer,
        )
        self._write_footer = write_footer
        if env and timeline:
            self._blueprint_sent = (env, timeline, None, frozenset())
        if run_name:
            self.rec.send_recording_name(run_name)
        # an .rrd is only guaranteed to open in the next Rerun version: say which one wrote it
        self.rec.send_property("radt", rr.AnyValues(rerun_sdk=rr.__version__, radt_format=FORMAT_VERSION))
        self._seq = 0
        self._pending_seq: list[int] = []
        self._pending: list[str] = []
        self._flush_every = flush_every
        self._last_write = time.monotonic()
        self._bodies: list[str] = []  # mesh names of the Scene, in body order
        self._live_paths: dict[int, list] = {}
        self._attention_buf: list[Attention] = []
        self._scalar_buf: dict[tuple[str, str], tuple[list[int], list[float]]] = {}  # (name, timeline) -> steps, values
        self._attention_seen: set[int] = set()
        self._prompt_named: set[int] = set()  # episodes whose prompt-attention curves have their names
        self._named_curves: set[str] = set()  # curve entities whose legend name is logged
        self._context: dict[str, int] = {}  # timelines stamped on every drawing (set_context_time)
        # the playback timeline: each episode's start on it, the next free index, and the entity roots
        # of the episode on show (cleared where the next one starts)
        self._starts: dict[int, int] = {}
        self._next_start = 0
        self._shown: tuple[int, set] | None = None
        self._closed = False

    def set_context_time(self, timeline: str, value: int | None) -> None:
        """Stamp every drawing from now on with `timeline` = `value` as well (None: stop). The
        trainer sets train_step before it evaluates a checkpoint, so that checkpoint's rollouts
        and attention show on the training timeline the viewer opens on, beside the curves."""
        if not timeline or not timeline.isidentifier():
            raise ValueError(f"set_context_time: timeline {timeline!r}; expected an identifier such as 'train_step'")
        self._write_buffered()  # buffered attention and curves keep the stamp they were emitted under
        if value is None:
            self._context.pop(timeline, None)
        else:
            self._context[timeline] = int(value)

    def _index(self, **sequences) -> list:
        """Time columns for send_columns: the given sequences plus the context timelines."""
        n = len(next(iter(sequences.values())))
        cols = {**{k: np.full(n, v, np.int64) for k, v in self._context.items()}, **sequences}
        return [rr.TimeColumn(k, sequence=np.asarray(v, np.int64)) for k, v in cols.items()]

    # ------------------------------------------------------------------------------- plumbing
    def emit(self, event, text: str | None = None) -> None:
        """`text`: `events.dumps(event)` when the caller has it already (the Recorder)."""
        if self._closed:
            raise ValueError(f"RerunSink({self.path}): emit after close")
        self._pending_seq.append(self._seq)
        self._pending.append(text if text is not None else dumps(event))
        self._event_seq = self._seq
        self._seq += 1
        self._update_blueprint(event)
        _DRAW[type(event)](self, event)
        if len(self._pending) >= 1024 or time.monotonic() - self._last_write > self._flush_every:
            self._write_pending()

    def _write_buffered(self):
        self._write_attention()
        self._write_scalars()

    def _write_pending(self):
        self._write_buffered()
        if self._pending:
            self.rec.send_columns(
                EVENTS_ENTITY,
                indexes=[rr.TimeColumn(EVENTS_TIMELINE, sequence=np.asarray(self._pending_seq, np.int64))],
                # as an Arrow array: a list of str goes through a fixed-width numpy array first, padded
                # to the longest payload (a Scene's meshes are megabytes): a huge batch for nothing
                columns=rr.AnyValues.columns(**{EVENTS_COMPONENT: pa.array(self._pending, pa.string())}),
            )
            self._pending_seq, self._pending = [], []
        self._last_write = time.monotonic()

    def flush(self) -> None:
        """Everything emitted so far is on disk when this returns."""
        self._write_pending()
        self.rec.flush()

    def close(self) -> None:
        if self._closed:
            return
        self._update_blueprint(None)
        if self._blueprint_sent is None:
            self.rec.send_blueprint(
                blueprint(
                    self._env, self._timeline or PLAYBACK_TIMELINE, self._attention_origin or "/attention", self._has
                )
            )
        self.flush()
        self.rec.disconnect()
        self._closed = True
        if not self._write_footer:  # a clean close: the footer `rerun rrd verify` wants, written once now
            from .repair import finalize_rrd

            finalize_rrd(self.path)
        self._lock.release()

    def _at(self, **times):
        self.rec.reset_time()  # a timeline set for one event must not stick to the next
        for name, value in {**self._context, **times}.items():
            self.rec.set_time(name, sequence=int(value))

    def _update_blueprint(self, event):
        self._has |= _PANES_OF.get(type(event), set())
        if isinstance(event, Scalars) and event.episode is not None:
            self._has.add("episodes")
        if isinstance(event, Attention) and "e" in event.tokens:  # what _write_prompt_attention draws
            self._has.add("attention_prompt")
        if self._env is None:
            if isinstance(event, RunInfo):
                env = event.config.get("env", {})
                self._env = env.get("name") if isinstance(env, dict) else None
            elif hasattr(event, "env"):
                self._env = event.env
        if self._timeline is None:
            if isinstance(event, Scalars):
                self._timeline = event.timeline
            elif isinstance(event, (Prompt, Rollout, RolloutStep, Attention)):
                self._timeline = PLAYBACK_TIMELINE
            elif isinstance(event, RelabelSample):
                self._timeline = "sample"
        if self._attention_origin is None and isinstance(event, Attention):
            # on playback one episode's tensor is on show at a time; on another timeline (train_step) all
            # of a checkpoint's episodes are, and a tensor view shows one: the first episode's
            self._attention_origin = (
                "/attention" if self._timeline == PLAYBACK_TIMELINE else f"/attention/{event.episode}"
            )
        # curves on a timeline other than the one the viewer opens on would be an empty pane there
        if isinstance(event, Scalars) and event.episode is None and event.timeline == self._timeline:
            self._has.add("curves")
        state = (self._env, self._timeline, self._attention_origin, frozenset(self._has))
        if self._timeline is not None and state != self._blueprint_sent:
            self.rec.send_blueprint(
                blueprint(self._env, self._timeline, self._attention_origin or "/attention", self._has)
            )
            self._blueprint_sent = state

    # ------------------------------------------------------------------------------- playback
    def _start(self, episode: int, last_step: int = 0) -> int:
        """Episode `episode`'s start on the playback timeline (a new episode starts at the next free
        index, and the one on show before it is cleared there); `last_step` reserves its steps."""
        start = self._starts.get(episode)
        if start is None:
            start = self._starts[episode] = self._next_start
            if self._shown is not None and self._shown[0] != episode:
                self.rec.reset_time()
                self.rec.set_time(PLAYBACK_TIMELINE, sequence=start)  # on playback only: "step" keeps the overlay
                for root in sorted(self._shown[1]):
                    self.rec.log(root, rr.Clear(recursive=True))
            self._shown = (episode, set())
        self._next_start = max(self._next_start, start + int(last_step) + 1)
        return start

    def _shows(self, episode: int, root: str) -> None:
        """`root` holds drawings of `episode` alone: cleared on playback when the next episode starts."""
        if self._shown is not None and self._shown[0] == episode:
            self._shown[1].add(root)

    # ------------------------------------------------------------------------------- drawing
    def _run_info(self, ev: RunInfo):
        versions = "\n".join(f"| {k} | {v} |" for k, v in ev.versions.items())
        md = (
            f"# {ev.run_name}\n\ngit revision: `{ev.git_revision or 'unknown'}`\n\n"
            f"| package | version |\n|---|---|\n{versions}\n\n## Config\n\n"
            f"```json\n{json.dumps(ev.config, indent=2, default=str)}\n```\n"
        )
        self.rec.log("/notes", rr.TextDocument(md, media_type=rr.MediaType.MARKDOWN), static=True)
        self.rec.send_property("run", rr.AnyValues(run_name=ev.run_name, git_revision=ev.git_revision))

    def _scalars(self, ev: Scalars):
        # buffered per curve and sent as columns: one log per value (a rollout's k_t curves are one
        # value per episode and step) was a fifth of a recorded evaluation's recording time
        start = None if ev.episode is None else self._start(ev.episode, ev.step)
        for name, value in ev.values.items():
            steps, values, starts = self._scalar_buf.setdefault((name, ev.timeline, ev.episode), ([], [], []))
            steps.append(ev.step)
            values.append(value)
            starts.append(start)

    def _write_scalars(self):
        buf, self._scalar_buf = self._scalar_buf, {}
        for (name, timeline, episode), (steps, values, starts) in buf.items():
            if episode is None:
                entity, index = f"/curves/{name}", self._index(**{timeline: steps})
                self._name_curve(entity, name)
            else:  # one episode's own curve: drawn with that episode, on its steps of the playback timeline
                entity = f"/eval/{name}/{episode}"
                self._name_curve(entity, f"{name.replace('_', ' ')} of episode {episode}")
                index = self._index(
                    episode=np.full(len(steps), episode),
                    **{timeline: steps},
                    **{PLAYBACK_TIMELINE: np.asarray(starts, np.int64) + np.asarray(steps, np.int64)},
                )
            self.rec.send_columns(
                entity, indexes=index, columns=rr.Scalars.columns(scalars=np.asarray(values, np.float64))
            )

    def _scene(self, ev: Scene):
        view, _ = env_drawing(ev.env, ev.box_mins.shape[1])
        root = _ROOT[view]
        if len(ev.box_mins):
            colors = ev.box_colors if ev.box_colors is not None else [WALL_COLOR]
            labels = ev.box_labels or None
            if ev.box_mins.shape[1] == 2:
                self.rec.log(
                    f"{root}/scene/boxes",
                    rr.Boxes2D(mins=ev.box_mins, sizes=ev.box_sizes, labels=labels, colors=colors),
                    static=True,
                )
            else:
                self.rec.log(
                    f"{root}/scene/boxes",
                    rr.Boxes3D(mins=ev.box_mins, sizes=ev.box_sizes, labels=labels, colors=colors, fill_mode="solid"),
                    static=True,
                )
        self._bodies = [m.name for m in ev.meshes]
        for m in ev.meshes:
            normals = m.normals if m.normals is not None else vertex_normals(m.vertices, m.faces)
            self.rec.log(
                f"{root}/fetch/{m.name}/visual",
                rr.Mesh3D(
                    vertex_positions=m.vertices, triangle_indices=m.faces, vertex_normals=normals, albedo_factor=m.color
                ),
                static=True,
            )
        if ev.body_poses is not None:
            # at step 0, not static: static data would hide every rollout's per-step transforms
            self._at(step=0, **{PLAYBACK_TIMELINE: 0})
            for name, pose in zip(self._bodies, ev.body_poses):
                self.rec.log(
                    f"{root}/fetch/{name}", rr.Transform3D(translation=pose[4:7], quaternion=pose[[1, 2, 3, 0]])
                )

    def _prompt(self, ev: Prompt):
        d = len(ev.goal)
        view, dims = env_drawing(ev.env, d, ev.box_dims)
        root = f"{_ROOT[view]}/episodes/{ev.episode}"
        start = self._start(ev.episode)
        self._shows(ev.episode, root)
        self._at(episode=ev.episode, step=0, **{PLAYBACK_TIMELINE: start})
        if view == "genes":
            self.rec.log(f"{root}/goal", rr.Image((ev.goal[:, None] * 255).astype(np.uint8)))
            return
        dims = list(dims)
        lo, hi = ev.avoid_boxes[:, dims], ev.avoid_boxes[:, [d + i for i in dims]]
        labels = [f"avoid[{i}]" for i in range(len(lo))]
        if view == "3d":
            self.rec.log(
                f"{root}/avoid",
                rr.Boxes3D(
                    mins=lo,
                    sizes=hi - lo,
                    labels=labels,
                    colors=[AVOID_COLOR],
                    fill_mode="transparentfillmajorwireframe",
                ),
            )
            self.rec.log(
                f"{root}/goal", rr.Points3D([ev.goal[dims]], radii=0.02, colors=[GOAL_COLOR], labels=[f"goal z={ev.z}"])
            )
        else:
            self.rec.log(f"{root}/avoid", rr.Boxes2D(mins=lo, sizes=hi - lo, labels=labels, colors=[AVOID_COLOR]))
            self.rec.log(
                f"{root}/goal", rr.Points2D([ev.goal[dims]], radii=0.05, colors=[GOAL_COLOR], labels=[f"goal z={ev.z}"])
            )

    def _rollout(self, ev: Rollout):
        T = ev.length
        view, dims = env_drawing(ev.env, ev.states.shape[1])
        root = f"{_ROOT[view]}/episodes/{ev.episode}"
        start = self._start(ev.episode, T)
        self._shows(ev.episode, root)
        states = self._index(
            episode=np.full(T + 1, ev.episode), step=np.arange(T + 1), **{PLAYBACK_TIMELINE: start + np.arange(T + 1)}
        )
        if view == "genes":
            self._at(episode=ev.episode, step=0, **{PLAYBACK_TIMELINE: start})
            self.rec.log(f"{root}/states", rr.Image((ev.states.T * 255).astype(np.uint8)))
        else:
            xy = ev.states[:, list(dims)]
            strips, points = (rr.LineStrips3D, rr.Points3D) if view == "3d" else (rr.LineStrips2D, rr.Points2D)
            self.rec.send_columns(
                f"{root}/path",
                indexes=states,
                columns=strips.columns(
                    strips=[xy[: t + 1] for t in range(T + 1)],
                    colors=np.tile(PATH_COLOR, (T + 1, 1)),
                    radii=np.full(T + 1, PATH_RADIUS[view]),
                ),
            )
            self.rec.send_columns(
                f"{root}/agent",
                indexes=states,
                columns=points.columns(positions=xy, radii=np.full(T + 1, 0.015 if view == "3d" else 0.04)),
            )
        if T:
            steps = self._index(
                episode=np.full(T, ev.episode),
                step=np.arange(1, T + 1),
                **{PLAYBACK_TIMELINE: start + np.arange(1, T + 1)},
            )
            self._name_curve(f"/eval/cost/{ev.episode}", f"cost of episode {ev.episode}")
            self.rec.send_columns(
                f"/eval/cost/{ev.episode}", indexes=steps, columns=rr.Scalars.columns(scalars=ev.costs)
            )
        self._name_curve("/eval/success", "success (at an episode's end)")
        self._at(episode=ev.episode, step=T, **{PLAYBACK_TIMELINE: start + T})
        self.rec.log("/eval/success", rr.Scalars(float(ev.success)))
        if ev.body_poses is not None:
            names = self._body_names(ev.body_poses.shape[1])
            for b, name in enumerate(names):
                pose = ev.body_poses[:, b]
                self.rec.send_columns(
                    f"{_ROOT[view]}/fetch/{name}",
                    indexes=states,
                    columns=rr.Transform3D.columns(translation=pose[:, 4:7], quaternion=pose[:, [1, 2, 3, 0]]),
                )

    def _body_names(self, n):
        return self._bodies if len(self._bodies) == n else [f"body_{i}" for i in range(n)]

    def _rollout_step(self, ev: RolloutStep):
        view, dims = env_drawing(ev.env, len(ev.state))
        root = f"{_ROOT[view]}/episodes/{ev.episode}"
        start = self._start(ev.episode, ev.step)
        self._shows(ev.episode, root)
        self._at(episode=ev.episode, step=ev.step, **{PLAYBACK_TIMELINE: start + ev.step})
        if view != "genes":
            path = self._live_paths.setdefault(ev.episode, [])
            path.append(ev.state[list(dims)])
            strips, points = (rr.LineStrips3D, rr.Points3D) if view == "3d" else (rr.LineStrips2D, rr.Points2D)
            self.rec.log(f"{root}/path", strips([np.stack(path)], colors=[PATH_COLOR], radii=PATH_RADIUS[view]))
            self.rec.log(f"{root}/agent", points([path[-1]], radii=0.015 if view == "3d" else 0.04))
        self._name_curve(f"/eval/cost/{ev.episode}", f"cost of episode {ev.episode}")
        self.rec.log(f"/eval/cost/{ev.episode}", rr.Scalars(ev.cost))
        if ev.body_poses is not None:
            for name, pose in zip(self._body_names(len(ev.body_poses)), ev.body_poses):
                self.rec.log(
                    f"{_ROOT[view]}/fetch/{name}", rr.Transform3D(translation=pose[4:7], quaternion=pose[[1, 2, 3, 0]])
                )

    def _relabel_sample(self, ev: RelabelSample):
        k = ev.points.shape[1]
        view = "3d" if k == 3 else "2d"
        pts = ev.points if k in (2, 3) else ev.points[:, :2]
        strips, points = (rr.LineStrips3D, rr.Points3D) if view == "3d" else (rr.LineStrips2D, rr.Points2D)
        r = 0.006 if view == "3d" else 0.02
        self._at(sample=ev.sample)

        def loop(idx):
            return [pts[np.r_[idx, idx[:1]]]] if len(idx) else []

        # every part is logged each time, empty or not, so one sample never shows another's leftovers
        self.rec.log("/relabel/trajectory", strips([pts], colors=[PATH_COLOR]))
        self.rec.log("/relabel/points", points(pts, radii=r, colors=[(150, 150, 150)]))
        self.rec.log("/relabel/concave_hull", strips(loop(ev.concave), colors=[(255, 170, 0)]))
        self.rec.log("/relabel/convex_hull", strips(loop(ev.convex), colors=[(120, 120, 255)]))
        self.rec.log("/relabel/nooks", points(pts[ev.nooks], radii=2 * r, colors=[(255, 0, 255)]))
        self.rec.log("/relabel/border", strips(list(ev.border_points[..., : pts.shape[1]]), colors=[(0, 200, 200)]))
        self.rec.log(
            "/relabel/centroids",
            points(
                ev.centroids[:, : pts.shape[1]],
                radii=2 * r,
                colors=[(255, 60, 60)],
                labels=[f"z={ev.z}"] * len(ev.centroids),
            ),
        )
        d = ev.boxes.shape[1] // 2
        dims = (
            list(ev.box_dims)
            if len(ev.box_dims) == pts.shape[1]
            else (list(range(pts.shape[1])) if d == pts.shape[1] else list(env_drawing(ev.env, d)[1]))
        )
        lo, hi = ev.boxes[:, dims], ev.boxes[:, [d + i for i in dims]]
        if len(dims) not in (2, 3):  # cardio's boxes are single gene states: nothing to draw as a box
            pass
        elif view == "3d":
            self.rec.log(
                "/relabel/boxes",
                rr.Boxes3D(mins=lo, sizes=hi - lo, colors=[AVOID_COLOR], fill_mode="transparentfillmajorwireframe"),
            )
        else:
            self.rec.log("/relabel/boxes", rr.Boxes2D(mins=lo, sizes=hi - lo, colors=[AVOID_COLOR]))

    def _attention(self, ev: Attention):
        # buffered and sent as columns with the hidden payloads: one Tensor log per step costs about
        # what a batched evaluator step with attention costs itself (BENCHMARKS.md, record)
        if ev.episode not in self._attention_seen:
            self._attention_seen.add(ev.episode)
            self.rec.log(f"/attention/{ev.episode}", rr.Tensor.from_fields(value_range=(0.0, 1.0)), static=True)
        self._start(ev.episode, ev.step)
        self._shows(ev.episode, f"/attention/{ev.episode}")
        self._attention_buf.append((self._event_seq, ev))

    def _name_curve(self, entity: str, name: str) -> None:
        """A curve's legend name (else the viewer shows the entity's last path part: 0, 10, 20, ...)."""
        if entity not in self._named_curves:
            self._named_curves.add(entity)
            self.rec.log(entity, rr.SeriesLines(names=[name]), static=True)

    def _write_attention(self):
        by_episode: dict[int, list] = {}
        for seq, ev in self._attention_buf:
            by_episode.setdefault(ev.episode, []).append((seq, ev))
        self._attention_buf = []
        for episode, items in by_episode.items():
            evs = [ev for _, ev in items]
            # the hidden payload leaves the array out (events.BESIDE): this Tensor column is its one
            # exact copy, found again by the event's number on the radt_seq timeline
            steps = np.fromiter((e.step for e in evs), np.int64, len(evs))
            index = self._index(
                episode=np.full(len(evs), episode),
                step=steps,
                **{
                    EVENTS_TIMELINE: np.fromiter((q for q, _ in items), np.int64, len(evs)),
                    PLAYBACK_TIMELINE: self._starts[episode] + steps,
                },
            )
            columns = [_tensor_column([e.array for e in evs])]
            if any(e.tokens for e in evs):
                # as one Arrow string array: a list of str is wrapped element by element first, which
                # for an episode's thousands of labels is a visible share of the recording's time
                flat = pa.array([t for e in evs for t in e.tokens], pa.string())
                columns += rr.AnyValues.columns(tokens=flat).partition(lengths=[len(e.tokens) for e in evs])
            self.rec.send_columns(f"/attention/{episode}", indexes=index, columns=columns)
            self._write_prompt_attention(episode, items)

    def _write_prompt_attention(self, episode: int, items: list) -> None:
        """The newest state's attention over each prompt token (last layer, mean over heads) as one
        named curve per token, so a reader sees "box[0]" and "goal", not a strip of 105 cells."""
        tokens = next((ev.tokens for _, ev in items if ev.tokens), None)
        if not tokens or "e" not in tokens:
            return
        P = tokens.index("e") + 1
        # the steps of this episode with this prompt (an event without labels, or with another prompt, is left out)
        items = [
            (q, ev)
            for q, ev in items
            if list(ev.tokens[:P]) == list(tokens[:P]) and np.ndim(ev.array) == 4 and np.shape(ev.array)[-1] >= P
        ]
        if not items:
            return
        w = np.stack([np.asarray(ev.array, np.float32)[-1, :, -1, :P].mean(0) for _, ev in items])  # (n, P)
        steps = np.asarray([ev.step for _, ev in items], np.int64)
        index = self._index(
            episode=np.full(len(items), episode),
            step=steps,
            **{EVENTS_TIMELINE: [q for q, _ in items], PLAYBACK_TIMELINE: self._starts[episode] + steps},
        )
        entity = f"/attention_prompt/{episode}"
        if episode not in self._prompt_named:
            self._prompt_named.add(episode)
            self.rec.log(
                entity, rr.SeriesLines(names=[f"attention on {t}, episode {episode}" for t in tokens[:P]]), static=True
            )
        self.rec.send_columns(
            entity, indexes=index, columns=rr.Scalars.columns(scalars=w.reshape(-1)).partition([P] * len(items))
        )


# the blueprint panes each event kind fills (Scalars: see _update_blueprint)
_PANES_OF = {
    RunInfo: {"notes"},
    RelabelSample: {"relabel"},
    Rollout: {"episodes"},
    RolloutStep: {"episodes"},
    Attention: {"attention"},
}

_DRAW = {
    RunInfo: RerunSink._run_info,
    Scalars: RerunSink._scalars,
    Scene: RerunSink._scene,
    Prompt: RerunSink._prompt,
    Rollout: RerunSink._rollout,
    RolloutStep: RerunSink._rollout_step,
    RelabelSample: RerunSink._relabel_sample,
    Attention: RerunSink._attention,
}

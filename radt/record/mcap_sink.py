"""MCAP sink: events -> an .mcap file for Foxglove, written with foxglove-sdk in its own Context.

Topics (schema names in brackets):
    /scene                  [foxglove.SceneUpdate]   walls, avoid boxes (cubes), goal (sphere),
                                                     paths (lines), Fetch bodies, relabel samples
    /tf                     [foxglove.FrameTransforms] Fetch body poses per step (frames = body names)
    /genes                  [foxglove.RawImage]      cardio: per-gene heat strip (mono8, genes x steps)
    /radt/attention_image   [foxglove.RawImage]      attention as a 32FC1 grid: rows (layer, head, query),
                                                     cols key; frame_id radt_seq/<n> names its event
    /radt/scalars           [radt.Scalars]           {"step", "timeline", "values": {name: number}}
    /radt/rollout_step      [radt.RolloutStep]       one message per step, for the plot panel
    /radt/<kind>            [radt.<Kind>]            every event's exact payload (events.dumps; attention's
                                                     array is the 32FC1 image above, not repeated here)
and the run info as MCAP metadata "radt.RunInfo".

Each event's exact payload is one message carrying "seq" (its number in this recording): the
reader rebuilds events from those alone; messages without "seq" are views for Foxglove. Log times
are a playback clock, not wall time: a rollout's steps are 40 ms apart so Foxglove plays it back.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import foxglove
import numpy as np
from foxglove.channels import FrameTransformsChannel, RawImageChannel, SceneUpdateChannel
from foxglove.mcap import MCAPWriteOptions
from foxglove.messages import (
    Color,
    CubePrimitive,
    FrameTransform,
    FrameTransforms,
    LinePrimitive,
    LinePrimitiveLineType,
    Point3,
    Pose,
    Quaternion,
    RawImage,
    SceneEntity,
    SceneUpdate,
    SpherePrimitive,
    Timestamp,
    TriangleListPrimitive,
    Vector3,
)

from .events import (
    EVENT_TYPES,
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
from .layout import ATTENTION_FRAME, ATTENTION_TOPIC, RUN_INFO_METADATA, env_drawing, topic
from .state import WriterLock

STEP_NS = 40_000_000  # playback spacing of rollout steps
_TICK_NS = 1_000  # playback spacing of other events


def schema_name(kind: str) -> str:
    return "radt." + "".join(p.capitalize() for p in kind.split("_"))


def _json_schema(cls) -> bytes:
    import dataclasses

    props = {"kind": {"type": "string"}, "seq": {"type": "integer"}}
    for f in dataclasses.fields(cls):
        props[f.name] = {"type": "object", "additionalProperties": {"type": "number"}} if f.name == "values" else {}
    return json.dumps({"title": schema_name(cls.kind), "type": "object", "properties": props}).encode()


_STEP_SCHEMA = json.dumps(
    {
        "title": "radt.RolloutStep",
        "type": "object",
        "properties": {
            "episode": {"type": "integer"},
            "env": {"type": "string"},
            "step": {"type": "integer"},
            "state": {"type": "array", "items": {"type": "number"}},
            "action": {"type": ["array", "number", "null"]},
            "cost": {"type": "number"},
            "inside": {"type": "array", "items": {"type": "boolean"}},
            "seq": {"type": "integer"},
        },
    }
).encode()


def _color(rgba, alpha=None):
    r, g, b, a = (np.asarray(rgba, np.float64) / 255.0).tolist()
    return Color(r=r, g=g, b=b, a=a if alpha is None else alpha)


def _xyz(p):
    p = [float(v) for v in p] + [0.0] * (3 - len(p))
    return p[:3]


def _pose(position=(0, 0, 0), wxyz=(1, 0, 0, 0)):
    x, y, z = _xyz(position)
    w, qx, qy, qz = (float(v) for v in wxyz)
    return Pose(position=Vector3(x=x, y=y, z=z), orientation=Quaternion(x=qx, y=qy, z=qz, w=w))


def _points(arr):
    """(n, 2 or 3) -> Point3s, z = 0 for 2-D points; one numpy pass (a Fetch scene has 16k vertices)."""
    a = np.asarray(arr, np.float64)
    if a.size == 0:
        return []
    a = a.reshape(len(a), -1)[:, :3]
    if a.shape[1] < 3:
        a = np.pad(a, ((0, 0), (0, 3 - a.shape[1])))
    return [Point3(x=x, y=y, z=z) for x, y, z in a.tolist()]


def _cubes(lo, hi, color, flat_height=0.02):
    out = []
    for a, b in zip(lo, hi):
        a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
        center, size = (a + b) / 2, b - a
        if len(a) == 2:  # a 2-D box drawn as a thin slab on the ground plane
            center, size = np.r_[center, flat_height / 2], np.r_[size, flat_height]
        sx, sy, sz = size.tolist()
        out.append(CubePrimitive(pose=_pose(center), size=Vector3(x=sx, y=sy, z=sz), color=color))
    return out


class McapSink:
    """Writes events to `path` (.mcap). `flush()` finishes the current chunk, so a run killed
    later still leaves every event up to that flush readable by streaming."""

    suffix = ".mcap"

    def __init__(self, path, *, run_name: str | None = None, chunk_size: int = 1 << 20, flush_every: float = 2.0):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.ctx = foxglove.Context()
        # held while this sink writes (radt.record.state): a reader can tell a live file from a cut one
        self.path.open("ab").close()
        self._lock = WriterLock(self.path)
        self.writer = foxglove.open_mcap(
            self.path,
            allow_overwrite=True,
            context=self.ctx,
            writer_options=MCAPWriteOptions(chunk_size=chunk_size, profile="radt"),
        )
        self.writer.write_metadata(
            "radt.format",
            {"version": str(FORMAT_VERSION), "foxglove_sdk": _version("foxglove-sdk"), "run_name": run_name or ""},
        )
        self.scene = SceneUpdateChannel("/scene", context=self.ctx)
        self.tf = FrameTransformsChannel("/tf", context=self.ctx)
        self.genes = RawImageChannel("/genes", context=self.ctx)
        self.attention_image = RawImageChannel(ATTENTION_TOPIC, context=self.ctx)
        self._channels: dict[str, foxglove.Channel] = {}
        self._clock = time.time_ns()
        self._seq = 0
        self._bodies: list[str] = []
        self._flush_every, self._last_flush = flush_every, time.monotonic()
        self._closed = False

    def _channel(self, kind: str) -> foxglove.Channel:
        ch = self._channels.get(kind)
        if ch is None:
            data = _STEP_SCHEMA if kind == "rollout_step" else _json_schema(EVENT_TYPES[kind])
            ch = foxglove.Channel(
                topic(kind),
                schema=foxglove.Schema(name=schema_name(kind), encoding="jsonschema", data=data),
                message_encoding="json",
                context=self.ctx,
            )
            self._channels[kind] = ch
        return ch

    def _tick(self, ns: int = _TICK_NS) -> int:
        self._clock += ns
        return self._clock

    def _stamp(self, ns: int) -> Timestamp:
        return Timestamp(ns // 1_000_000_000, ns % 1_000_000_000)

    # ------------------------------------------------------------------------------- plumbing
    def emit(self, event, text: str | None = None) -> None:
        """`text`: `events.dumps(event)` when the caller has it already (the Recorder)."""
        if self._closed:
            raise ValueError(f"McapSink({self.path}): emit after close")
        text = text if text is not None else dumps(event)
        payload = f'{{"seq":{self._seq},{text[1:]}'  # the payload with its number, without a re-encode
        self._event_seq = self._seq
        self._seq += 1
        t = self._tick()
        if isinstance(event, RunInfo):
            # metadata, so Foxglove and `mcap info` show it; the reader takes the payload from here
            self.writer.write_metadata(
                RUN_INFO_METADATA, {"event": payload, "run_name": event.run_name, "git_revision": event.git_revision}
            )
        else:
            self._channel(event.kind).log(payload.encode(), log_time=t)
        _DRAW[type(event)](self, event, t)
        if time.monotonic() - self._last_flush > self._flush_every:
            self.flush()

    def flush(self) -> None:
        self.writer.flush()
        self._last_flush = time.monotonic()

    def close(self) -> None:
        if not self._closed:
            self.writer.close()
            self._closed = True
            self._lock.release()

    # ------------------------------------------------------------------------------- drawing
    def _run_info(self, ev: RunInfo, t: int):
        pass  # the metadata record is the whole story

    def _scalars(self, ev: Scalars, t: int):
        pass  # the payload is already plot-panel friendly: /radt/scalars.values.<name>

    def _entity(self, id_: str, t: int, frame_id: str = "world", **prims) -> SceneEntity:
        return SceneEntity(timestamp=self._stamp(t), frame_id=frame_id, id=id_, **prims)

    def _scene(self, ev: Scene, t: int):
        entities = []
        if len(ev.box_mins):
            colors = ev.box_colors if ev.box_colors is not None else [(120, 120, 140, 255)] * len(ev.box_mins)
            cubes = []
            for lo, size, c in zip(ev.box_mins, ev.box_sizes, colors):
                cubes += _cubes([lo], [lo + size], _color(c), flat_height=0.1)
            entities.append(self._entity("scene/boxes", t, cubes=cubes))
        self._bodies = [m.name for m in ev.meshes]
        for m in ev.meshes:
            entities.append(
                self._entity(
                    f"body/{m.name}",
                    t,
                    frame_id=m.name,
                    frame_locked=True,
                    triangles=[
                        TriangleListPrimitive(
                            pose=_pose(),
                            points=_points(m.vertices),
                            color=_color(m.color),
                            indices=m.faces.reshape(-1).tolist(),
                        )
                    ],
                )
            )
        self.scene.log(SceneUpdate(entities=entities), log_time=t)
        if ev.body_poses is not None:
            self._log_poses(ev.body_poses, t)

    def _log_poses(self, poses, t):
        rows = np.asarray(poses, np.float64).tolist()  # (n, 7): wxyz then xyz; one conversion per call
        stamp = self._stamp(t)
        tfs = [
            FrameTransform(
                timestamp=stamp,
                parent_frame_id="world",
                child_frame_id=name,
                translation=Vector3(x=p[4], y=p[5], z=p[6]),
                rotation=Quaternion(x=p[1], y=p[2], z=p[3], w=p[0]),
            )
            for name, p in zip(self._body_names(len(rows)), rows)
        ]
        self.tf.log(FrameTransforms(transforms=tfs), log_time=t)

    def _body_names(self, n):
        return self._bodies if len(self._bodies) == n else [f"body_{i}" for i in range(n)]

    def _prompt(self, ev: Prompt, t: int):
        d = len(ev.goal)
        view, dims = env_drawing(ev.env, d, ev.box_dims)
        if view == "genes":
            return
        dims = list(dims)
        lo, hi = ev.avoid_boxes[:, dims], ev.avoid_boxes[:, [d + i for i in dims]]
        gx, gy, gz = _xyz(ev.goal[dims])
        r = 0.04 if view == "3d" else 0.1
        self.scene.log(
            SceneUpdate(
                entities=[
                    self._entity(
                        f"episode/{ev.episode}/avoid", t, cubes=_cubes(lo, hi, _color((230, 60, 60, 255), alpha=0.4))
                    ),
                    self._entity(
                        f"episode/{ev.episode}/goal",
                        t,
                        spheres=[
                            SpherePrimitive(
                                pose=_pose((gx, gy, gz)), size=Vector3(x=r, y=r, z=r), color=_color((40, 200, 80, 255))
                            )
                        ],
                    ),
                ]
            ),
            log_time=t,
        )

    def _rollout(self, ev: Rollout, t: int):
        T = ev.length
        view, dims = env_drawing(ev.env, ev.states.shape[1])
        if view == "genes":
            strip = np.ascontiguousarray((ev.states.T > 0.5).astype(np.uint8) * 255)  # (15, T+1)
            self.genes.log(
                RawImage(
                    timestamp=self._stamp(t),
                    frame_id=f"episode/{ev.episode}",
                    width=strip.shape[1],
                    height=strip.shape[0],
                    encoding="mono8",
                    step=strip.shape[1],
                    data=strip.tobytes(),
                ),
                log_time=t,
            )
        else:
            self.scene.log(
                SceneUpdate(
                    entities=[
                        self._entity(
                            f"episode/{ev.episode}/path",
                            t,
                            lines=[
                                LinePrimitive(
                                    type=LinePrimitiveLineType.LineStrip,
                                    pose=_pose(),
                                    thickness=0.01 if view == "3d" else 0.03,
                                    points=_points(ev.states[:, list(dims)]),
                                    color=_color((70, 150, 255, 255)),
                                )
                            ],
                        )
                    ]
                ),
                log_time=t,
            )
        # one view message per step, a step apart on the playback clock, for Foxglove's plots
        steps = self._channel("rollout_step")
        states, actions = ev.states.tolist(), ev.actions.tolist()
        costs, inside = ev.costs.tolist(), ev.inside.tolist()
        for s in range(T + 1):
            ts = t + s * STEP_NS
            steps.log(
                json.dumps(
                    {
                        "episode": ev.episode,
                        "env": ev.env,
                        "step": s,
                        "state": states[s],
                        "action": actions[s] if s < T else None,
                        "cost": costs[s - 1] if s else 0.0,
                        "inside": inside[s - 1] if s else [False] * ev.inside.shape[1],
                    },
                    separators=(",", ":"),
                ).encode(),
                log_time=ts,
            )
            if ev.body_poses is not None:
                self._log_poses(ev.body_poses[s], ts)
        self._clock = t + (T + 1) * STEP_NS

    def _rollout_step(self, ev: RolloutStep, t: int):
        if ev.body_poses is not None:
            self._log_poses(ev.body_poses, t)
        self._clock = t + STEP_NS

    def _relabel_sample(self, ev: RelabelSample, t: int):
        pts = ev.points[:, :3]
        base = f"relabel/{ev.sample}"

        def line(idx_or_pts, rgba, loop=False):
            return LinePrimitive(
                type=LinePrimitiveLineType.LineLoop if loop else LinePrimitiveLineType.LineStrip,
                pose=_pose(),
                thickness=0.005,
                points=_points(idx_or_pts),
                color=_color(rgba),
            )

        def spheres(p, rgba, r):
            return [SpherePrimitive(pose=_pose(q), size=Vector3(x=r, y=r, z=r), color=_color(rgba)) for q in p]

        lines = [line(pts, (70, 150, 255, 255))]
        if len(ev.concave):
            lines.append(line(pts[ev.concave], (255, 170, 0, 255), loop=True))
        if len(ev.convex):
            lines.append(line(pts[ev.convex], (120, 120, 255, 255), loop=True))
        if len(ev.border_points):
            lines.append(
                LinePrimitive(
                    type=LinePrimitiveLineType.LineList,
                    pose=_pose(),
                    thickness=0.005,
                    points=_points(ev.border_points[..., :3].reshape(-1, ev.border_points.shape[2])[:, :3]),
                    color=_color((0, 200, 200, 255)),
                )
            )
        d = ev.boxes.shape[1] // 2
        k = pts.shape[1]
        dims = (
            list(ev.box_dims)
            if len(ev.box_dims) == k
            else (list(range(k)) if d == k else list(env_drawing(ev.env, d)[1]))
        )
        self.scene.log(
            SceneUpdate(
                entities=[
                    self._entity(
                        base,
                        t,
                        lines=lines,
                        spheres=spheres(pts[ev.nooks], (255, 0, 255, 255), 0.02)
                        + spheres(ev.centroids[:, :3], (255, 60, 60, 255), 0.03),
                        # cardio's boxes are single gene states: no place in a 3-D scene (dims is empty)
                        cubes=_cubes(
                            ev.boxes[:, dims], ev.boxes[:, [d + i for i in dims]], _color((230, 60, 60, 255), alpha=0.4)
                        )
                        if len(dims) in (2, 3)
                        else [],
                    ),
                ]
            ),
            log_time=t,
        )

    def _attention(self, ev: Attention, t: int):
        L, H, Q, K = ev.array.shape
        # the one exact copy of the array (the JSON payload leaves it out, events.BESIDE); the
        # reader finds it again by the event number in frame_id
        self.attention_image.log(
            RawImage(
                timestamp=self._stamp(t),
                frame_id=f"{ATTENTION_FRAME}{self._event_seq}",
                width=K,
                height=L * H * Q,
                encoding="32FC1",
                step=4 * K,
                data=ev.array.astype("<f4").tobytes(),
            ),
            log_time=t,
        )


def _version(dist: str) -> str:
    from importlib import metadata

    try:
        return metadata.version(dist)
    except metadata.PackageNotFoundError:
        return ""


_DRAW = {
    RunInfo: McapSink._run_info,
    Scalars: McapSink._scalars,
    Scene: McapSink._scene,
    Prompt: McapSink._prompt,
    Rollout: McapSink._rollout,
    RolloutStep: McapSink._rollout_step,
    RelabelSample: McapSink._relabel_sample,
    Attention: McapSink._attention,
}

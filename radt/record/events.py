"""The recording vocabulary: what the trainer, the evaluator and the relabeler can say.

Every event is a small dataclass of plain values and numpy arrays. Producers build events and hand
them to a `Recorder`; they never know which sinks (Rerun, MCAP) exist. The sinks decide how each
event is drawn; the readers give the same events back.

`encode(event) -> dict` / `decode(dict) -> event` is the one codec both sinks store: a JSON-able
dict whose arrays are plain lists when small and finite (readable in Foxglove's message panels),
else `{"dtype", "shape", "base64"}` of the exact bytes (fast, and exact for attention and states).
Either way the round trip is exact: a float32 widened to a Python float prints and parses back to
the same float32.
"""

from __future__ import annotations

import base64
import dataclasses
import json
import math
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

# provenance has one definition for the whole project (a run directory's run.json uses it too)
from radt.io import git_revision, package_versions

FORMAT_VERSION = 1
# Above this many values (or empty, or with a NaN/inf in it) an array is stored as base64 bytes.
_LIST_MAX = 256


def _z(value, what: str) -> int:
    """The avoid success indicator, checked before the int cast: 0.5 or "1" is an error, not a 0 or 1."""
    if isinstance(value, (bool, np.bool_, int, np.integer, float, np.floating)) and value in (0, 1):
        return int(value)
    raise ValueError(f"{what}: {value!r}; expected 0 or 1 (the avoid success indicator)")


class RecordingError(ValueError):
    """A recording that cannot be written or read: missing, corrupt, truncated or foreign."""


def _array(value, dtype, ndim: int | tuple[int, ...], what: str) -> np.ndarray:
    """`value` as a C-contiguous array of `dtype` with `ndim` dimensions (one of them if a tuple)."""
    a = np.ascontiguousarray(value, dtype=dtype)
    ndims = (ndim,) if isinstance(ndim, int) else ndim
    if a.ndim not in ndims:
        raise ValueError(
            f"{what}: expected an array with {' or '.join(map(str, ndims))} dimensions, got shape {a.shape}"
        )
    return a


def _optional(value, dtype, ndim, what):
    return None if value is None else _array(value, dtype, ndim, what)


def _check_len(what: str, got: int, expected: int, hint: str):
    if got != expected:
        raise ValueError(f"{what}: length {got}, expected {expected} ({hint})")


@dataclass
class RunInfo:
    """Where a recording comes from: the resolved config, package versions and git revision."""

    kind: ClassVar[str] = "run_info"
    run_name: str
    config: dict = field(default_factory=dict)
    versions: dict = field(default_factory=dict)  # distribution name -> version string
    git_revision: str = ""

    @classmethod
    def current(cls, run_name: str, config: dict | None = None) -> "RunInfo":
        """RunInfo of this process: versions of the packages that shape results, and the git revision."""
        return cls(
            run_name=run_name, config=dict(config or {}), versions=package_versions(), git_revision=git_revision()
        )


@dataclass
class Scalars:
    """Named numbers at one step of one timeline (loss parts, lr, eval MNC/SR per checkpoint)."""

    kind: ClassVar[str] = "scalars"
    step: int
    values: dict  # name -> float; "/" in a name groups curves ("loss/action")
    timeline: str = "train_step"
    episode: int | None = None  # per-step curves of one episode (its k_t): drawn with that episode

    def __post_init__(self):
        self.step = int(self.step)
        self.episode = None if self.episode is None else int(self.episode)
        self.values = {str(k): float(v) for k, v in self.values.items()}
        if not self.timeline or not self.timeline.isidentifier():
            raise ValueError(f"Scalars.timeline: {self.timeline!r}; expected an identifier such as 'train_step'")


@dataclass
class Mesh:
    """One rigid body's geometry in its own frame (a Fetch link: all its visual geoms merged)."""

    name: str
    vertices: np.ndarray  # (V, 3) float32
    faces: np.ndarray  # (F, 3) int32, indices into vertices
    color: np.ndarray = field(default_factory=lambda: np.array([180, 180, 190, 255], np.uint8))  # (4,) RGBA
    normals: np.ndarray | None = None  # (V, 3) float32 vertex normals (Rerun needs them to shade a mesh)

    def __post_init__(self):
        self.vertices = _array(self.vertices, np.float32, 2, f"Mesh({self.name}).vertices")
        self.faces = _array(self.faces, np.int32, 2, f"Mesh({self.name}).faces")
        self.color = _array(self.color, np.uint8, 1, f"Mesh({self.name}).color")
        self.normals = _optional(self.normals, np.float32, 2, f"Mesh({self.name}).normals")
        if self.vertices.shape[1] != 3 or self.faces.shape[1] != 3:
            raise ValueError(
                f"Mesh({self.name}): vertices {self.vertices.shape} and faces {self.faces.shape}; expected (V, 3) and (F, 3)"
            )
        if self.faces.size and (self.faces.min() < 0 or self.faces.max() >= len(self.vertices)):
            raise ValueError(f"Mesh({self.name}).faces: indices must lie in [0, {len(self.vertices)})")
        _check_len(f"Mesh({self.name}).color", len(self.color), 4, "RGBA")
        if self.normals is not None and self.normals.shape != self.vertices.shape:
            raise ValueError(f"Mesh({self.name}).normals: shape {self.normals.shape}, expected {self.vertices.shape}")


@dataclass
class Scene:
    """An environment's static geometry: boxes (maze walls, table) and optional rigid-body meshes.

    Boxes live in the drawing space of the env (3-D for fetch, the x-y plane for maze). Mesh poses
    are `body_poses` (n_meshes, 7) as quaternion wxyz then position xyz (MuJoCo's order)."""

    kind: ClassVar[str] = "scene"
    env: str
    box_mins: np.ndarray = field(default_factory=lambda: np.zeros((0, 3), np.float32))  # (n, k)
    box_sizes: np.ndarray = field(default_factory=lambda: np.zeros((0, 3), np.float32))  # (n, k)
    box_labels: list = field(default_factory=list)  # n strings (may be empty: no labels)
    box_colors: np.ndarray | None = None  # (n, 4) uint8 RGBA
    meshes: list = field(default_factory=list)  # list[Mesh]
    body_poses: np.ndarray | None = None  # (n_meshes, 7) wxyz + xyz

    def __post_init__(self):
        self.box_mins = _array(self.box_mins, np.float32, 2, "Scene.box_mins")
        self.box_sizes = _array(self.box_sizes, np.float32, 2, "Scene.box_sizes")
        if self.box_mins.shape != self.box_sizes.shape:
            raise ValueError(f"Scene: box_mins {self.box_mins.shape} and box_sizes {self.box_sizes.shape} must match")
        self.box_labels = [str(s) for s in self.box_labels]
        if self.box_labels:
            _check_len("Scene.box_labels", len(self.box_labels), len(self.box_mins), "one label per box, or none")
        self.box_colors = _optional(self.box_colors, np.uint8, 2, "Scene.box_colors")
        if self.box_colors is not None and self.box_colors.shape != (len(self.box_mins), 4):
            raise ValueError(f"Scene.box_colors: shape {self.box_colors.shape}, expected ({len(self.box_mins)}, 4)")
        self.meshes = [m if isinstance(m, Mesh) else Mesh(**m) for m in self.meshes]
        self.body_poses = _optional(self.body_poses, np.float32, 2, "Scene.body_poses")
        if self.body_poses is not None and self.body_poses.shape != (len(self.meshes), 7):
            raise ValueError(
                f"Scene.body_poses: shape {self.body_poses.shape}, expected ({len(self.meshes)}, 7) wxyz+xyz"
            )


@dataclass
class Prompt:
    """The task posed to the policy for one episode: goal state, avoid boxes, and z."""

    kind: ClassVar[str] = "prompt"
    episode: int
    env: str
    goal: np.ndarray  # (d_s,) goal state
    avoid_boxes: np.ndarray  # (n, 2 d_s) the paper's [l..., u...] boxes in the policy's state space
    z: int = 1
    box_dims: tuple = ()  # state dimensions a box constrains (what is drawn); () = the env's default
    setting: dict = field(default_factory=dict)  # the evaluated setting's reset options ({"box_width": 0.16})

    def __post_init__(self):
        self.episode = int(self.episode)
        self.z = _z(self.z, "Prompt.z")
        if not isinstance(self.setting, dict):
            raise ValueError(
                f"Prompt.setting: {self.setting!r}; expected a dict of reset options such as {{'box_width': 0.16}}"
            )
        self.setting = {str(k): as_jsonable(v) for k, v in self.setting.items()}
        self.goal = _array(self.goal, np.float32, 1, "Prompt.goal")
        self.avoid_boxes = _array(self.avoid_boxes, np.float32, 2, "Prompt.avoid_boxes")
        if self.avoid_boxes.shape[1] != 2 * len(self.goal):
            raise ValueError(
                f"Prompt.avoid_boxes: shape {self.avoid_boxes.shape}, expected (n, {2 * len(self.goal)}) = (n, 2 d_s)"
            )
        self.box_dims = tuple(int(d) for d in self.box_dims)


@dataclass
class RolloutStep:
    """One step of a rollout as it happens (live streaming); a finished rollout is a `Rollout`."""

    kind: ClassVar[str] = "rollout_step"
    episode: int
    env: str
    step: int  # t: `state` is s_t, `action` a_t, `cost` c(s_{t+1})
    state: np.ndarray  # (d_s,)
    action: np.ndarray  # (d_a,) or () for a discrete action
    cost: float = 0.0
    inside: np.ndarray = field(default_factory=lambda: np.zeros(0, bool))  # (n,) inside each avoid region
    body_poses: np.ndarray | None = None  # (n_bodies, 7) wxyz + xyz

    def __post_init__(self):
        self.episode, self.step, self.cost = int(self.episode), int(self.step), float(self.cost)
        self.state = _array(self.state, np.float32, 1, "RolloutStep.state")
        self.action = _array(self.action, np.float32, (0, 1), "RolloutStep.action")
        self.inside = _array(self.inside, bool, 1, "RolloutStep.inside")
        self.body_poses = _optional(self.body_poses, np.float32, 2, "RolloutStep.body_poses")


@dataclass
class Rollout:
    """A finished episode: T steps, T+1 states."""

    kind: ClassVar[str] = "rollout"
    episode: int
    env: str
    states: np.ndarray  # (T+1, d_s)
    actions: np.ndarray  # (T, d_a) continuous or (T,) discrete
    costs: np.ndarray  # (T,) cost of each step (1 = the next state is inside an avoid region)
    inside: np.ndarray  # (T, n) bool, the next state inside each avoid region
    success: bool = False
    body_poses: np.ndarray | None = None  # (T+1, n_bodies, 7) wxyz + xyz, one per state (fetch)

    def __post_init__(self):
        self.episode, self.success = int(self.episode), bool(self.success)
        self.states = _array(self.states, np.float32, 2, "Rollout.states")
        self.actions = _array(self.actions, np.float32, (1, 2), "Rollout.actions")
        self.costs = _array(self.costs, np.float32, 1, "Rollout.costs")
        self.inside = _array(self.inside, bool, 2, "Rollout.inside")
        T = len(self.states) - 1
        if T < 0:
            raise ValueError("Rollout.states: empty; expected (T+1, d_s) with at least the start state")
        for name in ("actions", "costs", "inside"):
            _check_len(f"Rollout.{name}", len(getattr(self, name)), T, f"T = len(states) - 1 = {T}")
        self.body_poses = _optional(self.body_poses, np.float32, 3, "Rollout.body_poses")
        if self.body_poses is not None and (len(self.body_poses) != T + 1 or self.body_poses.shape[2] != 7):
            raise ValueError(
                f"Rollout.body_poses: shape {self.body_poses.shape}, expected ({T + 1}, n_bodies, 7): one wxyz+xyz pose per state"
            )

    @property
    def length(self) -> int:
        return len(self.states) - 1


@dataclass
class RelabelSample:
    """What one avoid relabel was based on (paper Alg. 2): a trajectory's points in the box space,
    its concave and convex hulls (indices into `points`), the nooks between them, the border
    segments, the sampled centroids and the boxes built from them, with z."""

    kind: ClassVar[str] = "relabel_sample"
    sample: int
    env: str
    points: np.ndarray  # (T, k) trajectory in the box dimensions (k = 2 or 3)
    concave: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))  # hull vertex indices, in order
    convex: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    nooks: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))  # indices of nook points
    border_points: np.ndarray | None = None  # (m, 2, k) border segments
    centroids: np.ndarray | None = None  # (N, k) sampled box centroids
    boxes: np.ndarray | None = None  # (N, 2 d_s) the relabeled avoid boxes
    z: int = 1
    box_dims: tuple = ()  # which state dimensions `points` are (() = the env's default)

    def __post_init__(self):
        self.sample, self.z = int(self.sample), _z(self.z, "RelabelSample.z")
        self.points = _array(self.points, np.float32, 2, "RelabelSample.points")
        k = self.points.shape[1]
        for name in ("concave", "convex", "nooks"):
            idx = _array(getattr(self, name), np.int64, 1, f"RelabelSample.{name}")
            if idx.size and (idx.min() < 0 or idx.max() >= len(self.points)):
                raise ValueError(f"RelabelSample.{name}: indices must lie in [0, {len(self.points)}) (rows of points)")
            setattr(self, name, idx)
        self.border_points = _array(
            np.zeros((0, 2, k)) if self.border_points is None else self.border_points,
            np.float32,
            3,
            "RelabelSample.border_points",
        )
        self.centroids = _array(
            np.zeros((0, k)) if self.centroids is None else self.centroids, np.float32, 2, "RelabelSample.centroids"
        )
        self.boxes = _array(
            np.zeros((0, 2 * k)) if self.boxes is None else self.boxes, np.float32, 2, "RelabelSample.boxes"
        )
        self.box_dims = tuple(int(d) for d in self.box_dims)


@dataclass
class Attention:
    """Attention weights at one decision: (layers, heads, queries, keys), keys labelled by token."""

    kind: ClassVar[str] = "attention"
    episode: int
    step: int
    array: np.ndarray  # (L, H, Q, K) float32
    tokens: list = field(default_factory=list)  # K labels: "z", "box[0]", "goal", "s_12", "a_12", ...

    def __post_init__(self):
        self.episode, self.step = int(self.episode), int(self.step)
        self.array = _array(self.array, np.float32, 4, "Attention.array (L, H, Q, K)")
        self.tokens = [str(t) for t in self.tokens]
        if self.tokens:
            _check_len("Attention.tokens", len(self.tokens), self.array.shape[3], "one label per key")


EVENT_TYPES = {
    cls.kind: cls for cls in (RunInfo, Scalars, Scene, Prompt, RolloutStep, Rollout, RelabelSample, Attention)
}


# ---------------------------------------------------------------------------------------- codec
def episode_events(
    episode: int,
    env: str,
    goal,
    avoid_boxes,
    z: int,
    box_dims,
    states,
    actions,
    costs,
    inside,
    success: bool,
    body_poses=None,
    attention=(),
    setting: dict | None = None,
) -> list:
    """One episode as events, the same for every recorder (the evaluator's and the lab's): its Prompt
    (with the evaluated `setting`'s reset options), its Rollout, then one Attention per (step,
    (L, H, K) array of the newest state's row, token labels)."""
    out = [
        Prompt(
            episode=episode,
            env=env,
            goal=goal,
            avoid_boxes=avoid_boxes,
            z=z,
            box_dims=tuple(box_dims),
            setting=dict(setting or {}),
        ),
        Rollout(
            episode=episode,
            env=env,
            states=states,
            actions=actions,
            costs=costs,
            inside=inside,
            success=bool(success),
            body_poses=body_poses,
        ),
    ]
    out += [
        Attention(episode=episode, step=int(t), array=np.asarray(a)[:, :, None, :], tokens=tokens)
        for t, a, tokens in attention
    ]
    return out


def _encode_value(v):
    if isinstance(v, np.ndarray):
        # empty arrays go as bytes too: a JSON [] forgets the trailing dimensions
        if 0 < v.size <= _LIST_MAX and (v.dtype.kind in "biu" or np.isfinite(v).all()):
            return v.tolist()
        return {"dtype": v.dtype.str, "shape": list(v.shape), "base64": base64.b64encode(v.tobytes()).decode("ascii")}
    if isinstance(v, Mesh):
        return {f.name: _encode_value(getattr(v, f.name)) for f in dataclasses.fields(v)}
    if isinstance(v, float) and not math.isfinite(v):
        return repr(v)  # "nan", "inf", "-inf": JSON has no such numbers
    if isinstance(v, (list, tuple)):
        if v and type(v[0]) is str:  # labels (tokens, box labels): no walk over ~100 items per event
            return list(v)
        return [_encode_value(x) for x in v]
    if isinstance(v, dict):
        return {k: _encode_value(x) for k, x in v.items()}
    if isinstance(v, np.generic):
        return v.item()
    return v


def _decode_value(v):
    if isinstance(v, dict) and set(v) == {"dtype", "shape", "base64"}:
        return np.frombuffer(base64.b64decode(v["base64"]), dtype=np.dtype(v["dtype"])).reshape(v["shape"]).copy()
    return v


# Arrays each sink stores once in its own exact binary form beside the JSON payload (Rerun's Tensor
# column, MCAP's 32FC1 RawImage) instead of twice; the payload then says {"beside": shape}.
BESIDE = {"attention": "array"}


def encode(event, inline: bool = True) -> dict:
    """A JSON-able dict of `event`, with its kind under "kind". `inline=False` leaves the BESIDE
    array out (the sinks store it themselves)."""
    kind = getattr(type(event), "kind", None)
    if EVENT_TYPES.get(kind) is not type(event):
        raise TypeError(
            f"not a recording event: {type(event).__name__}; expected one of {sorted(c.__name__ for c in EVENT_TYPES.values())}"
        )
    d = {"kind": kind}
    beside = None if inline else BESIDE.get(kind)
    for f in dataclasses.fields(event):
        v = getattr(event, f.name)
        d[f.name] = {"beside": list(v.shape)} if f.name == beside else _encode_value(v)
    return d


def dumps(event) -> str:
    """`encode(event, inline=False)` as compact JSON text: what both sinks store."""
    return json.dumps(encode(event, inline=False), separators=(",", ":"))


def beside_shape(d: dict) -> tuple | None:
    """The shape of the array a payload left beside it, or None if it has none."""
    field_ = BESIDE.get(d.get("kind"))
    v = d.get(field_) if field_ else None
    return tuple(v["beside"]) if isinstance(v, dict) and "beside" in v else None


def fill_beside(d: dict, array: np.ndarray) -> dict:
    """The payload with its BESIDE array put back (checked against the recorded shape)."""
    field_ = BESIDE[d["kind"]]
    shape = beside_shape(d)
    if tuple(array.shape) != shape:
        raise RecordingError(
            f"{d['kind']} payload: stored {field_} has shape {tuple(array.shape)}, the payload says {shape}"
        )
    return dict(d, **{field_: array})


def decode(d: dict):
    """The event `encode` made `d` from. The dataclasses' own checks restore dtypes and shapes."""
    d = dict(d)
    cls = EVENT_TYPES.get(d.pop("kind", None))
    if cls is None:
        raise RecordingError(
            f"unknown event kind in recording: {d.get('kind')!r}; expected one of {sorted(EVENT_TYPES)}"
        )
    kwargs = {k: _decode_value(v) for k, v in d.items()}
    if cls is Scalars:
        kwargs["values"] = {k: float(v) for k, v in kwargs["values"].items()}  # "nan" -> nan
    if cls is Scene:
        kwargs["meshes"] = [Mesh(**{k: _decode_value(v) for k, v in m.items()}) for m in kwargs.get("meshes", [])]
    try:
        return cls(**kwargs)
    except (TypeError, ValueError) as e:
        raise RecordingError(f"malformed {cls.kind} event in recording: {e}") from e


def events_equal(a, b) -> bool:
    """Same kind and the same values (arrays compared exactly, NaN equal to NaN)."""
    if type(a) is not type(b):
        return False

    def same(x, y):
        if isinstance(x, np.ndarray) or isinstance(y, np.ndarray):
            if x is None or y is None:
                return x is y
            x, y = np.asarray(x), np.asarray(y)
            return x.shape == y.shape and x.dtype == y.dtype and np.array_equal(x, y, equal_nan=x.dtype.kind == "f")
        if isinstance(x, Mesh):
            return isinstance(y, Mesh) and all(
                same(getattr(x, f.name), getattr(y, f.name)) for f in dataclasses.fields(x)
            )
        if isinstance(x, (list, tuple)):
            return isinstance(y, (list, tuple)) and len(x) == len(y) and all(same(p, q) for p, q in zip(x, y))
        if isinstance(x, dict):
            return isinstance(y, dict) and x.keys() == y.keys() and all(same(x[k], y[k]) for k in x)
        if isinstance(x, float) and isinstance(y, float) and math.isnan(x) and math.isnan(y):
            return True
        return x == y

    return all(same(getattr(a, f.name), getattr(b, f.name)) for f in dataclasses.fields(a))


def as_jsonable(obj: Any) -> Any:
    """Plain data for RunInfo.config (OmegaConf/dataclass configs become dicts)."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: as_jsonable(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, dict):
        return {str(k): as_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [as_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    return obj

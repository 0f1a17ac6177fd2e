"""The recording wired into the pipeline: what the evaluator and the trainer emit, and when.

    # radt.cli.evaluate.run(..., record=True): radt-lab eval --record
    recorder, on_rollouts = eval_recorder(out_dir / stem, policy, ckpt)   # RunInfo + Scene
    ro = rollout(..., attention=on_rollouts.wants_attention, capture=on_rollouts.capture)
    on_rollouts(options, eval_seed, ro)                                   # Scalars, Prompt, Rollout, Attention
    recorder.close()

    # radt.train.train, when cfg.record.sinks is not empty
    ex = relabel_examples(dataset, spec, cfg.relabel, n=cfg.record.relabel_samples)   # radt.data.relabel
    rec = train_recorder(run_dir, cfg, spec, ex)         # RunInfo + Scene + the examples as RelabelSamples
    rec.scalars(step, {"loss": ..., "lr": ...})          # each log line, on the train_step timeline
    rec.set_step(step); evaluate_setting(..., on_rollouts=rec.on_rollouts)   # each checkpoint
    rec.close()                                          # also on a crash: what was flushed stays readable

What is recorded is the config's `record` section (radt.config.RecordConfig): every Nth episode of
each evaluated batch (`every_nth_rollout`), its attention or not (`attention`), and the relabel
samples drawn at the start of training (`relabel_samples`). Every batch also gives one Scalars
event (MNC and SR of that setting, on train_step at the checkpoint's step) over all its episodes,
and with attention each recorded episode's avoid-awareness k_t as Scalars on the "step" timeline
(tagged with its episode). Each recorded episode is flushed to disk as soon as it is emitted, so an
evaluation killed at any point leaves every episode recorded before the kill readable (and
`radt-lab repair` makes the files complete).

Fetch's arm: the evaluator passes `on_rollouts.capture` to rollout(..., capture=), which records
the recorded rows' body poses at every state into `Rollouts.captured` (~10 us per episode and step).
Rollouts made without it are re-simulated in a private env from their seed, options and actions
(MuJoCo is deterministic: the replay must give the recorded states bit for bit, else the episode is
recorded without poses and a warning says why), about one env step per recorded step.
"""

from __future__ import annotations

import json
import time
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from . import Recorder, open_recorder
from .events import RunInfo, Scalars, Scene, as_jsonable, episode_events
from .hulls import example_samples
from .layout import PLAYBACK_TIMELINE

TRAIN_TIMELINE = "train_step"
K_CURVE = "avoid_awareness_k"  # the per-step curve of the model's k_t estimate, per recorded episode
TRAIN_FLUSH_SECONDS = 30.0  # a killed training run loses at most this much of its recording


def record_config(config) -> "RecordConfig":  # noqa: F821  (radt.config.RecordConfig)
    """The `record` section of a config (a Config, its dict form, or the section itself), checked."""
    from radt.config import RecordConfig

    section = getattr(config, "record", None)
    if section is None and isinstance(config, dict):
        section = config.get("record", config if "every_nth_rollout" in config else {})
    if section is None:
        section = config
    if isinstance(section, dict):
        known = set(RecordConfig.__dataclass_fields__)
        unknown = sorted(set(section) - known)
        if unknown:
            raise ValueError(f"record config: unknown key(s) {unknown}; expected any of {sorted(known)}")
        section = RecordConfig(**section)
    if not isinstance(section, RecordConfig):
        raise TypeError(
            f"record config: got {type(section).__name__}; expected a Config, a config dict or a RecordConfig"
        )
    section.check()  # the section's own check (a ConfigError, a ValueError)
    return section


def setting_label(options: dict) -> str:
    """A setting's reset options as a curve name part: {"box_width": 0.16} -> "box_width_0.16"
    (no "=" or ",", which Rerun escapes in entity paths)."""
    if not options:
        return "default"
    parts = []
    for k, v in sorted(options.items()):
        v = "none" if v is None else (f"{v:g}" if isinstance(v, float) else str(v))
        parts.append(f"{k}_{v}")
    return "_".join(parts).replace("/", "-")


# -- the environment's scene ------------------------------------------------------------------------

# (env, env kwargs as JSON) -> the env's static bodies Scene and their body ids, per process
_BODIES_STATIC: dict[tuple[str, str], tuple] = {}


class RecordedBodies:
    """The MuJoCo bodies of recorded episodes (an entry's Drawing.static "mujoco_bodies": the Fetch
    arm): their meshes, and body poses from a private re-simulation for rollouts that were made
    without the capture hook."""

    def __init__(self, env_name: str, env_kwargs: dict | None = None):
        from radt.envs import SHARED_POOL, entry

        from .scene import fetch_scene, scene_body_ids

        self.env_name = entry(env_name).name
        exclude = entry(env_name).drawing.exclude_geoms
        self.env_kwargs = dict(env_kwargs or {})
        key = (self.env_name, json.dumps(self.env_kwargs, sort_keys=True, default=str))
        if key not in _BODIES_STATIC:
            # The meshes are static geometry of the MuJoCo model: read them off the evaluator's pooled
            # env (built once per process for the evaluation anyway) rather than compiling a private
            # one, and only once per process: every recording of the same env draws the same arm (the
            # extraction off a pooled env is cheap; building an env first is not). The reset only sets
            # the scene's rest pose; every rollout resets the env again with its own seed.
            shown = SHARED_POOL.get(self.env_name, 1, **self.env_kwargs)[0]
            shown.reset(seed=0)
            u = shown.unwrapped
            # the env's own avoid-box geoms are left out: the recording draws each prompt's boxes
            scene = fetch_scene(
                u.model, u.data, env=self.env_name, exclude_geoms=getattr(u, exclude) if exclude else ()
            )
            _BODIES_STATIC[key] = (scene, scene_body_ids(u.model, scene))
        # shared, so read-only: sinks only read a Scene
        self.scene, self.bodies = _BODIES_STATIC[key]
        self._env = None
        self._warned = False

    @property
    def env(self):
        """The private env that re-simulates: built on first use (captured rollouts never need it)."""
        if self._env is None:
            from radt.envs import make

            self._env = make(self.env_name, disable_env_checker=True, **self.env_kwargs)
        return self._env

    def poses(self, seed: int, options: dict | None, states: np.ndarray, actions: np.ndarray) -> np.ndarray | None:
        """(T+1, n_bodies, 7) poses along the episode that gave `states` (T+1, d_s) from `actions`
        (T, d_a); None (with one warning) when the replay does not reproduce the states."""
        from .scene import fetch_body_poses

        u = self.env.unwrapped
        obs, _ = self.env.reset(seed=int(seed), options=dict(options) if options else None)
        replay = [np.asarray(obs, np.float32)]
        poses = [fetch_body_poses(u.model, u.data, self.bodies)]
        for a in actions:
            obs, *_ = self.env.step(a)
            replay.append(np.asarray(obs, np.float32))
            poses.append(fetch_body_poses(u.model, u.data, self.bodies))
        if not np.array_equal(np.stack(replay), states):
            if not self._warned:
                warnings.warn(
                    f"recording: re-simulating {self.env_name} episode (seed {seed}, options {options}) did not reproduce "
                    "its states; its bodies are recorded in the scene pose only",
                    RuntimeWarning,
                    stacklevel=3,
                )
                self._warned = True
            return None
        return np.stack(poses)


def env_scene(env_name: str, env_kwargs: dict | None = None) -> tuple[Scene, RecordedBodies | None]:
    """The static Scene of an environment as its registry entry draws it (Drawing.static), and for
    posed MuJoCo bodies (fetch's arm) the RecordedBodies that poses them along each episode."""
    from radt.envs import cell_centres, entry

    e = entry(env_name)
    if e.drawing.static == "mujoco_bodies":
        bodies = RecordedBodies(e.name, env_kwargs)
        return bodies.scene, bodies
    if e.drawing.static == "cell_walls":
        from .scene import maze_scene

        cells = np.asarray(e.spec.cell_map)
        return maze_scene(cell_centres(cells, e.spec.cell_size)[cells == 1], e.spec.cell_size, env=e.name), None
    return Scene(env=e.name), None  # nothing static (cardio's gene strip needs no geometry)


# -- evaluation batches -> events ---------------------------------------------------------------------


class RolloutRecording:
    """`on_rollouts(options, eval_seed, ro)` for radt.evaluate: records every Nth episode of each batch.

    Attributes the evaluator reads: `wants_attention` (pass it to rollout(..., attention=)) and
    `every_nth`. `step` stamps the batch's Scalars (the checkpoint's training step); episodes are
    numbered in the order the evaluator ran them, across settings and seeds, so each has its own
    entity in the viewer."""

    def __init__(
        self,
        recorder: Recorder,
        env_name: str,
        every_nth: int = 10,
        attention: bool = True,
        arm: RecordedBodies | None = None,
        step: int = 0,
        flush: bool = True,
    ):
        from radt.envs import spec

        if isinstance(every_nth, bool) or not isinstance(every_nth, int) or every_nth < 1:
            raise ValueError(f"every_nth: {every_nth!r}; expected an integer >= 1")
        self.recorder = recorder
        self.spec = spec(env_name)
        self.every_nth = every_nth
        self.wants_attention = bool(attention) and recorder.enabled
        self.arm = arm
        self.step = int(step)
        # flush as each episode is recorded: a run killed at any point keeps every episode recorded before
        self.flush = flush
        self.episodes_seen = 0
        self.episodes_recorded = 0
        self.resimulated = 0  # episodes whose arm poses came from a re-simulation

    @property
    def capture(self):
        """For rollout(..., capture=): the Fetch arm's body poses of the episodes that will be recorded
        (every Nth row), None for the others; None when there is no arm to pose."""
        if self.arm is None or not self.recorder.enabled:
            return None
        from .scene import fetch_body_poses

        bodies, n = self.arm.bodies, self.every_nth
        return lambda i, env: fetch_body_poses(env.unwrapped.model, env.unwrapped.data, bodies) if i % n == 0 else None

    def __call__(self, options: dict, eval_seed: int, ro) -> None:
        if not self.recorder.enabled:
            return
        if ro.env != self.spec.name:
            raise ValueError(f"on_rollouts: got {ro.env!r} rollouts, but this recording is of {self.spec.name!r}")
        B = len(ro.lengths)
        first = self.episodes_seen
        self.episodes_seen += B
        label = setting_label(options)
        m = ro.metrics()
        self.recorder.emit(
            Scalars(
                step=self.step,
                timeline=TRAIN_TIMELINE,
                values={f"eval/mnc/{label}": m["mnc"], f"eval/success_rate/{label}": m["success_rate"]},
            )
        )
        for i in range(0, B, self.every_nth):
            self._episode(first + i, i, options, ro)
            if self.flush:
                self.recorder.flush()

    def _episode(self, episode: int, i: int, options: dict, ro) -> None:
        L = int(ro.lengths[i])
        boxes = ro.boxes[i][ro.box_mask[i]]
        states, actions = ro.states[i, : L + 1], ro.actions[i, :L]
        inside = np.asarray(ro.inside[i], bool)
        if inside.size == 0:  # no step taken, or no avoid region: keep the (T, n) shape
            inside = np.zeros((L, inside.shape[1] if inside.ndim == 2 else 0), bool)
        poses = None
        if self.arm is not None:
            captured = getattr(ro, "captured", None) or {}
            if i in captured:
                poses = np.asarray(captured[i][: L + 1])
            else:
                poses = self.arm.poses(ro.seeds[i], options, states, actions)
                self.resimulated += 1
        # a finished episode's later steps are padding; the state token's row is (L_layers, H, K)
        attention = (
            [(rec["step"], rec["attention"][:, i], rec["tokens"]) for rec in ro.attention[:L]]
            if self.wants_attention and ro.attention is not None
            else []
        )
        for ev in episode_events(
            episode,
            self.spec.name,
            ro.goal[i],
            boxes,
            1,
            self.spec.box_dims,
            states,
            actions,
            ro.costs[i, :L],
            inside,
            ro.success[i],
            poses,
            attention,
            setting=options,
        ):
            self.recorder.emit(ev)
        if self.wants_attention and ro.attention is not None:
            # the avoid-awareness estimate k_t (the model's probability that s_t is outside every box),
            # one Scalars per step of this episode on the "step" timeline, drawn beside its cost
            for rec in ro.attention[:L]:
                if "k" in rec:
                    self.recorder.emit(
                        Scalars(
                            step=int(rec["step"]),
                            values={K_CURVE: float(rec["k"][i])},
                            timeline="step",
                            episode=episode,
                        )
                    )
        self.episodes_recorded += 1


def _run_dir_of(ckpt: Path) -> Path | None:
    run_dir = ckpt.parent.parent if ckpt.parent.name == "checkpoints" else ckpt.parent
    return run_dir if (run_dir / "run.json").exists() else None


def eval_recorder(
    prefix, policy, ckpt=None, sinks=None, env_kwargs: dict | None = None, record_cfg=None
) -> tuple[Recorder, RolloutRecording]:
    """A Recorder for one evaluation (files `prefix`.rrd/.mcap), with RunInfo and the env's Scene
    emitted, and the `on_rollouts` callback that records its batches.

    `sinks`: None takes the checkpoint config's record.sinks, or both sinks when that is empty
    (`radt-lab eval --record` asks for a recording even if training recorded none).
    `record_cfg`: the record section to use instead of `policy.config["record"]`."""
    rc = record_config(record_cfg if record_cfg is not None else policy.config)
    sinks = list(sinks) if sinks is not None else (list(rc.sinks) or ["rrd", "mcap"])
    prefix = Path(prefix)
    env = policy.spec.name
    recorder = open_recorder(prefix, sinks=sinks, run_name=prefix.name, env=env, timeline=PLAYBACK_TIMELINE)
    try:
        config = dict(policy.config)
        if ckpt is not None:
            ckpt = Path(ckpt)
            run_dir = _run_dir_of(ckpt)
            config["checkpoint"] = {"path": str(ckpt), "step": policy.step, "run": str(run_dir) if run_dir else None}
        recorder.emit(RunInfo.current(prefix.name, as_jsonable(config)))
        scene, arm = env_scene(env, env_kwargs)
        recorder.emit(scene)
        recorder.flush()  # the run info is on disk before the first episode, whatever happens next
    except BaseException:
        recorder.close()
        raise
    on_rollouts = RolloutRecording(
        recorder, env, every_nth=rc.every_nth_rollout, attention=rc.attention, arm=arm, step=policy.step or 0
    )
    return recorder, on_rollouts


# -- training ------------------------------------------------------------------------------------------


class TrainRecorder:
    """The trainer's recording: `scalars` per log line, `set_step` + `on_rollouts` per checkpoint
    evaluation, `close` at the end. Flushed at least every TRAIN_FLUSH_SECONDS and after each
    checkpoint's evaluation, so a killed run leaves files readable up to the last flush."""

    def __init__(self, recorder: Recorder, on_rollouts: RolloutRecording, flush_seconds: float = TRAIN_FLUSH_SECONDS):
        self.recorder = recorder
        self.on_rollouts = on_rollouts
        self.flush_seconds = float(flush_seconds)
        self._last_flush = time.monotonic()
        self._closed = False

    @property
    def enabled(self) -> bool:
        return self.recorder.enabled

    @property
    def paths(self) -> list[Path]:
        return self.recorder.paths

    def scalars(self, step: int, values: dict[str, Any]) -> None:
        """Training curves at `step` (timeline train_step); values are numbers ("/" groups curves)."""
        if not self.recorder.enabled:
            return
        bad = {k: v for k, v in values.items() if isinstance(v, (str, bytes)) or not _is_number(v)}
        if bad:
            k, v = next(iter(bad.items()))
            raise ValueError(
                f"TrainRecorder.scalars: value of {k!r} is {v!r} ({type(v).__name__}); expected a number "
                "(leave out non-numeric fields such as 'kind')"
            )
        self.recorder.emit(Scalars(step=step, values=values, timeline=TRAIN_TIMELINE))
        if time.monotonic() - self._last_flush > self.flush_seconds:
            self.flush()

    def set_step(self, step: int) -> None:
        """The training step the next evaluation batches belong to: their Scalars are at it, and in
        the .rrd their rollouts and attention are stamped with train_step = step as well."""
        step = int(step)
        self.on_rollouts.step = step
        for sink in self.recorder.sinks:
            if hasattr(sink, "set_context_time"):
                sink.set_context_time(TRAIN_TIMELINE, step)

    def flush(self) -> None:
        self.recorder.flush()
        self._last_flush = time.monotonic()

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            self.recorder.close()

    def __enter__(self) -> "TrainRecorder":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _is_number(v) -> bool:
    try:
        float(v)
    except (TypeError, ValueError):
        return False
    return True


def train_recorder(run_dir, cfg, spec, relabel_examples: dict | None = None, sinks=None) -> TrainRecorder:
    """Open `run_dir`/train.rrd and/or .mcap (cfg.record.sinks, or `sinks`; train-1, train-2, ...
    when resuming a run that has them) and emit RunInfo (the resolved config), the env's Scene and,
    given them, the trainer's relabel examples (`radt.data.relabel.relabel_examples`: the configured
    sampler's boxes, with the contour sampler's hulls, nooks and border points; paper Alg. 2)."""
    from radt.config import to_dict

    rc = record_config(cfg)
    sinks = list(rc.sinks) if sinks is None else list(sinks)
    run_dir = Path(run_dir)
    # no footer: its index would grow in memory over a long run, and neither the reader nor the
    # viewer needs it (a killed run never writes one anyway)
    recorder = open_recorder(
        _fresh_prefix(run_dir, "train", sinks),
        sinks=sinks,
        run_name=run_dir.name,
        env=spec.name,
        timeline=TRAIN_TIMELINE,
        write_footer=False,
    )
    arm = None
    try:
        if recorder.enabled:
            recorder.emit(RunInfo.current(run_dir.name, as_jsonable(to_dict(cfg))))
            scene, arm = env_scene(spec.name)
            recorder.emit(scene)
            if relabel_examples is not None:
                for ev in example_samples(relabel_examples, spec):
                    recorder.emit(ev)
            recorder.flush()
    except BaseException:
        recorder.close()
        raise
    on_rollouts = RolloutRecording(
        recorder, spec.name, every_nth=rc.every_nth_rollout, attention=rc.attention, arm=arm, flush=True
    )
    return TrainRecorder(recorder, on_rollouts)


def _fresh_prefix(run_dir: Path, stem: str, sinks) -> Path:
    """`run_dir`/stem, or stem-1, stem-2, ... when a file of it exists: a resumed run must not
    overwrite the recording of the part before it."""
    suffixes = ["." + s for s in sinks]
    for n in range(10_000):
        prefix = run_dir / (stem if n == 0 else f"{stem}-{n}")
        if not any(prefix.with_name(prefix.name + x).exists() for x in suffixes):
            return prefix
    raise FileExistsError(f"{run_dir}: {stem}-1 ... {stem}-9999 recordings all exist")


__all__ = [
    "eval_recorder",
    "train_recorder",
    "TrainRecorder",
    "RolloutRecording",
    "RecordedBodies",
    "env_scene",
    "record_config",
    "setting_label",
]

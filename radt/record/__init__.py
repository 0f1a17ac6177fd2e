"""Recording: one event vocabulary, two sinks (Rerun .rrd, MCAP .mcap), and a reader.

    from radt import record
    rec = record.open_recorder(run_dir / "eval", sinks=["rrd", "mcap"], run_name="fetch-eval")
    rec.emit(record.RunInfo.current("fetch-eval", config_dict))
    rec.emit(record.Prompt(episode=0, env="fetch", goal=g, avoid_boxes=boxes, z=1))
    rec.emit(record.Rollout(episode=0, env="fetch", states=S, actions=A, costs=C, inside=I, success=True))
    rec.close()
    events = list(record.read(run_dir / "eval.rrd"))      # the same events back

Producers only ever see a `Recorder`; `open_recorder(prefix, sinks=[])` gives one that records
nothing and costs one loop over an empty list per emit (check `recorder.enabled` before building
expensive events such as attention).
"""

from __future__ import annotations

from pathlib import Path

from .events import (
    Attention,
    Mesh,
    Prompt,
    RecordingError,
    RelabelSample,
    Rollout,
    RolloutStep,
    RunInfo,
    Scalars,
    Scene,
    decode,
    dumps,
    encode,
    episode_events,
    events_equal,
)
from .reader import read

SINKS = ("rrd", "mcap")


class Recorder:
    """Fans every event out to its sinks; producers never know which sinks exist."""

    def __init__(self, sinks=()):
        self.sinks = list(sinks)

    @property
    def enabled(self) -> bool:
        return bool(self.sinks)

    @property
    def paths(self) -> list[Path]:
        return [s.path for s in self.sinks]

    def emit(self, event) -> None:
        if self.sinks:
            text = dumps(event)  # encoded once, stored by every sink
            for s in self.sinks:
                s.emit(event, text)

    def flush(self) -> None:
        """Every event emitted so far is on disk (and survives a later crash) when this returns."""
        for s in self.sinks:
            s.flush()

    def close(self) -> None:
        for s in self.sinks:
            s.close()

    def __enter__(self) -> "Recorder":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def open_recorder(
    prefix,
    sinks=SINKS,
    *,
    run_name: str | None = None,
    app_id: str = "radt_lab",
    recording_id: str | None = None,
    env: str | None = None,
    timeline: str | None = None,
    write_footer: bool = True,
) -> Recorder:
    """A Recorder writing `prefix`.rrd and/or `prefix`.mcap.

    `prefix` may be a run directory (files `recording.rrd`/`.mcap` inside it) or a path with or
    without a .rrd/.mcap suffix. `env` and `timeline` fix the Rerun blueprint (else taken from the
    first events); give the trainer and evaluator of one run the same `recording_id` to merge their
    .rrd files with `rerun rrd merge`."""
    from .mcap_sink import McapSink
    from .rerun_sink import RerunSink

    sinks = [sinks] if isinstance(sinks, str) else list(sinks)
    unknown = [s for s in sinks if s not in SINKS]
    if unknown:
        raise ValueError(f"open_recorder: unknown sink(s) {unknown}; expected any of {list(SINKS)}")
    prefix = Path(prefix)
    if prefix.is_dir():
        prefix = prefix / "recording"
    elif prefix.suffix in (".rrd", ".mcap"):
        prefix = prefix.with_suffix("")
    run_name = run_name or prefix.name
    out = []
    if "rrd" in sinks:
        out.append(
            RerunSink(
                prefix.with_name(prefix.name + ".rrd"),
                app_id=app_id,
                recording_id=recording_id,
                run_name=run_name,
                env=env,
                timeline=timeline,
                write_footer=write_footer,
            )
        )
    if "mcap" in sinks:
        out.append(McapSink(prefix.with_name(prefix.name + ".mcap"), run_name=run_name))
    return Recorder(out)


__all__ = [
    "Attention",
    "Mesh",
    "Prompt",
    "RecordingError",
    "RelabelSample",
    "Rollout",
    "RolloutStep",
    "RunInfo",
    "Scalars",
    "Scene",
    "Recorder",
    "open_recorder",
    "read",
    "encode",
    "decode",
    "episode_events",
    "events_equal",
    "SINKS",
]

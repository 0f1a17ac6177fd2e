"""Where the sinks put things, shared with the reader: the names under which each sink stores the
exact event payloads, and how each environment's states are drawn. Kept apart from the sinks so
that neither sink, nor reading one format, imports the other format's library.

    view, dims = env_drawing("maze")     # ("2d", (0, 1)): the maze's x, y from above
"""

from __future__ import annotations

# .rrd: every event's payload (events.dumps JSON) on a hidden entity, numbered on its own timeline
EVENTS_ENTITY = "/_events"
EVENTS_TIMELINE = "radt_seq"
EVENTS_COMPONENT = "radt_event"

# .rrd: the timeline on which episodes play one after another (episode n's step t at n's start + t)
PLAYBACK_TIMELINE = "playback"

# .mcap: the run info as metadata, attention as a 32FC1 image whose frame_id names its event
RUN_INFO_METADATA = "radt.RunInfo"
ATTENTION_TOPIC = "/radt/attention_image"
ATTENTION_FRAME = "radt_seq/"


def topic(kind: str) -> str:
    """The .mcap topic of an event kind's exact payloads."""
    return f"/radt/{kind}"


# (view, state dimensions shown) per env: "3d" fetch's gripper xyz; "2d" the maze's x, y from above;
# "genes" a per-gene heat strip
ENV_DRAWING = {"fetch": ("3d", (0, 1, 2)), "maze": ("2d", (0, 1)), "cardio": ("genes", ())}


def env_drawing(env: str, state_dim: int | None = None, box_dims: tuple = ()) -> tuple[str, tuple]:
    """(view kind, dims) for an env; an unknown env is drawn from its first 3 (or 2) dimensions."""
    if env in ENV_DRAWING:
        view, dims = ENV_DRAWING[env]
        if box_dims and view != "genes" and len(box_dims) == len(dims):
            dims = tuple(box_dims)
        return view, dims
    if box_dims and len(box_dims) in (2, 3):
        return ("3d" if len(box_dims) == 3 else "2d"), tuple(box_dims)
    if state_dim is not None and state_dim >= 3:
        return "3d", (0, 1, 2)
    return "2d", (0, 1)

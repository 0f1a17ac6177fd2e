"""Where the sinks put things, shared with the reader: the names under which each sink stores the
exact event payloads, and how each environment's states are drawn. Kept apart from the sinks so
that neither sink, nor reading one format, imports the other format's library.

    view, dims = env_drawing(name)       # maze: ("2d", (0, 1)), its x, y from above (radt.envs' Drawing)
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


def _registered(env: str):
    """The env's registry Drawing (radt.envs: its entry's `drawing`), or None for an env this process
    has not registered (a recording made elsewhere still reads and draws)."""
    import radt.envs

    try:
        return radt.envs.entry(env).drawing
    except ValueError:
        return None


def env_camera(env: str | None) -> tuple | None:
    """The 3-D view's (eye position, look-at) the env's entry asks for, or None (the viewer's own)."""
    d = _registered(env) if env else None
    return d.eye if d is not None else None


def env_drawing(env: str, state_dim: int | None = None, box_dims: tuple = ()) -> tuple[str, tuple]:
    """(view kind, dims) for an env: "3d" points in space, "2d" a plane from above, "genes" a per-gene
    strip (its entry's Drawing); an unknown env is drawn from its first 3 (or 2) dimensions."""
    d = _registered(env) if env else None
    if d is not None:
        view, dims = d.view, tuple(d.dims)
        if box_dims and view != "genes" and len(box_dims) == len(dims):
            dims = tuple(box_dims)
        return view, dims
    if box_dims and len(box_dims) in (2, 3):
        return ("3d" if len(box_dims) == 3 else "2d"), tuple(box_dims)
    if state_dim is not None and state_dim >= 3:
        return "3d", (0, 1, 2)
    return "2d", (0, 1)

"""Is a recording complete, still being written, or cut off by a killed writer?

    lock = WriterLock(path)          # a sink holds it from open to close
    recording_state(path)            # "complete" | "writing" | "cut"

A sink holds an advisory lock (flock) on its own file while it writes. The OS drops the lock when the
writer's process ends, however it ends, so a kill -9 leaves no stale lock: a locked file is being
written now, an unlocked one without the format's end marker (Rerun's footer, MCAP's closing magic)
was cut off, and `radt-lab repair FILE` rewrites it into a complete one.
"""

from __future__ import annotations

import os
import warnings
from pathlib import Path

from radt.io import flock_held

try:
    import fcntl
except ImportError:  # not POSIX: no lock, and "writing" is never reported
    fcntl = None

MCAP_MAGIC = b"\x89MCAP0\r\n"

COMPLETE, WRITING, CUT = "complete", "writing", "cut"


class WriterLock:
    """An exclusive advisory lock on `path` (which must exist), held until `release()`."""

    def __init__(self, path):
        self._fd = None
        if fcntl is None:
            return
        fd = os.open(str(path), os.O_RDONLY)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            from .events import RecordingError

            raise RecordingError(
                f"{path}: another writer holds this recording open; expected a file no one is writing"
            ) from None
        self._fd = fd

    def __del__(self):  # a sink that failed half-way through opening leaves no lock behind
        self.release()

    def release(self) -> None:
        if self._fd is not None:
            os.close(self._fd)  # closing the descriptor drops the flock
            self._fd = None


def being_written(path) -> bool:
    """True when a live writer holds the lock on `path`."""
    return bool(flock_held(path))


def _has_end(path: Path) -> bool:
    with open(path, "rb") as f:
        head = f.read(8)
        if head == MCAP_MAGIC:  # a finished MCAP ends with its magic again, after the footer
            f.seek(0, os.SEEK_END)
            if f.tell() < 16:
                return False
            f.seek(-8, os.SEEK_END)
            return f.read(8) == MCAP_MAGIC
    # .rrd: the SDK's own reader says whether the footer is there (it reads the file's end only)
    from rerun.chunk import RrdReader

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # "no footer" is what we are asking about
            RrdReader(str(path)).store()
    except Exception:  # noqa: BLE001 - the Rust reader's own error types
        return False
    return True


def recording_state(path) -> str:
    """COMPLETE (closed cleanly), WRITING (a live writer holds it) or CUT (its writer died before
    closing it: readable up to its last flush, and `radt-lab repair` makes it complete)."""
    path = Path(path)
    if being_written(path):
        return WRITING
    return COMPLETE if _has_end(path) else CUT


def state_warning(path) -> str:
    """One line for a user about to read `path`, or "" when it is complete."""
    state = recording_state(path)
    if state == WRITING:
        return (
            f"{path} is still being written: what is shown is what reached the disk so far "
            "(open it again later for the rest)"
        )
    if state == CUT:
        return (
            f"{path} was cut off (its writer stopped before closing it): what is shown is every event "
            f"up to its last flush; `radt-lab repair {path}` writes a complete copy for Rerun and Foxglove"
        )
    return ""

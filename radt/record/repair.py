"""Recordings the real tools accept: a finished .rrd gets its footer, a killed writer's file is repaired.

    repair("recordings/run/train.rrd")            # -> train.repaired.rrd, or `radt-lab recording repair FILE`
    repair("recordings/run/train.mcap", "out.mcap")

A training .rrd is written without Rerun's footer (`write_footer=False`: its index would grow in memory
all run long), and `rerun rrd verify` wants the footer; on a clean close the file is rewritten once
with it (`rerun rrd merge`, the SDK's own CLI), atomically. A writer killed mid-run leaves a prefix:
`radt.record.read` and Rerun's stream reader read it; `repair` rewrites what can be read into a complete
file: `rerun rrd merge --continue-on-error` for .rrd; for .mcap the records a stream reader gets before
the cut are written again with a summary and footer, which `mcap.reader.make_reader(...).iter_messages()`
(it seeks to the summary) then reads.
"""

from __future__ import annotations

import os
import shutil
import struct
import subprocess
import sys
from pathlib import Path

from radt.io import atomic_write


class RepairError(ValueError):
    """A file that is not a recording, or one no readable record survives in."""


def rerun_cli() -> str | None:
    """The `rerun` executable of this environment (rerun-sdk installs it beside python)."""
    here = Path(sys.executable).with_name("rerun")
    return str(here) if here.exists() else shutil.which("rerun")


def _rrd_merge(src: Path, dst: Path, continue_on_error: bool) -> None:
    exe = rerun_cli()
    if exe is None:
        raise RepairError("the `rerun` command (from rerun-sdk) is not on PATH")
    tmp = dst.with_name(f".{dst.name}.tmp")
    cmd = [exe, "rrd", "merge", str(src), "-o", str(tmp)] + (["--continue-on-error"] if continue_on_error else [])
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    if res.returncode != 0 or not tmp.exists():
        tmp.unlink(missing_ok=True)
        last = (res.stderr or res.stdout).strip().splitlines()[-1:] or ["no output"]
        raise RepairError(f"{src}: `rerun rrd merge` failed: {last[0]}")
    os.replace(tmp, dst)


def finalize_rrd(path) -> bool:
    """Give a cleanly closed, footer-less .rrd its footer in place; False (file unchanged) when the
    rerun CLI is missing or fails, since a footer-less file still reads."""
    try:
        _rrd_merge(Path(path), Path(path), continue_on_error=False)
        return True
    except (RepairError, OSError, subprocess.SubprocessError):
        return False


def _repair_mcap(src: Path, dst: Path) -> int:
    from mcap.exceptions import McapError
    from mcap.records import Attachment, Channel, Header, Message, Metadata, Schema
    from mcap.stream_reader import StreamReader
    from mcap.writer import Writer

    schemas, channels, messages, extras = {}, {}, [], []
    profile = ""
    with open(src, "rb") as f:
        try:
            for rec in StreamReader(f, skip_magic=False).records:
                if isinstance(rec, Header):
                    profile = rec.profile
                elif isinstance(rec, Schema):
                    schemas[rec.id] = rec
                elif isinstance(rec, Channel):
                    channels[rec.id] = rec
                elif isinstance(rec, Message):
                    messages.append(rec)
                elif isinstance(rec, (Metadata, Attachment)):
                    # the run's config and provenance (radt.RunInfo) and the format note live here
                    extras.append(rec)
        except (McapError, EOFError, ValueError, OSError, struct.error):
            pass  # the cut: keep what came before it
    if not channels and not extras:
        raise RepairError(f"{src}: no readable MCAP channel or metadata survives in it")

    def write(fh):
        w = Writer(fh)
        w.start(profile=profile, library="radt-lab repair")
        for e in extras:
            if isinstance(e, Metadata):
                w.add_metadata(e.name, dict(e.metadata))
            else:
                w.add_attachment(e.create_time, e.log_time, e.name, e.media_type, e.data)
        sid = {i: w.register_schema(s.name, s.encoding, s.data) for i, s in schemas.items()}
        cid = {
            i: w.register_channel(c.topic, c.message_encoding, sid.get(c.schema_id, 0), dict(c.metadata))
            for i, c in channels.items()
        }
        for m in messages:
            if m.channel_id in cid:
                w.add_message(cid[m.channel_id], m.log_time, m.data, m.publish_time, m.sequence)
        w.finish()

    atomic_write(dst, write)
    return len(messages)


def repair(path, out=None) -> Path:
    """Rewrite what can be read of `path` (.rrd or .mcap) into a complete file at `out` (default: beside
    it, `NAME.repaired.SUFFIX`); returns the file written. A file that is not a radt recording (no
    event of ours can be read from it: random bytes, another program's file, one cut before its
    first flush) is refused with a RepairError and nothing is written."""
    from .events import RecordingError
    from .reader import read
    from .state import WRITING, recording_state

    src = Path(path)
    if not src.is_file():
        raise RepairError(f"{src}: no such recording")
    if src.suffix not in (".rrd", ".mcap"):
        raise RepairError(f"{src}: expected a .rrd or .mcap recording")
    try:
        n = sum(1 for _ in read(src))
    except RecordingError as e:
        raise RepairError(f"not repaired: {e}") from None
    if recording_state(src) == WRITING:
        raise RepairError(f"{src}: still being written by a live process; repair it after that process ends")
    dst = Path(out) if out else src.with_name(f"{src.stem}.repaired{src.suffix}")
    if dst.resolve() == src.resolve():
        raise RepairError(f"{src}: --out is the file itself; expected another path (the original is kept)")
    if src.suffix == ".rrd":
        _rrd_merge(src, dst, continue_on_error=True)
    else:
        _repair_mcap(src, dst)
    try:
        back = sum(1 for _ in read(dst))
    except RecordingError as e:
        dst.unlink(missing_ok=True)
        raise RepairError(f"{src}: the repaired file does not read back ({e}); nothing written") from None
    if back < n:
        dst.unlink(missing_ok=True)
        raise RepairError(f"{src}: the repaired file holds {back} events, the original {n}; nothing written")
    return dst

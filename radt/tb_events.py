"""TensorBoard event files from a run's metrics.jsonl, written without tensorboard or TensorFlow.

    export_runs(["recordings/a", "recordings/b"], "tb")   # tb/a/events.out.tfevents.<t>.radt-lab, tb/b/...
    tensorboard --logdir tb
    events = read_events("tb/a/events.out.tfevents.1765000000.radt-lab")   # [{"wall_time", "step", "scalars"}]

An event file is a TFRecord stream: each record is
    uint64 length | uint32 masked_crc32c(length) | data | uint32 masked_crc32c(data)    (little endian)
and each `data` an `Event` protobuf (tensorflow/core/util/event.proto): wall_time (field 1, double),
step (2, varint), file_version (3, the first record's "brain.Event:2") or summary (5), a `Summary` of
`Value`s with tag (1, string) and simple_value (2, float), which TensorBoard reads as scalars. Those few
fields are encoded by hand here (about as long as importing a protobuf schema would be), and read back
by `read_events`, which checks both CRCs of every record.

The run folder stays the source of truth: an export is a copy, rewritten whole (atomically, under a
name fixed by the run's creation time, so exporting again replaces the file instead of doubling the
curves). Scalars are tagged `train/<key>` and `eval/<key>`; a step logged twice keeps its latest line.
"""

from __future__ import annotations

import struct
from datetime import datetime
from pathlib import Path
from typing import Any, Iterator

from radt import runs

FILE_VERSION = b"brain.Event:2"
SUFFIX = ".radt-lab"
KINDS = ("train", "eval")

# -- CRC32C (Castagnoli), the checksum TFRecord frames carry ------------------------------------


def _crc_table() -> list[int]:
    table = []
    for i in range(256):
        c = i
        for _ in range(8):
            c = (c >> 1) ^ 0x82F63B78 if c & 1 else c >> 1
        table.append(c)
    return table


_TABLE = _crc_table()


def crc32c(data: bytes) -> int:
    c = 0xFFFFFFFF
    for b in data:
        c = _TABLE[(c ^ b) & 0xFF] ^ (c >> 8)
    return c ^ 0xFFFFFFFF


def masked_crc32c(data: bytes) -> int:
    """TFRecord's mask: a CRC of data that itself holds CRCs stays informative."""
    c = crc32c(data)
    return (((c >> 15) | (c << 17)) + 0xA282EAD8) & 0xFFFFFFFF


def frame(data: bytes) -> bytes:
    length = struct.pack("<Q", len(data))
    return length + struct.pack("<I", masked_crc32c(length)) + data + struct.pack("<I", masked_crc32c(data))


# -- the few protobuf fields an Event of scalars uses --------------------------------------------


def _varint(n: int) -> bytes:
    n &= (1 << 64) - 1  # a negative int64 is ten bytes of two's complement, as protobuf writes it
    out = bytearray()
    while True:
        b = n & 0x7F
        n >>= 7
        if n:
            out.append(b | 0x80)
        else:
            out.append(b)
            return bytes(out)


def _key(field: int, wire: int) -> bytes:
    return _varint(field << 3 | wire)


def _bytes_field(field: int, data: bytes) -> bytes:
    return _key(field, 2) + _varint(len(data)) + data


def event(wall_time: float, step: int, scalars: dict[str, float] | None = None, file_version: bytes | None = None) -> bytes:
    """One serialised Event: the file-version header, or a Summary of simple_value scalars."""
    out = _key(1, 1) + struct.pack("<d", wall_time) + _key(2, 0) + _varint(int(step))
    if file_version is not None:
        out += _bytes_field(3, file_version)
    if scalars:
        values = b"".join(_bytes_field(1, _bytes_field(1, tag.encode()) + _key(2, 5) + struct.pack("<f", v))
                          for tag, v in scalars.items())
        out += _bytes_field(5, values)
    return out


# -- reading back ------------------------------------------------------------------------------


class EventFileError(ValueError):
    """An event file whose framing or checksums are wrong."""


def read_records(path: str | Path) -> Iterator[bytes]:
    """Every record's data, both CRCs checked; a cut or corrupted record raises EventFileError."""
    data = Path(path).read_bytes()
    pos = 0
    while pos < len(data):
        if pos + 12 > len(data):
            raise EventFileError(f"{path}: record header cut short at byte {pos}")
        head = data[pos:pos + 8]
        (length,) = struct.unpack("<Q", head)
        (crc,) = struct.unpack("<I", data[pos + 8:pos + 12])
        if crc != masked_crc32c(head):
            raise EventFileError(f"{path}: length CRC mismatch at byte {pos}")
        body = data[pos + 12:pos + 12 + length]
        tail = data[pos + 12 + length:pos + 16 + length]
        if len(body) != length or len(tail) != 4:
            raise EventFileError(f"{path}: record at byte {pos} cut short")
        if struct.unpack("<I", tail)[0] != masked_crc32c(body):
            raise EventFileError(f"{path}: data CRC mismatch in the record at byte {pos}")
        yield body
        pos += 16 + length


def _fields(buf: bytes) -> Iterator[tuple[int, int, Any]]:
    """(field number, wire type, value) of a protobuf message: ints for varints, bytes otherwise."""
    pos = 0

    def varint():
        nonlocal pos
        shift = n = 0
        while True:
            b = buf[pos]
            pos += 1
            n |= (b & 0x7F) << shift
            shift += 7
            if not b & 0x80:
                return n

    while pos < len(buf):
        k = varint()
        field, wire = k >> 3, k & 7
        if wire == 0:
            yield field, wire, varint()
        elif wire == 1:
            yield field, wire, buf[pos:pos + 8]
            pos += 8
        elif wire == 2:
            n = varint()
            yield field, wire, buf[pos:pos + n]
            pos += n
        elif wire == 5:
            yield field, wire, buf[pos:pos + 4]
            pos += 4
        else:
            raise EventFileError(f"unsupported protobuf wire type {wire}")


def parse_event(buf: bytes) -> dict[str, Any]:
    out: dict[str, Any] = {"wall_time": 0.0, "step": 0, "scalars": {}}
    for field, _, v in _fields(buf):
        if field == 1:
            out["wall_time"] = struct.unpack("<d", v)[0]
        elif field == 2:
            out["step"] = v - (1 << 64) if v >= 1 << 63 else v
        elif field == 3:
            out["file_version"] = v.decode()
        elif field == 5:
            for f, _, value in _fields(v):
                if f != 1:
                    continue
                tag, x = None, None
                for vf, _, vv in _fields(value):
                    if vf == 1:
                        tag = vv.decode()
                    elif vf == 2:
                        x = struct.unpack("<f", vv)[0]
                if tag is not None and x is not None:
                    out["scalars"][tag] = x
    return out


def read_events(path: str | Path) -> list[dict[str, Any]]:
    """[{"wall_time", "step", "scalars": {tag: value}, ("file_version")}] of an event file."""
    return [parse_event(r) for r in read_records(path)]


# -- a run's metrics as an event file ----------------------------------------------------------


def _number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and v == v and abs(v) != float("inf")


def run_events(run: str | Path) -> tuple[float, list[tuple[float, int, dict[str, float]]]]:
    """(the run's start as epoch seconds, [(wall_time, step, {tag: value})]) from metrics.jsonl, in
    step order. A train line's wall time is the run's start plus its `wall_time`; an eval line (which
    has none) takes that of the last train line at or before its step."""
    run = Path(run)
    info = runs.read_json(run / "run.json") or {}
    try:
        start = datetime.fromisoformat(info["created"]).timestamp()
    except (KeyError, TypeError, ValueError):
        start = (run / "config.yaml").stat().st_mtime if (run / "config.yaml").exists() else 0.0
    by_kind: dict[str, dict[int, dict]] = {k: {} for k in KINDS}
    for rec in runs.iter_metrics(run / "metrics.jsonl"):
        if isinstance(rec, dict) and rec.get("kind") in by_kind and isinstance(rec.get("step"), int):
            by_kind[rec["kind"]][rec["step"]] = rec  # a step logged twice keeps its latest line
    rows = sorted(((step, KINDS.index(kind), rec) for kind in KINDS for step, rec in by_kind[kind].items()),
                  key=lambda t: t[:2])
    out, wall = [], 0.0
    for step, _, rec in rows:
        if _number(rec.get("wall_time")):
            wall = float(rec["wall_time"])
        scalars = {f"{rec['kind']}/{k}": float(v) for k, v in rec.items() if k not in ("kind", "step") and _number(v)}
        if scalars:
            out.append((start + wall, step, scalars))
    return start, out


def export_run(run: str | Path, out_dir: str | Path) -> Path:
    """Write the run's scalars as one event file in out_dir (made if missing); returns its path."""
    from radt.io import atomic_write

    start, events = run_events(run)
    data = bytearray(frame(event(start, 0, file_version=FILE_VERSION)))
    for wall, step, scalars in events:
        data += frame(event(wall, step, scalars))
    path = Path(out_dir) / f"events.out.tfevents.{int(start)}{SUFFIX}"
    atomic_write(path, lambda f: f.write(bytes(data)))
    return path


def export_runs(run_paths: list[str | Path], out_dir: str | Path) -> list[Path]:
    """One subfolder of out_dir per run (named by the run, under its sweep's name for a trial), so
    TensorBoard shows each run as its own curve."""
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise ValueError(f"--tensorboard {out_dir}: not a folder; expected a folder to write event files into")
    paths = [Path(p) for p in run_paths]
    seen: dict[Path, Path] = {}
    written = []
    for p in paths:
        if not (p / "metrics.jsonl").exists() and not (p / "run.json").exists():
            raise FileNotFoundError(f"{p}: not a run directory (no run.json/metrics.jsonl) to export")
        info = runs.read_json(p / "run.json") or {}
        parent = p.parent
        sweep = info.get("sweep") or (parent.name if (parent / "sweep.json").exists() else None)
        sub = out_dir / sweep / p.name if sweep else out_dir / p.name
        if sub in seen and seen[sub].resolve() != p.resolve():
            raise ValueError(f"runs {seen[sub]} and {p} share the name {p.name!r}; export them to separate folders")
        seen[sub] = p
        written.append(export_run(p, sub))
    return written

"""Read the events back from an .rrd or .mcap written by radt.record (the lab's replay, the tests).

    for event in radt.record.read("recordings/run/eval.rrd"): ...

The reader rebuilds events from the exact payloads the sinks store beside their drawings (the
hidden `/_events` entity of an .rrd, the messages carrying "seq" on `/radt/*` and the metadata
"radt.RunInfo" of an .mcap), in the order they were emitted. Both formats are read by streaming,
so a file without a footer or summary, still being written, or cut off by a killed run gives
every event up to the cut; a file with nothing readable, or none of our events, is an error.
"""

from __future__ import annotations

import json
import os
import shutil
import struct
import tempfile
import warnings
from pathlib import Path
from typing import Iterator

from .events import EVENT_TYPES, RecordingError, beside_shape, decode, fill_beside
from .layout import (
    ATTENTION_FRAME,
    ATTENTION_TOPIC,
    EVENTS_COMPONENT,
    EVENTS_ENTITY,
    EVENTS_TIMELINE,
    RUN_INFO_METADATA,
    topic,
)

RRD_MAGIC = b"RRF"  # RRF0 / RRF2: Rerun's stream header
MCAP_MAGIC = b"\x89MCAP0\r\n"


def read(path) -> Iterator:
    """The events recorded in `path`, in emission order. Raises RecordingError for a missing,
    corrupt or foreign file; a truncated file gives the events before the cut."""
    p = Path(path)
    if not p.is_file():
        raise RecordingError(f"{p}: no such recording file")
    with open(p, "rb") as f:
        head = f.read(8)
    if head.startswith(RRD_MAGIC):
        payloads, beside = _rrd_payloads(p)
    elif head == MCAP_MAGIC:
        payloads, beside = _mcap_payloads(p)
    else:
        raise RecordingError(
            f"{p}: neither an .rrd nor an .mcap file (starts with {head!r}); expected a file written by radt.record"
        )
    if not payloads:
        raise RecordingError(
            f"{p}: a valid file but it holds no radt events; expected a recording written by radt.record"
        )
    payloads.sort(key=lambda sp: sp[0])
    events = []
    for seq, d in payloads:
        if beside_shape(d) is not None:
            if seq not in beside:
                break  # its array did not reach the disk before the cut: the prefix ends here
            d = fill_beside(d, beside[seq])
        events.append(decode(d))
    if not events:
        raise RecordingError(f"{p}: no complete radt event before the file ends")
    return iter(events)


def _rrd_payloads(p: Path) -> tuple[list[tuple[int, dict]], dict]:
    import numpy as np
    from rerun.chunk import RrdReader

    def chunks_of(path):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # "no footer": expected for long and killed runs
            return RrdReader(str(path)).stream().to_chunks()

    out, beside = [], {}
    try:
        try:
            chunks = chunks_of(p)
        except Exception:  # noqa: BLE001 - the Rust reader's own error types
            # A writer killed inside a frame (often the footer, the largest and last one) leaves a
            # frame header whose payload is not all there, and the SDK's reader then refuses the
            # whole file: read its whole frames instead, from a copy (the recording is not touched).
            whole = rrd_whole_frames(p)
            if whole == p.stat().st_size:
                raise
            with tempfile.TemporaryDirectory(prefix="radt-rrd-") as d:
                prefix = Path(d) / p.name
                shutil.copyfile(p, prefix)
                os.truncate(prefix, whole)
                chunks = chunks_of(prefix)
    except Exception as e:  # the Rust reader raises its own error types
        raise RecordingError(f"{p}: unreadable .rrd ({type(e).__name__}: {e})") from e
    for c in chunks:
        if c.entity_path.startswith("/attention/"):
            rb = c.to_record_batch()
            if EVENTS_TIMELINE in rb.schema.names and "Tensor:data" in rb.schema.names:
                for seq, td in zip(rb.column(EVENTS_TIMELINE).to_pylist(), rb.column("Tensor:data").to_pylist()):
                    td = td[0] if isinstance(td, list) else td
                    beside[int(seq)] = np.asarray(td["buffer"], np.float32).reshape(td["shape"])
            continue
        if c.entity_path != EVENTS_ENTITY:
            continue
        rb = c.to_record_batch()
        if EVENTS_COMPONENT not in rb.schema.names:
            continue
        for seq, texts in zip(rb.column(EVENTS_TIMELINE).to_pylist(), rb.column(EVENTS_COMPONENT).to_pylist()):
            out.append((int(seq), _json(texts[0], p)))
    return out, beside


RRD_STREAM_HEADER = 12  # "RRF2", the format version (4 bytes), the encoding options (4 bytes)
RRD_FRAME_HEADER = struct.Struct("<QQ")  # each message: its kind, then its payload's length in bytes


def rrd_whole_frames(path) -> int:
    """The length of `path`'s leading whole frames: where a writer killed inside a frame left its
    last whole one (the file's size when it was cut between frames). Only for a file the SDK's reader
    refused: a finished file ends with a stream footer that is not a frame, which this stops before.
    Concatenated streams (each with its own header) are walked through."""
    size = Path(path).stat().st_size
    end = 0
    with open(path, "rb") as f:
        while True:
            f.seek(end)
            head = f.read(RRD_FRAME_HEADER.size)
            if head[:3] == RRD_MAGIC and end + RRD_STREAM_HEADER <= size:
                end += RRD_STREAM_HEADER
                continue
            if len(head) < RRD_FRAME_HEADER.size:
                return end  # the file's end, or a frame header cut short
            _, length = RRD_FRAME_HEADER.unpack(head)
            if end + RRD_FRAME_HEADER.size + length > size:
                return end
            end += RRD_FRAME_HEADER.size + length


def _json(text, p):
    try:
        return json.loads(text)
    except (TypeError, ValueError) as e:
        raise RecordingError(f"{p}: corrupt event payload ({e})") from e


def _mcap_payloads(p: Path) -> tuple[list[tuple[int, dict]], dict]:
    import numpy as np
    from mcap.exceptions import McapError
    from mcap.records import Channel, Message, Metadata, Schema
    from mcap.stream_reader import StreamReader
    from mcap_protobuf.decoder import DecoderFactory

    canonical = {topic(kind) for kind in EVENT_TYPES}
    out, beside, topics, schemas, image_decoder = [], {}, {}, {}, {}
    with open(p, "rb") as f:
        records = StreamReader(f, skip_magic=False).records
        while True:
            try:
                record = next(records)
            except StopIteration:
                break
            except (McapError, EOFError, ValueError, OSError, struct.error) as e:
                # a cut-off file (killed writer): keep what came before the cut, if anything did
                if not out:
                    raise RecordingError(f"{p}: unreadable .mcap ({type(e).__name__}: {e})") from e
                break
            if isinstance(record, Schema):
                schemas[record.id] = record
            elif isinstance(record, Channel):
                topics[record.id] = record.topic
                if record.topic == ATTENTION_TOPIC:
                    image_decoder[record.id] = DecoderFactory().decoder_for(
                        record.message_encoding, schemas[record.schema_id]
                    )
            elif isinstance(record, Message) and record.channel_id in image_decoder:
                img = image_decoder[record.channel_id](record.data)
                if img.frame_id.startswith(ATTENTION_FRAME):
                    beside[int(img.frame_id[len(ATTENTION_FRAME) :])] = np.frombuffer(img.data, "<f4").astype(
                        np.float32
                    )
            elif isinstance(record, Message) and topics.get(record.channel_id) in canonical:
                d = _json(record.data, p)
                if "seq" in d:  # messages without one are Foxglove views
                    out.append((d.pop("seq"), d))
            elif isinstance(record, Metadata) and record.name == RUN_INFO_METADATA:
                d = _json(record.metadata.get("event"), p)
                out.append((d.pop("seq"), d))
    # the image is flat (rows (layer, head, query) x key): the payload's shape puts it back
    for seq, d in out:
        shape = beside_shape(d)
        if shape is not None and seq in beside:
            if beside[seq].size != int(np.prod(shape)):
                raise RecordingError(
                    f"{p}: attention image of event {seq} has {beside[seq].size} values, its payload says shape {shape}"
                )
            beside[seq] = beside[seq].reshape(shape)
    return out, beside

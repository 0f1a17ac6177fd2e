"""A headless viser client for tests: speaks viser 1.1.1's websocket protocol, nothing more.

Server frames: [u64 msgpack length][u64 zstd length][zstd(msgpack {"messages": [...]})][binary
buffers]; the client sends plain msgpack dicts {"type": "<MessageClassName>", ...}. A client only
counts as connected (on_client_connect fires) after its first ViewerCameraMessage.
"""

from __future__ import annotations

import threading
import time

import msgspec
import viser
import zstandard
from websockets.sync.client import connect


class FakeViserClient:
    def __init__(self, port: int, host: str = "127.0.0.1"):
        self.ws = connect(
            f"ws://{host}:{port}", subprotocols=[f"viser-v{viser.__version__}"], max_size=None, open_timeout=10
        )
        self.messages: list[dict] = []
        self._lock = threading.Lock()
        self._arrived = threading.Condition(self._lock)  # notified whenever messages come in
        self._dctx = zstandard.ZstdDecompressor()
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()
        self.send(
            "ViewerCameraMessage",
            wxyz=(1.0, 0.0, 0.0, 0.0),
            position=(3.0, 3.0, 3.0),
            fov=1.0,
            near=0.01,
            far=100.0,
            image_height=600,
            image_width=800,
            look_at=(0.0, 0.0, 0.0),
            up_direction=(0.0, 0.0, 1.0),
        )

    def _read(self) -> None:
        try:
            for frame in self.ws:
                if isinstance(frame, str):
                    continue
                raw_len = int.from_bytes(frame[:8], "little")
                z_len = int.from_bytes(frame[8:16], "little")
                inner = msgspec.msgpack.decode(self._dctx.decompress(frame[16 : 16 + z_len], max_output_size=raw_len))
                now = time.perf_counter()
                with self._lock:
                    for m in inner["messages"]:
                        m["_received"] = now
                        self.messages.append(m)
                    self._arrived.notify_all()
        except Exception:  # noqa: BLE001 - the connection closed
            return

    def send(self, type_: str, **fields) -> None:
        self.ws.send(msgspec.msgpack.encode({"type": type_, **fields}))

    def drag(self, name: str, position, owner: str, steps: int = 3, start=None) -> None:
        """A gizmo drag as the browser sends it: start, a few pose updates ending at `position`, end."""
        import numpy as np

        self.send("TransformControlsDragStartMessage", name=name, owner=owner)
        p0 = np.asarray(start if start is not None else position, float)
        for a in np.linspace(0.0, 1.0, steps)[1:] if steps > 1 else [1.0]:
            p = (1 - a) * p0 + a * np.asarray(position, float)
            self.send(
                "TransformControlsUpdateMessage",
                name=name,
                wxyz=(1.0, 0.0, 0.0, 0.0),
                position=tuple(float(v) for v in p),
                owner=owner,
            )
        self.send("TransformControlsDragEndMessage", name=name, owner=owner)

    def set_gui(self, handle, value) -> None:
        """What the browser sends when a GUI input changes (or a button is clicked: value True)."""
        self.send("GuiUpdateMessage", uuid=handle._impl.uuid, updates={"value": value})

    def received(self, type_: str, name: str | None = None, since: float = 0.0) -> list[dict]:
        with self._lock:
            return [
                m
                for m in self.messages
                if m.get("type") == type_ and m["_received"] >= since and (name is None or m.get("name") == name)
            ]

    def wait_received(
        self, type_: str, name: str | None = None, since: float = 0.0, timeout: float = 1.0, where=None
    ) -> list[dict]:
        """`received(...)` of the messages for which `where(m)` holds (default: all), blocking until
        there is one or `timeout` s pass: it waits on the reader thread instead of polling, so that
        clients waiting in the lab's own process (the benchmark's eight) leave the interpreter lock
        to the server while they wait."""
        end = time.monotonic() + timeout
        with self._arrived:
            while True:
                got = [
                    m
                    for m in self.messages
                    if m.get("type") == type_
                    and m["_received"] >= since
                    and (name is None or m.get("name") == name)
                    and (where is None or where(m))
                ]
                left = end - time.monotonic()
                if got or left <= 0:
                    return got
                self._arrived.wait(left)

    def close(self) -> None:
        self.ws.close()

"""The lab server's terminal log: one line a message on stderr, so that what a tab is told is also
on the terminal of whoever runs `radt-lab serve`."""

from __future__ import annotations

import sys


def log(msg: str) -> None:
    print(f"[radt-lab serve] {msg}", file=sys.stderr, flush=True)

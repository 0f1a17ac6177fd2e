"""Tags and a note per run, in the run's tags.json (the one file of a run that the user writes).

tag("recordings/a", "baseline"); tag("recordings/a", "baseline", remove=True)
note("recordings/a", "the paper's settings")
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

from radt.io import write_json
from radt.runs.read import check_run
from radt.runs.rundir import RunError

TAG_PATTERN = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.:+-]{0,63}")


def tag(run: str | Path, name: str, remove: bool = False) -> list[str]:
    """Add (or remove) a tag in the run's tags.json, written atomically; returns the run's tags."""
    run = Path(run)
    if not TAG_PATTERN.fullmatch(name):
        raise RunError(
            f"tag {name!r}: expected 1-64 letters, digits or _ . : + - (starting with a letter or digit), e.g. baseline"
        )
    rd = check_run(run)
    m = rd.read_marks()
    if remove:
        if name not in m["tags"]:
            raise RunError(f"tag {name!r}: {run.name} has no such tag (its tags: {', '.join(m['tags']) or 'none'})")
        m["tags"].remove(name)
    elif name not in m["tags"]:
        m["tags"].append(name)
    write_json(rd.tags, m)
    return m["tags"]


def note(run: str | Path, text: str) -> str:
    """Set the run's one note in tags.json (an empty text clears it), written atomically."""
    text = " ".join(str(text).split())  # one line: the table shows it in a column
    if len(text) > 2000:
        raise RunError(f"note of {len(text)} characters: expected at most 2000")
    rd = check_run(run)
    m: dict[str, Any] = rd.read_marks()
    m["note"] = text
    write_json(rd.tags, m)
    return text

"""Atomic file writes and provenance, shared by every stage that writes files.

A file is written under a temporary name in the same folder, fsynced, then renamed into place
(os.replace is atomic on POSIX), so a crash leaves either the old file or the new one, never half.
"""

from __future__ import annotations

import functools
import json
import os
import subprocess
import tempfile
from pathlib import Path
from typing import Any, Callable

import numpy as np


def atomic_write(path: str | Path, write: Callable[[Any], None], mode: str = "wb") -> Path:
    """Call `write(f)` on a temporary file beside `path`, then rename it to `path`."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, mode) as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600; give the file the usual permissions
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def json_default(o):
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def write_json(path: str | Path, obj: Any) -> Path:
    text = json.dumps(obj, indent=2, default=json_default)
    return atomic_write(path, lambda f: f.write(text), mode="w")


def torch_save(path: str | Path, obj: Any) -> Path:
    import torch

    return atomic_write(path, lambda f: torch.save(obj, f))


def fsync_dir(path: str | Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def package_versions() -> dict[str, str]:
    """Versions of the packages that shape results. Read once per process (a recording opens with
    them, and importlib.metadata scans site-packages each time: ~10 ms)."""
    return dict(_package_versions())


@functools.cache
def _package_versions() -> dict[str, str]:
    from importlib import metadata

    out = {}
    for name in (
        "radt-lab",
        "numpy",
        "torch",
        "gymnasium",
        "gymnasium-robotics",
        "mujoco",
        "rerun-sdk",
        "viser",
        "mcap",
        "foxglove-sdk",
        "concave-hull",
        "omegaconf",
    ):
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            pass
    return out


def git_revision(cwd: str | Path | None = None) -> str:
    """The repository's HEAD (with '+dirty' when the tree has changes), or 'unknown'.

    Asked once per process and directory: the code a process runs is the code it imported, and two
    git calls cost ~10 ms, paid by every recording that opens (the lab opens one per session)."""
    return _git_revision(str(Path(cwd or Path(__file__).resolve().parent).resolve()))


@functools.cache
def _git_revision(cwd: str) -> str:
    try:
        rev = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=cwd, capture_output=True, text=True, timeout=5
        ).stdout.strip()
        if not rev:
            return "unknown"
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"], cwd=cwd, capture_output=True, text=True, timeout=5
        ).stdout.strip()
        return rev + ("+dirty" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def flock_held(path: str | Path) -> bool | None:
    """Whether a live process holds an exclusive flock on `path` (None: no such file, or no flock on
    this platform). A shared probe, released at once; the OS drops a writer's lock with the process,
    so a killed writer never reads as holding it. The run folders' writer.lock and the recorders'
    own files are probed this one way."""
    try:
        import fcntl
    except ImportError:  # no flock (Windows): nothing can be said
        return None
    try:
        fd = os.open(str(path), os.O_RDONLY)
    except OSError:
        return None
    try:
        fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
    except OSError:
        return True
    finally:
        os.close(fd)  # closing drops the probe's shared lock
    return False

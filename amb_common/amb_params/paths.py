"""Output paths of the command-line tools, checked before any work (no ROS, no files left behind).

A tool that writes a file or a directory at the end of its work (a drop's JSON summary, a report,
bags) asks :func:`unwritable` first, so a path that cannot be written is refused with one line and
exit 2 before the work instead of a traceback after it. The check is a real one: a temporary file
is created and removed in the nearest directory that exists (``os.access`` says yes to root even
on ``/proc``), and nothing else is created.
"""
from __future__ import annotations

import os
import tempfile
from pathlib import Path

__all__ = ["unwritable", "existing_ancestor"]


def existing_ancestor(path: Path) -> Path:
    """The path itself if it exists, else its nearest existing parent (``.`` for a relative path)."""
    p = Path(os.path.abspath(path))
    while not p.exists() and p != p.parent:
        p = p.parent
    return p


def _probe(directory: Path) -> str | None:
    try:
        fd, name = tempfile.mkstemp(prefix=".amb-write-check-", dir=directory)
    except OSError as exc:
        return f"{directory} is not writable ({exc.strerror or exc})"
    os.close(fd)
    os.unlink(name)
    return None


def unwritable(path, kind: str = "file") -> str | None:
    """Why ``path`` cannot be written as a ``kind`` ("file" or "dir"), or None when it can.

    A file may exist (it is replaced) but not be a directory; a directory may exist (files are added
    to it) but not be a file. Missing parents are fine when the nearest existing one is a writable
    directory (the tool creates them when it writes).
    """
    if kind not in ("file", "dir"):
        raise ValueError(f"kind {kind!r}: accepted file or dir")
    p = Path(path)
    if str(path) == "":
        return "an empty path"
    if p.exists():
        if kind == "file" and p.is_dir():
            return f"{p} is a directory, not a file"
        if kind == "dir" and not p.is_dir():
            return f"{p} exists and is not a directory"
        if kind == "file" and not os.access(p, os.W_OK):
            return f"{p} is not writable"
        return _probe(p if kind == "dir" else p.parent)
    base = existing_ancestor(p)
    if not base.is_dir():
        return f"{base} is not a directory"
    return _probe(base)

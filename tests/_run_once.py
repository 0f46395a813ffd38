"""A session fixture's work done once per run, not once per xdist worker.

Each worker has its own session, so a session fixture that runs drops (the campaign tests'
sequential amb-drop reference, the DAQ tests' plant drops) would run them once per worker that
needs them. :func:`shared_dir` gives the run's directory for one such result: the first worker to
ask makes it (``make(path)``) while holding a file lock, the other waits for the lock and finds it
made. A run without workers makes it in its own tmp directory, as before.
"""
from __future__ import annotations

import fcntl
import shutil
from pathlib import Path
from typing import Callable

#: written last into a made directory: its presence says the work finished
DONE = ".made"


def run_root(tmp_path_factory) -> Path | None:
    """The directory the run's workers share (the parent of each worker's basetemp), or None when
    the run has no workers."""
    base = tmp_path_factory.getbasetemp()
    return base.parent if base.name.startswith("popen-gw") else None


def shared_dir(tmp_path_factory, name: str, make: Callable[[Path], None]) -> Path:
    """``root/name``, made by ``make`` exactly once per run (a directory ``make`` fills)."""
    root = run_root(tmp_path_factory)
    if root is None:
        path = tmp_path_factory.mktemp(name, numbered=False)
        make(path)
        return path
    path = root / name
    with open(root / f"{name}.lock", "a") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        try:
            if not (path / DONE).exists():
                shutil.rmtree(path, ignore_errors=True)        # a worker that failed half-way
                path.mkdir()
                make(path)
                (path / DONE).touch()
        finally:
            fcntl.flock(lock, fcntl.LOCK_UN)
    return path

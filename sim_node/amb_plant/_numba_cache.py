"""Keep numba's on-disk cache consistent with the source.

numba invalidates a cached function only when *its own* file changes, but a compiled caller
embeds its callees and the layout constants it read at compile time (model/layout.py). An edit
to the layout or the right-hand side would then leave the stepper's stale machine code in use.
We therefore key the cache directory on a hash of every source file of this package: any edit
gives a fresh cache, an unchanged tree reuses it. Base directory: $NUMBA_CACHE_DIR if set, else
~/.cache/amb_plant. Must run before any @njit(cache=True) decorator of the package executes.
"""
from __future__ import annotations

import hashlib
import importlib.util
import os
from pathlib import Path

import numba


def source_hash() -> str:
    root = Path(__file__).parent
    h = hashlib.sha256(numba.__version__.encode())
    for path in sorted(root.rglob("*.py")):
        h.update(path.relative_to(root).as_posix().encode())
        h.update(path.read_bytes())
    # compiled callees from outside the package (the embedded loop calls amb_control's PID)
    spec = importlib.util.find_spec("amb_control")
    for location in (spec.submodule_search_locations or []) if spec else []:
        for path in sorted(Path(location).glob("*compiled*.py")):
            h.update(path.name.encode())
            h.update(path.read_bytes())
    return h.hexdigest()[:16]


def configure() -> Path:
    base = os.environ.get("NUMBA_CACHE_DIR") or os.path.join(Path.home(), ".cache", "amb_plant")
    path = Path(base) / f"numba-{source_hash()}"
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError:
        return Path(numba.config.CACHE_DIR or "")
    numba.config.CACHE_DIR = str(path)
    return path


CACHE_DIR = configure()

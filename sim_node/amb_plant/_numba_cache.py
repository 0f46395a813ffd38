"""Keep numba's on-disk cache consistent with the source.

numba invalidates a cached function only when *its own* file changes, but a compiled caller
embeds its callees and the layout constants it read at compile time (model/layout.py). An edit
to the layout or the right-hand side would then leave the stepper's stale machine code in use.
We therefore key the cache directory on a hash of the compiled code's sources: every module of
this package with an ``@njit`` function, and every package module those import (transitively:
the constants they read at compile time, e.g. model/layout.py). An edit there gives a fresh
cache; an edit elsewhere (reports, CLIs, the campaign driver) and an unchanged tree reuse it.
Base directory: $NUMBA_CACHE_DIR if set, else ~/.cache/amb_plant. Must run before any
@njit(cache=True) decorator of the package executes.
"""
from __future__ import annotations

import ast
import hashlib
import importlib.util
import os
import re
from pathlib import Path

import numba


_NJIT = re.compile(r"^\s*@(numba\.)?njit\b", re.MULTILINE)
_PACKAGE = Path(__file__).parent


def _package_imports(path: Path) -> set[Path]:
    """Files of this package that ``path`` imports (relative or ``amb_plant.`` imports, any depth)."""
    here = path.relative_to(_PACKAGE).parent.parts
    out = set()
    for node in ast.walk(ast.parse(path.read_bytes(), str(path))):
        if isinstance(node, ast.ImportFrom) and node.level:
            base = list(here[:len(here) - (node.level - 1)]) + (node.module.split(".") if node.module else [])
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and (node.module or "").split(".")[0] == "amb_plant":
            base, names = node.module.split(".")[1:], [a.name for a in node.names]
        elif isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name.split(".")[0] == "amb_plant":
                    out |= _module_files(alias.name.split(".")[1:])
            continue
        else:
            continue
        out |= _module_files(base)
        for name in names:
            out |= _module_files(base + [name])
    return out


def _module_files(parts) -> set[Path]:
    module = _PACKAGE.joinpath(*parts)
    return {f for f in (module.with_suffix(".py"), module / "__init__.py") if parts and f.is_file()}


def compiled_sources() -> list[Path]:
    """The modules with @njit functions and the package modules they import, transitively."""
    todo = [p for p in _PACKAGE.rglob("*.py") if _NJIT.search(p.read_text())]
    seen: set[Path] = set()
    while todo:
        path = todo.pop()
        if path not in seen:
            seen.add(path)
            todo += _package_imports(path) - seen
    return sorted(seen)


def source_hash() -> str:
    h = hashlib.sha256(numba.__version__.encode())
    for path in compiled_sources():
        h.update(path.relative_to(_PACKAGE).as_posix().encode())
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

"""The numba cache key (amb_plant._numba_cache): every compiled module and what it reads at compile
time is in it, and nothing else, so an edit to a report or CLI does not cost a 10 s recompile and
an edit to the right-hand side or the state layout never leaves stale machine code in use."""
from __future__ import annotations

import importlib
import pkgutil
import shutil
from pathlib import Path

import numba.core.registry

import amb_plant
from amb_plant import _numba_cache


def _modules_with_compiled_functions() -> set[Path]:
    """Found another way than the cache module's text search: import every module of the package
    and look for numba dispatchers defined in it."""
    found = set()
    for info in pkgutil.walk_packages(amb_plant.__path__, "amb_plant."):
        module = importlib.import_module(info.name)
        for value in vars(module).values():
            if isinstance(value, numba.core.registry.CPUDispatcher) and value.py_func.__module__ == info.name:
                found.add(Path(module.__file__).resolve())
                break
    return found


def test_every_module_with_compiled_functions_is_in_the_key():
    sources = {p.resolve() for p in _numba_cache.compiled_sources()}
    compiled = _modules_with_compiled_functions()
    assert compiled, "the package has compiled functions"
    assert compiled <= sources, f"not in the cache key: {sorted(map(str, compiled - sources))}"
    # the layout constants the compiled code reads at compile time
    assert Path(amb_plant.__file__).parent.joinpath("model", "layout.py").resolve() in sources


def test_the_key_leaves_out_reports_and_the_campaign_driver():
    names = {p.relative_to(_numba_cache._PACKAGE).as_posix() for p in _numba_cache.compiled_sources()}
    for plain in ("report.py", "cli.py", "campaign/engine.py", "campaign/cli.py", "qualify_report.py"):
        assert plain not in names


def test_an_edit_to_a_report_keeps_the_key_and_one_to_the_layout_changes_it(tmp_path, monkeypatch):
    copy = tmp_path / "amb_plant"
    shutil.copytree(_numba_cache._PACKAGE, copy, ignore=shutil.ignore_patterns("__pycache__"))
    monkeypatch.setattr(_numba_cache, "_PACKAGE", copy)
    before = _numba_cache.source_hash()
    with open(copy / "report.py", "a") as f:
        f.write("\n# an edit to the report\n")
    assert _numba_cache.source_hash() == before
    with open(copy / "model" / "layout.py", "a") as f:
        f.write("\n# an edit to the layout\n")
    assert _numba_cache.source_hash() != before

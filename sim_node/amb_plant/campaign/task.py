"""The campaign's unit of work: one drop, a pure function of its inputs, run on a dask worker.

A :class:`DropTask` carries everything a worker needs and nothing it must find on its own disk:
the resolved parameter tree (the YAML mapping after the spec's ``set`` and the point's overrides,
in the file's units), catcher, seed, duration, tolerance and method. Its :attr:`~DropTask.key`
is a content hash of those inputs, of the point's coordinates (with the point's ``repeat``, the
number of earlier points of the spec with the same coordinates: rounded samples that coincide
are drops of their own, each with its row) and of the physics source (:func:`source_hash`), so
the same drop of the same code has the same key everywhere: a re-run finds it done, and dask
never runs two copies of it at once.

:func:`run_task` returns ``{"row": ..., "history": ...}``: the row holds the campaign
coordinates (one entry per grid / sampled key, named by the key), amb-drop's JSON summary
(:data:`amb_plant.summary.SUMMARY_KEYS`), the streamed metrics
(:func:`amb_plant.streamed_drop.metric_keys`) and the bookkeeping :data:`BOOKKEEPING_KEYS`.
"""
from __future__ import annotations

import functools
import hashlib
import json
import os
import resource
import socket
import subprocess
import tempfile
import time
from dataclasses import dataclass, field
from importlib import metadata
from pathlib import Path

import amb_control
import amb_params
import numpy as np
import yaml
from distributed import get_worker

from amb_params import load_parameters

from ..streamed_drop import Duration, run_streamed_drop
from ..truth import TRUTH_COLUMNS

#: keys every row ends with (after the coordinates, amb-drop's summary and the new metrics)
BOOKKEEPING_KEYS = ("after_drop_s", "coast_down_until_hz", "coast_down_max_s", "params_hash", "code_version",
                    "task_wall_s", "task_cpu_s", "worker", "worker_peak_rss_MB", "history_rows", "task_key")

_PLANT_ROOT = Path(__file__).resolve().parents[1]


def _physics_sources():
    """Source files that decide a drop's row: amb_plant (without the campaign's driver, report and
    CLI, and without amb-drop's CLI and report), this module, amb_control and amb_params."""
    skip = {"cli.py", "report.py"}
    files = [p for p in _PLANT_ROOT.rglob("*.py")
             if p.name not in skip and "campaign" not in p.relative_to(_PLANT_ROOT).parts[:-1]]
    files.append(Path(__file__).resolve())
    for pkg in (amb_control, amb_params):
        root = Path(pkg.__file__).resolve().parent
        files += [p for p in root.rglob("*") if p.suffix in (".py", ".yaml")]
    return sorted(set(files))


@functools.lru_cache(maxsize=1)
def source_hash() -> str:
    """sha256 (16 hex digits) of the physics sources (:func:`_physics_sources`)."""
    h = hashlib.sha256()
    for path in _physics_sources():
        h.update(path.name.encode())
        h.update(path.read_bytes())
    return h.hexdigest()[:16]


@functools.lru_cache(maxsize=1)
def code_version() -> str:
    """``git describe --always --dirty`` of the source tree (or the sim_node package version when
    it is not a git checkout) and the physics source hash, e.g. ``fa3ca8a-dirty src:1c2d...``."""
    try:
        run = subprocess.run(["git", "-C", str(_PLANT_ROOT), "describe", "--always", "--dirty", "--tags"],
                             capture_output=True, text=True, timeout=10)
        described = run.stdout.strip() if run.returncode == 0 else ""
    except (OSError, subprocess.TimeoutExpired):
        described = ""
    if not described:
        try:
            described = "sim_node " + metadata.version("sim_node")
        except metadata.PackageNotFoundError:
            described = "sim_node (unknown version)"
    return f"{described} src:{source_hash()}"


def canonical_hash(obj) -> str:
    """sha256 (20 hex digits) of the canonical JSON of ``obj`` (sorted keys, exact floats)."""
    text = json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()[:20]


@dataclass(frozen=True)
class DropTask:
    """One drop of a campaign (module docstring). ``point``: the coordinates as (key, value)
    pairs; ``params_tree``: the resolved YAML tree; ``params_hash``: its canonical hash."""

    point: tuple
    params_tree: dict = field(repr=False)
    params_hash: str
    catcher: str
    seed: int
    duration: Duration
    rtol: float | None = None
    method: str | None = None
    save_history: bool = False
    repeat: int = 0             # earlier points of the spec with the same coordinates

    @property
    def key(self) -> str:
        ident = {"point": [[k, v] for k, v in self.point], "repeat": self.repeat, "params": self.params_hash,
                 "catcher": self.catcher, "seed": self.seed, "duration": self.duration.as_dict(),
                 "rtol": self.rtol, "method": self.method, "source": source_hash()}
        return "drop-" + canonical_hash(ident)


def resolve_parameters(params_file, overrides):
    """(tree, hash) of the parameters ``load_parameters(params_file, overrides)`` gives; raises
    the loader's ParameterError (key, value, accepted range) for a bad override."""
    params = load_parameters(params_file, overrides)
    tree = params.raw_tree()
    return tree, canonical_hash(tree)


def make_task(point, tree, params_hash, catcher, seed, duration, rtol=None, method=None, save_history=False,
              repeat=0):
    return DropTask(tuple(point.items()) if isinstance(point, dict) else tuple(point), tree, params_hash,
                    catcher, int(seed), duration, rtol, method, save_history, int(repeat))


@functools.lru_cache(maxsize=32)
def _parameters_for(params_hash: str, tree_text: str):
    """Parameters from a tree's YAML text, loaded once per worker process and parameter set.

    The loader reads files: the tree goes through a private temporary file, so the worker needs
    no copy of the user's parameter file (a remote cluster has none)."""
    fd, path = tempfile.mkstemp(prefix=f"amb_params_{params_hash}_", suffix=".yaml")
    try:
        with os.fdopen(fd, "w") as f:
            f.write(tree_text)
        return load_parameters(path)
    finally:
        os.unlink(path)


def parameters_from_tree(tree: dict, params_hash: str):
    return _parameters_for(params_hash, yaml.safe_dump(tree, sort_keys=False))


def worker_name() -> str:
    """``host:pid`` of this process, with the dask worker's address when it runs in one."""
    where = f"{socket.gethostname()}:{os.getpid()}"
    try:
        return f"{where} {get_worker().address}"
    except ValueError:
        return where


def run_task(task: DropTask) -> dict:
    """Run one drop; ``{"row": dict, "history": dict or None}`` (module docstring)."""
    t0 = time.perf_counter()
    c0 = time.process_time()
    params = parameters_from_tree(task.params_tree, task.params_hash)
    drop = run_streamed_drop(params, task.catcher, task.seed, task.duration, task.rtol, task.method)
    d = task.duration
    row = dict(task.point)
    row.update(drop.summary)
    row.update(drop.metrics)
    row.update({
        "after_drop_s": None if d.coast_down else float(d.after_drop_s),
        "coast_down_until_hz": float(d.until_hz) if d.coast_down else None,
        "coast_down_max_s": float(d.max_s) if d.coast_down else None,
        "params_hash": task.params_hash,
        "code_version": code_version(),
        "task_wall_s": time.perf_counter() - t0,
        "task_cpu_s": time.process_time() - c0,
        "worker": worker_name(),
        "worker_peak_rss_MB": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
        "history_rows": drop.history_rows,
        "task_key": task.key,
    })
    history = None
    if task.save_history:
        r = drop.result
        windows = [(cb, w) for cb, ws in drop.windows.items() for w in ws]
        history = {
            "t": r.t, "t_cut": r.t_cut, "truth": r.truth, "columns": np.array(TRUTH_COLUMNS),
            "event_t": drop.events["t"], "event_kind": drop.events["kind"], "event_cb": drop.events["cb"],
            "event_kinds": np.array(drop.events["kinds"]),
            "whirl_cb": np.array([cb for cb, _ in windows], dtype=str),
            "whirl_t0": np.array([w.t0 for _, w in windows]), "whirl_t1": np.array([w.t1 for _, w in windows]),
            "whirl_contact_fraction": np.array([w.contact_fraction for _, w in windows]),
            "whirl_ratio": np.array([w.whirl_ratio for _, w in windows]),
            "whirl_class": np.array([w.kind for _, w in windows], dtype=str),
        }
    return {"row": row, "history": history}

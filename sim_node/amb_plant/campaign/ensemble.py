"""Seed ensembles (``amb-drop --ensemble``, ``--report [--sensitivity]``) on the campaign engine.

The same tasks and workers as ``amb-campaign``: :func:`run_ensembles` submits every drop of
several ensembles at once (so the sensitivity report keeps all cores busy across its variants)
and returns amb-drop's JSON summaries per ensemble, in seed order. One LocalCluster per process
serves every call (:func:`shared_engine`; closed at exit), so a script or a test that runs many
small ensembles starts the workers once.
"""
from __future__ import annotations

import atexit
import os
import sys

import numpy as np
from tqdm import tqdm

from ..streamed_drop import Duration
from ..summary import SUMMARY_KEYS
from .engine import Engine, TaskFailure
from .task import make_task, resolve_parameters

_ENGINES: dict[int, Engine] = {}


def shared_engine(processes: int | None = None) -> Engine:
    """The process's LocalCluster engine with ``processes`` workers (default: one per core)."""
    n = processes or os.cpu_count() or 1
    if n not in _ENGINES:
        for other in list(_ENGINES):          # one cluster at a time: the cores are the limit
            _ENGINES.pop(other).close()
        _ENGINES[n] = Engine(workers=n).__enter__()
    return _ENGINES[n]


@atexit.register
def _close_engines() -> None:
    for engine in list(_ENGINES.values()):
        engine.close()
    _ENGINES.clear()


def summary_of(row: dict) -> dict:
    """amb-drop's summary keys of a campaign row, and the report's temperature rise."""
    out = {k: row[k] for k in SUMMARY_KEYS}
    out["_max_temperature_rise_K"] = row["inner_race_temperature_rise_left_K"]
    return out


def run_ensembles(jobs, processes=None, progress=True):
    """``jobs``: list of (label, params_file, overrides, catcher, seeds, after_drop, rtol, method).
    Returns one list of summaries (seed order) per job. Raises RuntimeError on a failed drop."""
    tasks = []
    for label, params_file, overrides, catcher, seeds, after_drop, rtol, method in jobs:
        tree, phash = resolve_parameters(params_file, overrides)
        tasks.append([make_task({}, tree, phash, catcher, s, Duration(after_drop_s=float(after_drop)), rtol, method)
                      for s in seeds])
    flat = [t for group in tasks for t in group]
    engine = shared_engine(processes)
    bar = tqdm(total=len(flat), desc=jobs[0][0] if len(jobs) == 1 else "ensembles", unit="drop",
               file=sys.stderr, disable=not progress)
    rows = {}
    for task, outcome in engine.run(flat):
        if isinstance(outcome, TaskFailure):
            raise RuntimeError(f"drop {task.catcher} seed {task.seed} failed: {outcome}\n{outcome.text}")
        rows[task.key] = outcome["row"]
        bar.update(1)
    bar.close()
    return [[summary_of(rows[t.key]) for t in group] for group in tasks]


def run_ensemble(params_file, overrides, catcher, seeds, after_drop, rtol=None, method=None,
                 processes=None, progress=True, label=""):
    """Summaries of one drop per seed (amb-drop's JSON keys plus ``_max_temperature_rise_K``)."""
    job = (label or f"{catcher} ensemble", params_file, overrides, catcher, list(seeds), after_drop, rtol, method)
    return run_ensembles([job], processes, progress)[0]


def ensemble_statistics(summaries):
    """{key: {"median", "min", "max", "n"}} over the numeric keys of the summaries (None skipped)."""
    stats = {}
    for key in summaries[0]:
        vals = [s[key] for s in summaries if isinstance(s[key], (int, float)) and s[key] is not None
                and not isinstance(s[key], bool)]
        if key in ("seed",) or not vals:
            continue
        stats[key] = {"median": float(np.median(vals)), "min": float(np.min(vals)),
                      "max": float(np.max(vals)), "n": len(vals)}
    return stats

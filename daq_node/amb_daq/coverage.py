"""Which stretch of sim time a recording holds without a gap, and whether that covers its window.

A bag is *complete* when every control sample of its window ``[start, end]`` (s, sim time) is
in it: the rows (one per sample, spacing ``dt``) form one run without a gap that begins no later
than the first grid point at or after ``start`` and ends no earlier than the last one at or before
``end``. A run is contiguous while consecutive rows are at most 1.5 ``dt`` apart.

Used twice, on two routes: the recorder (:mod:`amb_daq.session`) from the spans of the batches it
wrote, for the bag's ``custom_data``; the analysis (:mod:`amb_daq.bagread`) from the rows it read
back from the bag.
"""
from __future__ import annotations

import math

import numpy as np

#: consecutive samples further apart than this many sample periods are a gap
GAP_FACTOR = 1.5


def runs_from_spans(spans) -> list[tuple[float, float, float]]:
    """Merge batch spans ``(t_first, t_last, dt)`` (s; ``dt`` the row spacing, None for a
    one-row batch) into contiguous runs ``(start, end, dt)``, sorted by start."""
    runs: list[list] = []
    dt_last = None
    for a, b, dt in sorted(spans, key=lambda s: (s[0], s[1])):
        dt = dt if dt else dt_last
        if dt:
            dt_last = dt
        if runs:
            cur = runs[-1]
            step = dt or cur[2]
            if b <= cur[1]:
                continue                                    # inside the run already (a duplicate)
            if step and a - cur[1] <= GAP_FACTOR * step:
                cur[1] = b
                cur[2] = cur[2] or step
                continue
        runs.append([a, b, dt])
    return [tuple(r) for r in runs]


def runs_from_times(t) -> list[tuple[float, float, float]]:
    """Contiguous runs ``(start, end, dt)`` of sample times ``t`` (s; dt = their median spacing)."""
    t = np.sort(np.asarray(t, dtype=float))
    if t.size == 0:
        return []
    if t.size == 1:
        return [(float(t[0]), float(t[0]), None)]
    d = np.diff(t)
    d = d[d > 0]
    dt = float(np.median(d)) if d.size else None
    if not dt:
        return [(float(t[0]), float(t[-1]), None)]
    cut = np.flatnonzero(np.diff(t) > GAP_FACTOR * dt)
    starts = np.r_[0, cut + 1]
    ends = np.r_[cut, t.size - 1]
    return [(float(t[i]), float(t[j]), dt) for i, j in zip(starts, ends)]


def window_coverage(runs, start: float, end: float) -> dict:
    """The run that overlaps ``[start, end]`` most, and whether it holds every sample of it.

    Returns ``covered_from_s``, ``covered_to_s`` (None when no run overlaps the window) and
    ``complete``: the run reaches within less than one sample period of both window ends, so
    no grid point inside the window is missing.
    """
    best, overlap = None, -math.inf
    for a, b, dt in runs:
        ov = min(b, end) - max(a, start)
        if ov > overlap:
            best, overlap = (a, b, dt), ov
    if best is None or overlap < 0:
        return {"covered_from_s": None, "covered_to_s": None, "complete": False}
    a, b, dt = best
    step = dt or 0.0
    tol = step * (1.0 - 1e-6)
    complete = a < start + tol or a <= start
    complete = complete and (b > end - tol or b >= end)
    return {"covered_from_s": a, "covered_to_s": b, "complete": bool(complete)}

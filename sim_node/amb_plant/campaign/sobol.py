"""First and total Sobol indices of a campaign sampled with ``sample.method: sobol`` (SALib).

The spec's Saltelli-Sobol design (:func:`amb_plant.campaign.sampling.sobol_design`) is rebuilt
from the spec the campaign ran (DIR/campaign.json), the drops are matched to its points by
their coordinates, and per catcher and metric the model output of a point is the **median over
its seeds** (the drops are chaotic: one seed's figure is one draw; the median is the ensemble's
statistic). :func:`SALib.analyze.sobol.analyze` then gives S1 (the share of the output's
variance a key explains alone) and ST (alone and with the others), with the 95 % bootstrap
half-widths SALib reports. A metric that is missing at a point of the design is left out, with
the reason.
"""
from __future__ import annotations

import math

import numpy as np
import yaml
from SALib.analyze import sobol as salib_sobol

from .sampling import sobol_design, sobol_problem


def sobol_spec(info: dict):
    """(ranges, n, seed) of a campaign whose spec samples with method sobol, else None."""
    try:
        spec = yaml.safe_load(info.get("spec") or "") or {}
    except yaml.YAMLError:
        return None
    sample = spec.get("sample") if isinstance(spec, dict) else None
    if not isinstance(sample, dict) or sample.get("method") != "sobol":
        return None
    ranges = {k: (float(v[0]), float(v[1])) for k, v in sample["ranges"].items()}
    return ranges, int(sample["n"]), int(sample.get("seed", 0))


def sobol_indices(rows_by_point, ranges, n, seed, metric, n_boot=1000, rng_seed=0):
    """{key: {S1, S1_conf, ST, ST_conf}} of ``metric`` or (None, reason).

    ``rows_by_point(point_tuple)`` -> the metric's values over seeds at that point."""
    design = sobol_design(ranges, n, seed)
    y = np.empty(design.shape[0])
    for i, row in enumerate(design):
        vals = np.asarray([v for v in rows_by_point(tuple(float(x) for x in row)) if v is not None], dtype=float)
        vals = vals[np.isfinite(vals)]
        if vals.size == 0:
            return None, f"no value at design point {i} ({dict(zip(ranges, map(float, row)))})"
        y[i] = float(np.median(vals))
    if np.ptp(y) == 0:
        return None, "the same value at every point (no variance to share out)"
    res = salib_sobol.analyze(sobol_problem(ranges), y, calc_second_order=False, num_resamples=n_boot,
                              conf_level=0.95, seed=rng_seed)
    out = {}
    for j, key in enumerate(ranges):
        out[key] = {name: _f(res[name][j]) for name in ("S1", "S1_conf", "ST", "ST_conf")}
    return out, None


def _f(v):
    v = float(v)
    return v if math.isfinite(v) else None

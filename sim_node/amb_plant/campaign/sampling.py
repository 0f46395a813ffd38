"""Points of a study: full-factorial grids and random / Latin-hypercube / Sobol samples of ranges.

A point is a mapping ``{yaml key: value}`` of parameter overrides. Sampling is reproducible: the
same ``seed`` gives the same points (numpy's PCG64 via ``default_rng``; Latin hypercube from
``scipy.stats.qmc.LatinHypercube``, one sample per stratum of each range; ``sobol``: SALib's
Saltelli-Sobol design for Sobol indices, :func:`sobol_design`, N (d + 2) points for base N and d
keys, in the order :func:`amb_plant.campaign.sobol.sobol_indices` analyses them).
"""
from __future__ import annotations

import itertools

import numpy as np
from SALib.sample import sobol as salib_sobol
from scipy.stats import qmc

SAMPLE_METHODS = ("random", "lhs", "sobol")


def full_factorial(grid: dict) -> list[dict]:
    """Every combination of the grid's values, the first key varying slowest."""
    if not grid:
        return [{}]
    keys = list(grid)
    return [dict(zip(keys, combo)) for combo in itertools.product(*(grid[k] for k in keys))]


def sample_ranges(ranges: dict, n: int, method: str, seed: int, integer_keys=()) -> list[dict]:
    """``n`` points inside ``ranges`` ({key: (low, high)}), uniformly at random (``random``) or
    one per stratum of every range (``lhs``), or the Saltelli-Sobol design of base ``n``
    (``sobol``: n (d + 2) points, no rounding: the spec refuses integer keys for it). Keys in ``integer_keys`` are rounded to whole
    numbers."""
    keys = list(ranges)
    if method == "sobol":
        return [dict(zip(keys, map(float, row))) for row in sobol_design(ranges, n, seed)]
    low = np.array([float(ranges[k][0]) for k in keys])
    high = np.array([float(ranges[k][1]) for k in keys])
    rng = np.random.default_rng(seed)
    if method == "random":
        unit = rng.random((n, len(keys)))
    elif method == "lhs":
        unit = qmc.LatinHypercube(d=len(keys), rng=rng).random(n)
    else:
        raise ValueError(f"sample method {method!r}: choose one of {', '.join(SAMPLE_METHODS)}")
    values = low + unit * (high - low)
    points = []
    for row in values:
        point = {}
        for k, v in zip(keys, row):
            point[k] = int(round(v)) if k in integer_keys else float(v)
        points.append(point)
    return points


def sobol_problem(ranges: dict) -> dict:
    """SALib's problem definition of ``ranges`` ({key: (low, high)})."""
    keys = list(ranges)
    return {"num_vars": len(keys), "names": keys, "bounds": [[float(ranges[k][0]), float(ranges[k][1])] for k in keys]}


def sobol_design(ranges: dict, n: int, seed: int) -> np.ndarray:
    """The (n (d + 2), d) Saltelli-Sobol design of SALib (first and total order indices only,
    scrambled Sobol sequence seeded by ``seed``); ``n`` a power of two."""
    return salib_sobol.sample(sobol_problem(ranges), n, calc_second_order=False, scramble=True, seed=seed)

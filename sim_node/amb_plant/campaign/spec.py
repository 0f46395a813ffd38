"""The study spec (YAML), checked whole before anything runs.

    catcher: [ddcb, sdcb]            # one or a list
    seeds: [1, 2, 3]                 # a list, or a count N (seeds 0..N-1)
    after_drop_s: 0.5                # or coast_down: {until_hz: 10, max_s: 120, history_rate_hz: 1000}
    params_file: null                # default paper.yaml; a path is relative to the spec's folder
    set: {}                          # fixed overrides, paper.yaml keys in the file's units
    grid:                            # full factorial over paper.yaml keys
      contact.mu_dynamic: [0.05, 0.1]
    sample:                          # optional: points drawn inside ranges (times the grid)
      method: lhs                    # lhs (Latin hypercube), random, or sobol (Sobol indices:
                                     # n a power of two, n (d + 2) points, no grid beside it)
      n: 16
      seed: 1
      ranges: {rotor.unbalance_eccentricity_mm: [0.002, 0.012]}

Every parameter value goes through the parameter loader (:func:`amb_params.load_parameters`),
so a value is accepted exactly when ``amb-drop --set`` would accept it, with the loader's range
checks and relations (e.g. mu_static >= mu_dynamic, checked per point). A problem raises
:class:`SpecError` with one line that names the entry (``grid.contact.mu_dynamic[2]``, ``seeds``,
``coast_down.until_hz``...), the value and what is accepted.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import yaml

from amb_params import ParameterError

from ..streamed_drop import Duration
from .sampling import SAMPLE_METHODS, full_factorial, sample_ranges
from .task import canonical_hash, make_task, resolve_parameters

SPEC_KEYS = ("catcher", "seeds", "after_drop_s", "coast_down", "params_file", "set", "grid", "sample")
COAST_DOWN_KEYS = ("until_hz", "max_s", "history_rate_hz")
SAMPLE_KEYS = ("method", "n", "seed", "ranges")
CATCHERS = ("ddcb", "sdcb")
MAX_AFTER_DROP_S = 10.0        # as amb-drop: fixed-length drops keep every output row
MAX_COAST_DOWN_S = 3600.0


class SpecError(ValueError):
    """The spec cannot be run; the message is one line naming the entry."""


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _number(entry, v, low, high, unit, closed_low=False):
    if isinstance(v, str):
        try:         # YAML 1.1 reads 1e-3 as a string; accept it as YAML 1.2 would
            v = float(v)
        except ValueError:
            pass
    if not _is_number(v):
        raise SpecError(f"{entry} = {v!r} has the wrong type: accepted a number ({unit})")
    ok_low = v >= low if closed_low else v > low
    if not (math.isfinite(v) and ok_low and v <= high):
        raise SpecError(f"{entry} = {v!r} is out of range: accepted {'[' if closed_low else '('}{low:g}, "
                        f"{high:g}] {unit}")
    return float(v)


def _whole(entry, v, low, what="a whole number"):
    if isinstance(v, bool) or not isinstance(v, int):
        raise SpecError(f"{entry} = {v!r} has the wrong type: accepted {what}")
    if v < low:
        raise SpecError(f"{entry} = {v!r} is out of range: accepted >= {low}")
    return v


@dataclass(frozen=True)
class Campaign:
    """A checked spec: the points (override dicts), catchers, seeds and duration."""

    source: str
    points: tuple
    coordinates: tuple          # the keys that vary (grid keys, then sampled keys)
    catchers: tuple
    seeds: tuple
    duration: Duration
    params_file: str | None
    fixed: dict
    resolved: tuple             # per point: (tree, params hash), from the loader

    def tasks(self, save_history=False):
        """Every drop of the study: per point, per catcher, per seed (a point equal to an earlier one
        is a drop of its own: its ``repeat`` counts the earlier ones)."""
        out = []
        seen: dict = {}
        for point, (tree, phash) in zip(self.points, self.resolved):
            coords = canonical_hash([[k, v] for k, v in point.items()])
            repeat = seen.get(coords, 0)
            seen[coords] = repeat + 1
            for cb in self.catchers:
                for seed in self.seeds:
                    out.append(make_task(point, tree, phash, cb, seed, self.duration, save_history=save_history,
                                         repeat=repeat))
        return out


def load_spec(path) -> Campaign:
    """Read and check a spec file (SpecError on any problem; nothing is run)."""
    path = Path(path)
    try:
        spec = yaml.safe_load(path.read_text())
    except OSError as exc:
        raise SpecError(f"cannot read the spec {path}: {exc.strerror}") from None
    except yaml.YAMLError as exc:
        raise SpecError(f"the spec {path} is not valid YAML: {' '.join(str(exc).split())}") from None
    return check_spec(spec, base_dir=path.parent, source=str(path))


def check_spec(spec, base_dir=Path("."), source="<spec>") -> Campaign:
    if not isinstance(spec, dict):
        raise SpecError("the spec must be a mapping of the keys " + ", ".join(SPEC_KEYS))
    for key in spec:
        if key not in SPEC_KEYS:
            raise SpecError(f"unknown spec key {key!r}: accepted keys are {', '.join(SPEC_KEYS)}")

    catchers = spec.get("catcher", list(CATCHERS))
    if isinstance(catchers, str):
        catchers = [catchers]
    if not isinstance(catchers, list) or not catchers:
        raise SpecError(f"catcher = {catchers!r} has the wrong type: accepted ddcb, sdcb or a list of them")
    for i, cb in enumerate(catchers):
        if cb not in CATCHERS:
            raise SpecError(f"catcher[{i}] = {cb!r} is not accepted: choose ddcb or sdcb")
    if len(set(catchers)) != len(catchers):
        raise SpecError(f"catcher = {catchers!r} names a catcher twice")

    seeds = spec.get("seeds", 1)
    if isinstance(seeds, list):
        if not seeds:
            raise SpecError("seeds is empty: give a list of seeds or a count")
        seeds = [_whole(f"seeds[{i}]", s, 0, "a whole number >= 0") for i, s in enumerate(seeds)]
        if len(set(seeds)) != len(seeds):
            raise SpecError(f"seeds = {seeds!r} repeats a seed")
    elif isinstance(seeds, int) and not isinstance(seeds, bool):
        seeds = list(range(_whole("seeds", seeds, 1, "a list of seeds or a count >= 1")))
    else:
        raise SpecError(f"seeds = {seeds!r} has the wrong type: accepted a list of whole numbers or a count")

    if "after_drop_s" in spec and "coast_down" in spec:
        raise SpecError("after_drop_s and coast_down are both given: choose one")
    coast = spec.get("coast_down")
    if coast is not None:
        if not isinstance(coast, dict):
            raise SpecError(f"coast_down = {coast!r} has the wrong type: accepted a mapping of "
                            + ", ".join(COAST_DOWN_KEYS))
        for key in coast:
            if key not in COAST_DOWN_KEYS:
                raise SpecError(f"unknown key coast_down.{key}: accepted {', '.join(COAST_DOWN_KEYS)}")
        for key in ("until_hz", "max_s"):
            if key not in coast:
                raise SpecError(f"coast_down.{key} is missing")
        until = _number("coast_down.until_hz", coast["until_hz"], 0.0, 800.0, "Hz")
        max_s = _number("coast_down.max_s", coast["max_s"], 0.0, MAX_COAST_DOWN_S, "s")
        rate = _number("coast_down.history_rate_hz", coast.get("history_rate_hz", 1000.0), 1.0, 1e6, "Hz", True)
        duration = Duration(after_drop_s=None, until_hz=until, max_s=max_s, history_rate_hz=rate)
    else:
        duration = Duration(after_drop_s=_number("after_drop_s", spec.get("after_drop_s", 0.5), 0.0,
                                                 MAX_AFTER_DROP_S, "s"))

    params_file = spec.get("params_file")
    if params_file is not None:
        if not isinstance(params_file, str):
            raise SpecError(f"params_file = {params_file!r} has the wrong type: accepted a path or null")
        p = Path(params_file)
        params_file = str(p if p.is_absolute() else (Path(base_dir) / p).resolve())

    fixed = spec.get("set") or {}
    if not isinstance(fixed, dict):
        raise SpecError(f"set = {fixed!r} has the wrong type: accepted a mapping of paper.yaml keys to values")
    try:
        resolve_parameters(params_file, {})
    except ParameterError as exc:
        raise SpecError(f"params_file: {exc}") from None
    try:
        resolve_parameters(params_file, fixed)
    except ParameterError as exc:
        raise SpecError(f"set: {exc}") from None

    grid = spec.get("grid")
    if grid is None:
        grid = {}
    elif not isinstance(grid, dict):
        raise SpecError(f"grid = {grid!r} has the wrong type: accepted a mapping of paper.yaml keys to lists")
    elif not grid:
        raise SpecError("grid is empty: give at least one key with a list of values, or leave grid out")
    for key, values in grid.items():
        entry = f"grid.{key}"
        if key in fixed:
            raise SpecError(f"{entry} is also in set: a key is either fixed or varied")
        if not isinstance(values, list):
            raise SpecError(f"{entry} = {values!r} has the wrong type: accepted a list of values")
        if not values:
            raise SpecError(f"{entry} is empty: give at least one value")
        if len({repr(v) for v in values}) != len(values):
            raise SpecError(f"{entry} = {values!r} repeats a value")
        for i, v in enumerate(values):
            if isinstance(v, (list, dict)) or v is None:
                raise SpecError(f"{entry}[{i}] = {v!r} has the wrong type: accepted a single value")
            try:
                resolve_parameters(params_file, {**fixed, key: v})
            except ParameterError as exc:
                raise SpecError(f"{entry}[{i}]: {exc}") from None

    samples = [{}]
    sampled_keys = []
    if "sample" in spec:
        samples, sampled_keys = _check_sample(spec["sample"], params_file, fixed, grid)

    points = []
    for g in full_factorial(grid):
        for s in samples:
            points.append({**g, **s})
    resolved = []
    spin_key = "rotor.spin_speed_hz"
    for point in points:
        try:
            tree, phash = resolve_parameters(params_file, {**fixed, **point})
        except ParameterError as exc:
            raise SpecError(f"grid point {point}: {exc}") from None
        if duration.coast_down:
            spin = float(tree["rotor"]["spin_speed_hz"])
            if not duration.until_hz < spin:
                raise SpecError(f"coast_down.until_hz = {duration.until_hz:g} must lie below the spin speed "
                                f"{spin_key} = {spin:g} Hz (point {point})")
        resolved.append((tree, phash))
    return Campaign(source, tuple(points), tuple(list(grid) + sampled_keys), tuple(catchers), tuple(seeds),
                    duration, params_file, dict(fixed), tuple(resolved))


def _check_sample(sample, params_file, fixed, grid):
    if not isinstance(sample, dict):
        raise SpecError(f"sample = {sample!r} has the wrong type: accepted a mapping of {', '.join(SAMPLE_KEYS)}")
    for key in sample:
        if key not in SAMPLE_KEYS:
            raise SpecError(f"unknown key sample.{key}: accepted {', '.join(SAMPLE_KEYS)}")
    for key in ("n", "ranges"):
        if key not in sample:
            raise SpecError(f"sample.{key} is missing")
    method = sample.get("method", "lhs")
    if method not in SAMPLE_METHODS:
        raise SpecError(f"sample.method = {method!r} is not accepted: choose {' or '.join(SAMPLE_METHODS)}")
    n = _whole("sample.n", sample["n"], 1)
    if method == "sobol":
        if grid:
            raise SpecError("sample.method = 'sobol' cannot be combined with a grid: the Sobol indices need the "
                            "design alone (put the grid keys in set, or in sample.ranges)")
        if n & (n - 1):
            raise SpecError(f"sample.n = {n} is not accepted for sample.method sobol: a power of two (base N of "
                            "the Saltelli design, which has N (d + 2) points)")
    seed = _whole("sample.seed", sample.get("seed", 0), 0)
    ranges = sample["ranges"]
    if not isinstance(ranges, dict):
        raise SpecError(f"sample.ranges = {ranges!r} has the wrong type: accepted a mapping of keys to [low, high]")
    if not ranges:
        raise SpecError("sample.ranges is empty: give at least one key with [low, high]")
    base, _ = resolve_parameters(params_file, fixed)
    integer_keys = set()
    checked = {}
    for key, rng in ranges.items():
        entry = f"sample.ranges.{key}"
        if key in fixed or key in grid:
            raise SpecError(f"{entry} is also in {'set' if key in fixed else 'grid'}: a key is fixed, on the "
                            "grid or sampled")
        if not (isinstance(rng, list) and len(rng) == 2 and all(_is_number(v) for v in rng)):
            raise SpecError(f"{entry} = {rng!r} has the wrong type: accepted [low, high], two numbers")
        low, high = rng
        if not low < high:
            raise SpecError(f"{entry} = {rng!r}: low must be below high")
        try:
            current = _tree_value(base, key)
        except (KeyError, TypeError):
            current = None          # an unknown key: the loader names it below
        if isinstance(current, (bool, str)):
            raise SpecError(f"{entry}: {key} is not a number and cannot be sampled; put its values on the grid")
        for i, v in enumerate(rng):
            try:
                resolve_parameters(params_file, {**fixed, key: v})
            except ParameterError as exc:
                raise SpecError(f"{entry}[{i}]: {exc}") from None
        if isinstance(current, int) and all(isinstance(v, int) for v in rng):
            if method == "sobol":
                raise SpecError(f"{entry}: {key} is a whole number; the Sobol design needs continuous keys "
                                "(rounding breaks its pairs of points)")
            integer_keys.add(key)
        checked[key] = (low, high)
    return sample_ranges(checked, n, method, seed, integer_keys), list(checked)


def _tree_value(tree, dotted):
    node = tree
    for part in dotted.split("."):
        node = node[part]
    return node

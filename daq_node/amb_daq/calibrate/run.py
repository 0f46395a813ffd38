"""The calibration's rounds on the campaign engine: designs of drops, fits, the check at the fit.

:func:`calibrate` runs ``rounds`` Sobol designs (:mod:`amb_daq.calibrate.fit`), each point with
the same ``seeds``, on an :class:`amb_plant.campaign.engine.Engine` (a LocalCluster or the user's
scheduler), then one more ensemble at the fitted values: its medians against the targets are
the misfit the result reports (real drops, not the response surface), and its traces are the
model's side of the report's figures.
"""
from __future__ import annotations

import math
import sys
import time

import numpy as np
from tqdm import tqdm

from amb_plant.campaign.engine import TaskFailure
from amb_plant.campaign.task import make_task, resolve_parameters
from amb_plant.streamed_drop import Duration

from .figures import FIGURES
from .fit import fit_with_bootstrap, sobol_points
from .model import MeasuredDropTask, run_measured_drop

FIGURE_NAMES = tuple(FIGURES)


class CalibrationError(RuntimeError):
    """A drop of the calibration failed (the message names it)."""


def _tasks(points, keys, catcher, seeds, after_drop_s, instruments, params_file):
    out = []
    inst = tuple(sorted(instruments.items()))
    for p in points:
        over = {k.key: float(v) for k, v in zip(keys, p)}
        tree, phash = resolve_parameters(params_file, over)
        for s in seeds:
            drop = make_task(over, tree, phash, catcher, s, Duration(after_drop_s=after_drop_s))
            out.append(MeasuredDropTask(drop, inst, after_drop_s))
    return out


def run_points(engine, points, keys, catcher, seeds, after_drop_s, instruments, params_file, bar):
    """(values (points, seeds, figures), traces per seed of the first point) of the drops."""
    tasks = _tasks(points, keys, catcher, seeds, after_drop_s, instruments, params_file)
    found = {}
    for task, outcome in engine.run(tasks, function=run_measured_drop):
        if isinstance(outcome, TaskFailure):
            raise CalibrationError(f"drop {task.catcher} seed {task.seed} at {dict(task.point)} failed: "
                                   f"{outcome}\n{outcome.text}")
        found[task.key] = outcome
        bar.update(1)
    values = np.full((len(points), len(seeds), len(FIGURE_NAMES)), math.nan)
    first = []
    for i, task in enumerate(tasks):
        p, s = divmod(i, len(seeds))
        figs = found[task.key]["figures"]
        values[p, s] = [figs[n] for n in FIGURE_NAMES]
        if p == 0:
            first.append(found[task.key]["traces"])
    return values, first


def calibrate(engine, targets, keys, catcher, seeds, after_drop_s, points=8, rounds=2, n_boot=200,
              params_file=None, rng_seed=0, progress=True, say=None) -> dict:
    """The calibration (module docstring); returns the result mapping calibration.json holds,
    with the model's traces at the fit under ``_model_traces``. ``say(text)`` reports each round
    (default: a line on stderr above the progress bar)."""
    say = say or (lambda text: tqdm.write(text, file=sys.stderr))
    d = len(keys)
    target = np.array([targets.figures.get(n, (math.nan, None))[0] for n in FIGURE_NAMES], dtype=float)
    target_sigma = [targets.figures.get(n, (math.nan, None))[1] for n in FIGURE_NAMES]
    total = (rounds * points + 1) * len(seeds)
    bar = tqdm(total=total, desc="calibration drops", unit="drop", file=sys.stderr, disable=not progress)
    started = time.time()
    box = np.array([[0.0, 1.0]] * d)
    xs, vals, history = [], [], []
    best = minima = sig = None
    for r in range(rounds):
        unit = sobol_points(points, d, box, rng_seed + r)
        real = np.column_stack([k.from_unit(unit[:, j]) for j, k in enumerate(keys)])
        bar.set_description(f"round {r + 1}/{rounds}")
        v, _ = run_points(engine, real, keys, catcher, seeds, after_drop_s, targets.instruments, params_file, bar)
        xs.append(unit)
        vals.append(v)
        x_all, v_all = np.vstack(xs), np.concatenate(vals)
        if r > 0:        # fit in the refined box when it holds enough points for a quadratic
            inside = np.all((x_all >= box[:, 0] - 1e-12) & (x_all <= box[:, 1] + 1e-12), axis=1)
            if inside.sum() >= (d + 1) * (d + 2) // 2 + 2:
                x_all, v_all = x_all[inside], v_all[inside]
        best, minima, sig = fit_with_bootstrap(x_all, v_all, target, target_sigma, n_boot, rng_seed + 100 * r)
        if best is None:
            bar.close()
            raise CalibrationError("no target figure is shown by the model's drops in the search box "
                                   f"(figures of the first point: {dict(zip(FIGURE_NAMES, v[0, 0]))})")
        lo, hi = (np.percentile(minima, [2.5, 97.5], axis=0) if len(minima) else (best.unit, best.unit))
        history.append({"round": r + 1, "points": points, "box": box.tolist(),
                        "fitted": {k.key: float(k.from_unit(best.unit[j])) for j, k in enumerate(keys)},
                        "ci95": {k.key: [float(k.from_unit(lo[j])), float(k.from_unit(hi[j]))]
                                 for j, k in enumerate(keys)}, "chi2_surface": best.chi2})
        say(f"amb-calibrate: round {r + 1}: " + ", ".join(
            f"{k.key} = {k.from_unit(best.unit[j]):.4g} [{k.from_unit(lo[j]):.4g}, {k.from_unit(hi[j]):.4g}]"
            for j, k in enumerate(keys)))
        w = np.maximum(hi - lo, 0.1)
        box = np.column_stack((np.clip(lo - 0.5 * w, 0, 1), np.clip(hi + 0.5 * w, 0, 1)))
    bar.set_description("at the fit")
    fitted = np.array([k.from_unit(best.unit[j]) for j, k in enumerate(keys)])
    check, model_traces = run_points(engine, fitted[None, :], keys, catcher, seeds, after_drop_s,
                                     targets.instruments, params_file, bar)
    bar.close()
    wall = time.time() - started
    with np.errstate(all="ignore"):
        med = np.nanmedian(check[0], axis=0)
    lo, hi = np.percentile(minima, [2.5, 97.5], axis=0) if len(minima) else (best.unit, best.unit)
    misfit = {}
    for f, name in enumerate(FIGURE_NAMES):
        if not math.isfinite(target[f]):
            continue
        z = (med[f] - target[f]) / sig[f] if sig[f] > 0 and math.isfinite(med[f]) else math.nan
        misfit[name] = {"target": float(target[f]), "target_sigma": target_sigma[f], "model_median": _f(med[f]),
                        "model_seeds": [_f(v) for v in check[0, :, f]], "sigma": float(sig[f]), "z": _f(z),
                        "surface": _f(best.model[f])}
    n_drops = total
    return {
        "source": targets.source, "source_kind": targets.kind, "catcher": catcher, "seeds": list(seeds),
        "after_drop_s": after_drop_s,
        "search": {k.key: [k.low, k.high] for k in keys},
        "fitted": {k.key: {"value": float(fitted[j]), "ci95": [float(k.from_unit(lo[j])), float(k.from_unit(hi[j]))]}
                   for j, k in enumerate(keys)},
        "misfit": misfit,
        "chi2": _f(sum(m["z"] ** 2 for m in misfit.values() if m["z"] is not None)),
        "drops": n_drops, "rounds": history, "bootstrap": {"resamples": len(minima), "asked": n_boot},
        "wall_s": wall, "drops_per_hour": 3600.0 * n_drops / max(wall, 1e-9),
        "workers": engine.n_workers(),
        "_model_traces": model_traces,
    }


def _f(v):
    v = float(v)
    return v if math.isfinite(v) else None

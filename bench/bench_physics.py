"""Benchmark of the plant (issue: sim_node physics). Prints what it measured; asserts nothing.

1. Full model (DDCB, both catcher bearings, every ball, stick/slip), 0.5 s after the cut:
   simulated seconds per wall second (one process, one core), for three seeds (the drop is
   chaotic, so each takes its own number of steps) and their median.
2. numba: cold compile time (empty cache) and warm cache load, each in a fresh process.
3. Our stepper vs scipy.integrate.solve_ivp (RK45, LSODA) driving the same compiled right-hand
   side over the first 20 ms after the cut, same rtol and atol vector, same event handling.
   Every run starts from the same state at the cut; the fastest of several repeats is kept.
4. Our stepper vs solve_ivp(RK45) with the right-hand side as plain Python/numpy
   (NUMBA_DISABLE_JIT=1, in a subprocess) over the same 20 ms.

Usage: python bench/bench_physics.py [--quick]
"""
from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
import time

import numpy as np

WINDOW = 0.02
DROP_SEEDS = (1, 2, 3)


def _pin_one_core():
    try:
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
    except (AttributeError, OSError):
        pass


def state_at_cut(catcher="ddcb", seed=1):
    """A plant levitated at 200 Hz and cut at the lowest orbit point (as amb-drop does)."""
    from amb_plant import load_parameters
    from amb_plant.scenario import cut_at_lowest_point, levitate, prepare_levitated
    params = load_parameters()
    plant, ctrl = prepare_levitated(params, catcher, seed)
    levitate(plant, ctrl, params.simulation.levitation)
    cut_at_lowest_point(plant, ctrl)
    return params, plant


def clone(plant):
    """An independent copy of a plant's full state (to repeat a measurement from the same cut)."""
    from amb_plant import Plant
    twin = Plant(plant.params, plant.catcher, seed=plant.seed, rtol=plant.rtol, method=plant.method)
    twin.set_state(plant.y)
    twin.t, twin.h = plant.t, plant.h
    twin.mode[:] = plant.mode
    twin.set_input(plant.u[:4], plant.u[4:8])
    return twin


def best_of(repeats, run):
    """Run ``run()`` (returning a tuple whose first entry is wall seconds) and keep the fastest."""
    return min((run() for _ in range(repeats)), key=lambda r: r[0])


def ours(plant, duration):
    stats0 = plant.stats.copy()
    t0 = plant.t
    w = time.perf_counter()
    plant.advance(t0 + duration)
    wall = time.perf_counter() - w
    d = plant.stats - stats0
    return wall, int(d[0]), int(d[1]), len(plant.events)


def rhs_alone(plant, duration, chunk=1e-3, repeats=5):
    """Microseconds per evaluation of the right-hand side alone (no stepper, no events): the
    states of this drop every ``chunk`` s, with their contact modes, evaluated in one compiled
    loop (stepper.evaluate_batch), 40 passes, the fastest of ``repeats``."""
    from amb_plant.integrate import stepper as S
    from amb_plant.model import layout as L
    twin = clone(plant)
    ts, ys, modes = [], [], []
    t_end = twin.t + duration
    while twin.t < t_end - 1e-12:
        twin.advance(min(twin.t + chunk, t_end))
        ts.append(twin.t)
        ys.append(twin.y.copy())
        modes.append(twin.mode.copy())
    passes = 40
    ts = np.tile(np.array(ts), passes)
    ys = np.tile(np.array(ys), (passes, 1))
    modes = np.tile(np.array(modes, dtype=twin.mode.dtype), (passes, 1))
    aux = np.empty((len(ts), L.N_AUX))
    S.evaluate_batch(ts[:2], ys[:2], twin.p, twin.u, modes[:2], aux[:2])     # compiled / loaded
    best = math.inf
    for _ in range(repeats):
        w = time.perf_counter()
        S.evaluate_batch(ts, ys, twin.p, twin.u, modes, aux)
        best = min(best, time.perf_counter() - w)
    return best / len(ts) * 1e6


def scipy_drive(plant, duration, method):
    """solve_ivp on the compiled derivative with the plant's event functions and mode logic."""
    from scipy.integrate import solve_ivp

    from amb_plant.integrate import stepper as S
    from amb_plant.model import layout as L
    from amb_plant.model.rhs import event_values
    p, u = plant.p, plant.u
    dydt = np.empty(L.N_STATE)
    aux = np.empty(L.N_AUX)
    g = np.empty(L.N_EVENT)
    counter = [0]

    def fun(t, y):
        counter[0] += 1
        S.evaluate(t, y, p, u, plant.mode, dydt, aux)
        return dydt.copy()

    def make_event(i):
        def ev(t, y):
            S.evaluate(t, y, p, u, plant.mode, dydt, aux)
            event_values(y, p, plant.mode, aux, g)
            return g[i]
        ev.terminal = True
        ev.direction = -1
        return ev
    events = [make_event(i) for i in range(L.N_EVENT)]
    options = {}
    if method in ("BDF", "Radau"):
        # the implicit solvers get the central-difference Jacobian of the compiled rhs (their own
        # forward differences step into the Hertz laws' kinks and return non-finite entries)
        from amb_plant.integrate.jacobian import fd_jacobian
        from amb_plant.model.plant import state_scales
        delta = 1e-7 * state_scales(plant.params)
        jmat = np.empty((L.N_STATE, L.N_STATE))

        def jac(t, y):
            counter[0] += fd_jacobian(t, y, p, u, plant.mode, delta, jmat)
            return jmat.copy()
        options["jac"] = jac
    t, t_end = plant.t, plant.t + duration
    n_events = 0
    w = time.perf_counter()
    while t < t_end:
        # the explicit and LSODA solvers take the per-component rtol (angles absolute); BDF and
        # Radau need a scalar one (their Newton tolerance derives from it)
        rtol = plant.rtol if method in ("BDF", "Radau") else np.maximum(plant.rtol_vector, 1e-13)
        sol = solve_ivp(fun, (t, t_end), plant.y, method=method, rtol=rtol, atol=plant.atol, events=events,
                        **options)
        if sol.status == -1:
            raise RuntimeError(sol.message)
        t = sol.t[-1]
        plant.set_state(sol.y[:, -1])
        plant.t = t
        fired = [i for i, te in enumerate(sol.t_events) if len(te)]
        if sol.status == 1 and fired:
            n_events += 1
            plant._handle_event(fired[0])
    return time.perf_counter() - w, counter[0], n_events


def _subprocess(code, env_extra):
    env = dict(os.environ, **env_extra)
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


_TIMING_CODE = r"""
import json, time
t0 = time.perf_counter()
import numpy as np
from amb_plant import load_parameters, Plant
p = load_parameters()
plant = Plant(p, 'ddcb', seed=1)
plant.set_input(np.zeros(4), np.zeros(4))
t1 = time.perf_counter()
plant.advance(1e-4)
plant.outputs()
t2 = time.perf_counter()
print(json.dumps({'import_s': t1 - t0, 'first_call_s': t2 - t1}))
"""

_PLAIN_CODE = r"""
import json, sys
sys.path.insert(0, %r)
import bench_physics as b
params, plant = b.state_at_cut()
wall, evals, events = b.scipy_drive(plant, %r, 'RK45')
print(json.dumps({'wall_s': wall, 'rhs_evals': evals, 'events': events}))
"""


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="0.1 s drop instead of 0.5 s, skip the plain-Python run")
    args = ap.parse_args(argv)
    _pin_one_core()
    print("== bench_physics: plant (one core) ==")

    with tempfile.TemporaryDirectory() as cold:
        c = _subprocess(_TIMING_CODE, {"NUMBA_CACHE_DIR": cold})
        print(f"numba cold compile (empty cache): first call {c['first_call_s']:.1f} s (import {c['import_s']:.2f} s)")
        w = _subprocess(_TIMING_CODE, {"NUMBA_CACHE_DIR": cold})
        print(f"numba warm cache load: first call {w['first_call_s']:.2f} s (import {w['import_s']:.2f} s)"
              f"   target <= 1 s")

    duration = 0.1 if args.quick else 0.5
    # The drop is chaotic: each seed (cage angles, drop phase) takes its own path and step count,
    # so the figure is measured on several and the median is the one compared with the target.
    # Per evaluation and per step beside the rate, so that a regression shows where it lives: the
    # right-hand side alone (rhs_alone) against the whole drop's cost per evaluation; the rest of a
    # step (stages, error norm, event checks, the Python event handling) is the difference.
    rates, per_eval, per_step, alone, cuts = [], [], [], [], {}
    for seed in DROP_SEEDS:
        cuts[seed] = state_at_cut(seed=seed)
        seeded = cuts[seed][1]
        wall, evals, steps, events = best_of(2, lambda: ours(clone(seeded), duration))
        rhs_us = rhs_alone(seeded, duration)
        rates.append(duration / wall)
        per_eval.append(wall / evals * 1e6)
        per_step.append(wall / steps * 1e6)
        alone.append(rhs_us)
        print(f"full model DDCB, seed {seed}, {duration:.1f} s after the cut: {wall:.2f} s wall -> "
              f"{duration / wall:.2f} simulated s per wall s   "
              f"[{evals} rhs evals, {steps} steps, {events} events; {per_eval[-1]:.2f} us per rhs eval, "
              f"{per_step[-1]:.2f} us per step; rhs alone {rhs_us:.2f} us, so "
              f"{(wall - evals * rhs_us * 1e-6) / steps * 1e6:.2f} us per step outside the rhs]")
    print(f"full model DDCB, median over seeds {list(DROP_SEEDS)}: {float(np.median(rates)):.2f} simulated s "
          f"per wall s (range {min(rates):.2f}-{max(rates):.2f}), {float(np.median(per_eval)):.2f} us per rhs eval, "
          f"{float(np.median(per_step)):.2f} us per step, rhs alone {float(np.median(alone)):.2f} us   "
          f"target >= 3 (not reached, see docs/benchmarks.md)")
    params, cut = cuts[DROP_SEEDS[0]]       # the scipy comparisons start from the first seed's cut

    results = {}
    for name in ("ours", "RK45", "LSODA"):
        if name == "ours":
            wall, evals, _, events = best_of(5, lambda: ours(clone(cut), WINDOW))
        else:
            wall, evals, events = best_of(3, lambda: scipy_drive(clone(cut), WINDOW, name))
        results[name] = wall
        print(f"first {WINDOW * 1e3:.0f} ms after the cut, {name:5s} on the compiled rhs: {wall:.3f} s wall, "
              f"{evals} rhs evals, {events} events")
    print(f"speed-up vs solve_ivp RK45 (compiled rhs): {results['RK45'] / results['ours']:.1f}x   target >= 4x")
    print(f"speed-up vs solve_ivp LSODA (compiled rhs): {results['LSODA'] / results['ours']:.1f}x")
    if not args.quick:
        here = os.path.dirname(os.path.abspath(__file__))
        plain = _subprocess(_PLAIN_CODE % (here, WINDOW), {"NUMBA_DISABLE_JIT": "1"})
        print(f"first {WINDOW * 1e3:.0f} ms, RK45 on the plain-Python rhs: {plain['wall_s']:.1f} s wall, "
              f"{plain['rhs_evals']} rhs evals -> speed-up {plain['wall_s'] / results['ours']:.0f}x   target >= 100x")


if __name__ == "__main__":
    main()

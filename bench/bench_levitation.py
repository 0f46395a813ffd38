"""Benchmark of the embedded closed loop, levitated (issue 11 item 4). Prints what it measured.

The rotor levitated at 200 Hz with the embedded controller (probes -> amb_control PID -> plant,
one control sample per 10 us): simulated seconds per wall second with the loop driven sample by
sample from Python (DiscretePid, Plant.advance) and compiled (integrate/levitated.py with
amb_control.pid_compiled), interleaved in one process on one core, seeds 1-3, median. Both give
the same states bit for bit (tests/physics/test_pid_compiled.py).

Usage: python bench/bench_levitation.py [--duration S]
"""
from __future__ import annotations

import argparse
import os
import time

import numpy as np

from amb_plant import load_parameters
from amb_plant.scenario import levitate, prepare_levitated

from bench_physics import _pin_one_core  # sibling benchmark script (bench/ is the script's directory)

SEEDS = (1, 2, 3)


def run(params, seed, compiled, duration):
    plant, ctrl = prepare_levitated(params, "ddcb", seed)
    ctrl.compiled = compiled
    levitate(plant, ctrl, 0.002)              # warm-up (compile / cache load), not timed
    stats0 = plant.stats.copy()
    w = time.perf_counter()
    levitate(plant, ctrl, duration)
    wall = time.perf_counter() - w
    return duration / wall, int((plant.stats - stats0)[0])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--duration", type=float, default=0.1, help="levitated sim seconds per run (0.1)")
    args = ap.parse_args(argv)
    _pin_one_core()
    params = load_parameters()
    print(f"== bench_levitation: embedded loop, levitated DDCB, {args.duration} s per run, "
          f"load average {os.getloadavg()[0]:.1f} ==")
    rates = {False: [], True: []}
    for seed in SEEDS:
        for compiled in (False, True):
            rate, evals = run(params, seed, compiled, args.duration)
            rates[compiled].append(rate)
            print(f"seed {seed}, {'compiled' if compiled else 'Python  '} loop: {rate:.2f} simulated s per wall s "
                  f"({evals} rhs evals)")
    py, cc = float(np.median(rates[False])), float(np.median(rates[True]))
    print(f"levitated, median over seeds {list(SEEDS)}: Python loop {py:.2f}, compiled loop {cc:.2f} simulated s "
          f"per wall s ({cc / py:.1f}x)   target >= 1")


if __name__ == "__main__":
    main()

"""Benchmark of amb-calibrate (issue 20): a two-parameter calibration on 1 and on 2 workers.

The same calibration twice, in one run: the targets of a DDCB drop (t_bi, t_bo, speed ratio),
contact.mu_dynamic and contact.damping_factor_s_per_m fitted, ``--points`` design points per
round, ``--rounds`` rounds, ``--seeds`` seeds, 0.25 s drops - first on a LocalCluster of one
worker, then of two, each through :func:`amb_daq.calibrate.run.calibrate` exactly as the command
drives it (warm workers: each cluster is warmed by its engine's plug-in before the clock starts).
Printed: wall time, drops per hour, and the speed-up wall(1) / wall(2) with the scaling
efficiency speed-up / 2 (ratios within one run, so a loaded machine shows in both). The load
average is printed before and after each part. Asserts nothing.

Usage: python bench/bench_calibrate.py [--points 4] [--rounds 1] [--seeds 2]
"""
from __future__ import annotations

import argparse
import os
import time

from amb_daq.calibrate.fit import FitKey
from amb_daq.calibrate.run import calibrate
from amb_daq.calibrate.targets import Targets
from amb_daq.params import load_instruments
from amb_plant.campaign.engine import Engine

KEYS = [FitKey("contact.mu_dynamic", 0.05, 0.2), FitKey("contact.damping_factor_s_per_m", 0.05, 0.5)]
FIGURES = {"t_bi_s": (0.033, 0.004), "t_bo_s": (0.42, 0.04), "speed_ratio": (0.112, 0.005)}


def load() -> str:
    one, five, fifteen = os.getloadavg()
    return f"load average {one:.2f} {five:.2f} {fifteen:.2f} ({os.cpu_count()} cores)"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--points", type=int, default=4)
    ap.add_argument("--rounds", type=int, default=1)
    ap.add_argument("--seeds", type=int, default=2)
    args = ap.parse_args()
    targets = Targets("bench", "targets", "ddcb", 0.25, FIGURES, load_instruments().yaml_values())
    walls = {}
    for workers in (1, 2):
        with Engine(workers=workers) as engine:
            print(f"{workers} worker(s): {load()}", flush=True)
            t0 = time.perf_counter()
            res = calibrate(engine, targets, KEYS, "ddcb", list(range(1, args.seeds + 1)), 0.25, args.points,
                            args.rounds, n_boot=100, progress=False, say=lambda s: None)
            walls[workers] = time.perf_counter() - t0
            print(f"  {res['drops']} drops in {walls[workers]:.1f} s = {3600 * res['drops'] / walls[workers]:.0f} "
                  f"drops/hour; fitted " + ", ".join(f"{k} = {v['value']:.4g} [{v['ci95'][0]:.4g}, {v['ci95'][1]:.4g}]"
                                                     for k, v in res["fitted"].items()), flush=True)
            print(f"  after: {load()}", flush=True)
    speedup = walls[1] / walls[2]
    print(f"speed-up 2 vs 1 worker: {speedup:.2f} (scaling efficiency {speedup / 2:.0%})")


if __name__ == "__main__":
    main()

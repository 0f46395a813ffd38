"""Qualification benchmark (issue 9): wall time of a full amb-qualify and of one channel over HIL.

1. ``amb-qualify`` of the paper's PID, all four axes, the default sweep (multisine lines every
   10 Hz, 10 Hz - 5.1 kHz, one settling + two measured periods per axis), orbit, lift-off and
   restore with the linear and the nonlinear magnet, report written -- one process pinned to one
   core. Target: under 2 minutes.
2. One axis (x1, the same sweep) through the HIL loop: sim_node + controller_node over DDS in
   lockstep, measured by ``amb-bench qualify`` (restore test off); ROS domain 196 (outside the
   tests' pool 215-232 and bench_lockstep's 197).

Prints what it measured, and the per-axis ratio HIL / embedded from this run; asserts nothing.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

DOMAIN = 196
TARGET_S = 120.0


def _one_core():
    """The CPU the embedded run is pinned to (the last one: the first is busiest here)."""
    cpus = sorted(os.sched_getaffinity(0))
    return cpus[-1]


def embedded(out: Path) -> dict:
    cpu = _one_core()
    cmd = [sys.executable, "-m", "amb_plant.qualify_cli", "--json", str(out / "q.json"), "--report",
           str(out / "report"), "--quiet"]
    t0 = time.perf_counter()
    run = subprocess.run(cmd, capture_output=True, text=True, preexec_fn=lambda: os.sched_setaffinity(0, {cpu}))
    wall = time.perf_counter() - t0
    if run.returncode != 0:
        raise SystemExit(f"amb-qualify failed ({run.returncode}): {run.stderr[-2000:]}")
    data = json.loads((out / "q.json").read_text())
    return {"wall_s": wall, "inner_wall_s": data["wall_s"], "samples": data["samples"], "cpu": cpu,
            "zone": data["zone"], "peaks": {a: v["peak"] for a, v in data["sensitivity"].items()},
            "x1_wall_s": data["sensitivity"]["x1"]["wall_s"]}


def hil(out: Path) -> dict:
    from sim_node.bringup import Bench
    env = {"ROS_DOMAIN_ID": str(DOMAIN), "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    bench = Bench(nodes=("sim_node", "controller_node"), env=env, out=False)
    bench.start()
    try:
        t0 = time.perf_counter()
        run = subprocess.run([sys.executable, "-m", "sim_node.bringup", "qualify", "--channels", "x1", "--no-restore",
                              "--json", str(out / "hil.json")], env={**os.environ, **env}, capture_output=True,
                             text=True, timeout=3600)
        wall = time.perf_counter() - t0
        if run.returncode != 0:
            raise SystemExit(f"amb-bench qualify failed ({run.returncode}): {run.stderr[-2000:]}")
    finally:
        bench.stop()
    data = json.loads((out / "hil.json").read_text())
    return {"wall_s": wall, "inner_wall_s": data["wall_s"], "samples": data["samples"],
            "peak": data["sensitivity"]["x1"]["peak"], "x1_wall_s": data["sensitivity"]["x1"]["wall_s"]}


def main() -> int:
    with tempfile.TemporaryDirectory(prefix="bench-qualify-") as tmp:
        out = Path(tmp)
        e = embedded(out)
        print(f"amb-qualify, paper's PID, 4 axes + orbit + lift-off/restore (linear and nonlinear), one core "
              f"(cpu {e['cpu']}): {e['wall_s']:.1f} s wall for the process ({e['inner_wall_s']:.1f} s inside; "
              f"{e['samples']} samples of the sweep), target < {TARGET_S:g} s: "
              f"{'PASS' if e['wall_s'] < TARGET_S else 'MISS'}; zone {e['zone']}, peaks "
              + ", ".join(f"{a} {p:.3f}" for a, p in e["peaks"].items()), flush=True)
        h = hil(out)
        print(f"amb-bench qualify, x1 through sim_node + controller_node (lockstep over DDS): {h['wall_s']:.1f} s wall "
              f"for the command, the axis itself {h['x1_wall_s']:.1f} s ({h['samples'] / h['x1_wall_s']:.0f} "
              f"samples/s; embedded {e['x1_wall_s']:.1f} s = {h['samples'] / e['x1_wall_s']:.0f} samples/s): "
              f"HIL / embedded = {h['x1_wall_s'] / e['x1_wall_s']:.1f}x; peak {h['peak']:.3f} "
              f"(embedded {e['peaks']['x1']:.3f})")
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Benchmark of amb-campaign on Dask (issue 10). Prints what it measured; asserts nothing.

1. Throughput of 0.5 s drops (DDCB and SDCB alternating, a seed each) on a LocalCluster of two
   warm workers: batches pinned to one worker alternate with batches on both, each through the
   engine and the results store exactly as `amb-campaign run` drives them (a part file per drop),
   timed from the first submission to the last row on disk: drops per hour and the scaling
   efficiency throughput(2) / (2 x throughput(1)) (target >= 90 % on 2 cores), with the tasks'
   CPU and wall times (on a shared machine the gap is time spent waiting for a core).
2. Scheduling overhead per task, from the 1-worker batch: (batch wall time - sum of the tasks'
   own wall times) / tasks, as a share of the mean task wall time of a 0.5 s drop (target
   <= 2 %); and dask's bare round trip for no-op tasks on the same worker.
3. Full coast-downs, on the 2-worker cluster at once: one drop from 200 Hz until the rotor is at
   10 Hz (wall time, simulated time) beside one 60 s coast-down whose worker's memory is
   sampled every 0.5 s (RSS before, peak, rows kept).

The machine's 2 cores are shared: the load average (`uptime`) is printed before and after each
part. Usage: python bench/bench_campaign.py [--drops N] [--quick]
"""
from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import threading
import time

import psutil

from amb_plant.campaign.engine import Engine, TaskFailure
from amb_plant.campaign.spec import check_spec
from amb_plant.campaign.store import ResultStore


def load() -> str:
    one, five, fifteen = os.getloadavg()
    return f"load average {one:.2f} {five:.2f} {fifteen:.2f} ({os.cpu_count()} cores)"


def tasks_for(seeds, after_drop=0.5):
    """Drops alternating DDCB / SDCB over ``seeds`` (one drop per seed)."""
    out = []
    for cb in ("ddcb", "sdcb"):
        c = check_spec({"catcher": cb, "seeds": [s for s in seeds if (s % 2 == 0) == (cb == "ddcb")],
                        "after_drop_s": after_drop})
        out += c.tasks()
    return sorted(out, key=lambda t: t.seed)


def batch(engine, tasks, store, workers=None):
    """Run the tasks as amb-campaign run does (a row per result, progress file); (wall, rows)."""
    rows = []
    t0 = time.perf_counter()
    for task, outcome in engine.run(tasks, workers=workers):
        if isinstance(outcome, TaskFailure):
            raise RuntimeError(str(outcome))
        store.write_row(outcome["row"])
        store.write_json(store.progress, {"finished": len(rows) + 1, "in_flight": engine.processing()})
        rows.append(outcome["row"])
    return time.perf_counter() - t0, rows


def noop(x):
    return x


def throughput(n_drops, rounds, quick):
    print(f"\n== 1. throughput of 0.5 s drops, 1 and 2 workers ({load()})")
    print("  one LocalCluster of 2 workers; the 1-worker batches are pinned to one of them (the other "
          "idles), and 1- and 2-worker batches alternate so that both see the same outside load")
    got = {1: [], 2: []}
    seed = 1000
    with tempfile.TemporaryDirectory() as tmp, Engine(workers=2) as engine:
        one = engine.worker_addresses()[:1]
        store = ResultStore(tmp)
        store.lock()
        for r in range(rounds):
            for workers, n in ((1, n_drops), (2, 2 * n_drops)):
                wall, rows = batch(engine, tasks_for(range(seed, seed + n)), store, one if workers == 1 else None)
                seed += n
                got[workers].append((n, wall, rows))
                tw = [x["task_wall_s"] for x in rows]
                cpu = [x["task_cpu_s"] for x in rows]
                print(f"  round {r + 1}, {workers} worker(s): {n} drops in {wall:.1f} s = {3600 * n / wall:.0f} "
                      f"drops/hour; per task: wall median {statistics.median(tw):.2f} s, CPU median "
                      f"{statistics.median(cpu):.2f} s; on {len({x['worker'] for x in rows})} worker(s); {load()}")
        t0 = time.perf_counter()
        m = 50 if quick else 200
        engine.client.gather([engine.client.submit(noop, i, pure=False, workers=one) for i in range(m)])
        rtt = (time.perf_counter() - t0) / m
        store.unlock()

    def rate(k):
        return sum(n for n, _, _ in got[k]) / sum(w for _, w, _ in got[k])
    eff = rate(2) / (2 * rate(1))
    cpu = {k: statistics.median(x["task_cpu_s"] for _, _, rows in got[k] for x in rows) for k in (1, 2)}
    wall = {k: statistics.median(x["task_wall_s"] for _, _, rows in got[k] for x in rows) for k in (1, 2)}
    print(f"  all rounds: {3600 * rate(1):.0f} drops/hour on 1 worker, {3600 * rate(2):.0f} on 2: scaling efficiency "
          f"throughput(2) / (2 x throughput(1)) = {100 * eff:.0f} % (target >= 90 %) -> "
          f"{'met' if eff >= 0.9 else 'MISSED'}")
    print(f"  per task, 1 vs 2 workers: CPU {cpu[1]:.2f} vs {cpu[2]:.2f} s, wall {wall[1]:.2f} vs {wall[2]:.2f} s "
          f"(CPU/wall {cpu[1] / wall[1]:.0%} vs {cpu[2] / wall[2]:.0%}: below 100 % is time the worker waited "
          "for a core)")
    print(f"\n== 2. scheduling overhead per task ({load()})")
    n1 = sum(n for n, _, _ in got[1])
    wall1 = sum(w for _, w, _ in got[1])
    tw1 = [x["task_wall_s"] for _, _, rows in got[1] for x in rows]
    per_task = (wall1 - sum(tw1)) / n1
    share = per_task / statistics.mean(tw1)
    print(f"  1 worker, {n1} drops: batches {wall1:.2f} s, sum of task walls {sum(tw1):.2f} s -> "
          f"{1e3 * per_task:.1f} ms per task = {100 * share:.2f} % of the mean 0.5 s drop task "
          f"({statistics.mean(tw1):.2f} s) (target <= 2 %) -> {'met' if share <= 0.02 else 'MISSED'}")
    print(f"  dask round trip of a no-op task on one worker: {1e3 * rtt:.2f} ms")
    return eff, share


class RssSampler(threading.Thread):
    """Samples the RSS of one process every ``period`` seconds until stopped."""

    def __init__(self, pid, period=0.5):
        super().__init__(daemon=True)
        self.proc = psutil.Process(pid)
        self.period = period
        self.samples = []
        self.stop = threading.Event()

    def run(self):
        while not self.stop.is_set():
            try:
                self.samples.append((time.perf_counter(), self.proc.memory_info().rss))
            except psutil.Error:
                return
            self.stop.wait(self.period)


def coast_downs(quick):
    full_s = 20.0 if quick else 60.0
    print(f"\n== 3. coast-downs: 200 Hz -> 10 Hz, and a {full_s:g} s coast-down with its memory ({load()})")
    to_10 = check_spec({"catcher": "ddcb", "seeds": [1], "coast_down": {"until_hz": 10.0, "max_s": 40.0 if quick
                                                                             else 300.0}}).tasks()[0]
    fixed = check_spec({"catcher": "ddcb", "seeds": [2], "coast_down": {"until_hz": 0.001, "max_s": full_s}}).tasks()[0]
    with Engine(workers=2) as engine:
        pids = engine.client.run(os.getpid)
        before = {w: psutil.Process(p).memory_info().rss for w, p in pids.items()}
        samplers = {w: RssSampler(p) for w, p in pids.items()}
        for s in samplers.values():
            s.start()
        t0 = time.perf_counter()
        walls = {}
        rows = {}
        for task, outcome in engine.run([to_10, fixed]):
            if isinstance(outcome, TaskFailure):
                raise RuntimeError(str(outcome))
            walls[task.key] = time.perf_counter() - t0
            rows[task.key] = outcome["row"]
        for s in samplers.values():
            s.stop.set()
            s.join()
    r = rows[to_10.key]
    reached = r["t_until_hz_s"] is not None
    print(f"  200 Hz -> 10 Hz coast-down (DDCB, seed 1): task wall {r['task_wall_s']:.1f} s for "
          f"{r['simulated_s']:.1f} s simulated ({r['simulated_s'] / r['task_wall_s']:.2f} simulated s per wall s); "
          + (f"10 Hz reached at {r['t_until_hz_s']:.1f} s" if reached else f"10 Hz NOT reached within max_s "
             f"(end speed {r['rotor_speed_end_hz']:.1f} Hz)")
          + f"; whirl {r['whirl_class_left']}, {r['impacts_left']} impacts, max 61801 stress "
          f"{r['max_contact_stress_left_inner_bearing_inner_GPa']:.2f} GPa (ISO 76: 4.2), inner race "
          f"{r['max_inner_race_temperature_left_C']:.1f} degC; {r['history_rows']} rows kept")
    f = rows[fixed.key]
    w = f["worker"].split()[-1]
    peak = max(rss for _, rss in samplers[w].samples)
    print(f"  {full_s:g} s coast-down (DDCB, seed 2): task wall {f['task_wall_s']:.1f} s; worker RSS "
          f"{before[w] / 2**20:.0f} MB before, peak {peak / 2**20:.0f} MB during it (+{(peak - before[w]) / 2**20:.0f} MB; "
          f"process peak {f['worker_peak_rss_MB']:.0f} MB); {f['history_rows']} truth rows kept "
          f"({f['history_rows'] * 87 * 8 / 2**20:.0f} MB) instead of {int(f['simulated_s'] * 1e5)} at the full 100 kHz "
          f"({f['simulated_s'] * 1e5 * 87 * 8 / 2**20:.0f} MB)")
    print(f"  ({load()})")


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--drops", type=int, default=8, help="drops of the 1-worker batch (2x for 2 workers)")
    ap.add_argument("--rounds", type=int, default=2, help="alternating 1-/2-worker rounds")
    ap.add_argument("--quick", action="store_true", help="fewer drops, shorter coast-downs")
    args = ap.parse_args()
    n = 3 if args.quick else args.drops
    print(f"bench_campaign: {load()}")
    throughput(n, 1 if args.quick else args.rounds, args.quick)
    coast_downs(args.quick)


if __name__ == "__main__":
    main()

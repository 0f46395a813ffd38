"""Benchmark: NI-9215 frames at the boards' maximum rate through daq_node's recorder.

Three boards x 4 channels x 100 kS/s (1.2 MS/s, plus the sample-time column), one raw frame per
board per 1 ms - the messages daq_node publishes on /daq/raw/mod1..3 - serialized with the
node's codec (rosbags CDR), queued and written by the recorder thread into a zstd-chunked
rosbag2 MCAP bag, paced to the wall clock. Runs pinned to one core. Prints samples per second
written, CPU share of that core, messages lost (queue overflow) and the worst lag behind the
wall clock; exits 1 if the rate is not sustained or a message is lost.

    python bench/bench_recorder.py [--seconds 10] [--rate 100000] [--out DIR]
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from amb_daq.bag import BagRecorder, qos_profile
from amb_daq.instruments import BOARDS, CHANNEL_MAP, NI9215
from amb_daq.session import RosbagsCodec


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seconds", type=float, default=10.0, help="wall seconds to run (default 10)")
    ap.add_argument("--rate", type=float, default=100e3, help="samples/s per channel (default 100000)")
    ap.add_argument("--frame-ms", type=float, default=1.0, help="frame period (ms, default 1)")
    ap.add_argument("--out", help="bag root (default a temporary directory, removed afterwards)")
    ap.add_argument("--core", type=int, default=0, help="CPU core to pin to (default 0)")
    args = ap.parse_args(argv)
    try:
        os.sched_setaffinity(0, {args.core})
    except (AttributeError, OSError):
        print("bench: could not pin to one core; running unpinned")
    n = int(round(args.rate * args.frame_ms * 1e-3))
    frame_s = args.frame_ms * 1e-3
    frames_total = int(round(args.seconds / frame_s))
    # one second of realistic quantised signals per board, reused cyclically
    adc = NI9215(10.0, 16, noise_rms=1e-3, rng=np.random.default_rng(0))
    tt = np.arange(int(args.rate)) / args.rate
    sig = np.column_stack([2.5 + 0.5 * np.sin(2 * np.pi * 200 * tt + p) for p in range(12)])
    volts = adc.sample(sig)
    codec = RosbagsCodec()
    root = Path(args.out) if args.out else Path(tempfile.mkdtemp(prefix="bench_recorder_"))
    rec = BagRecorder(root / "bench_ni9215", queue_size=20000, chunk_duration=0.2,
                      custom_data={"run": "bench_ni9215"})
    for b in BOARDS:
        rec.add_topic(f"/daq/raw/{b}", "std_msgs/msg/Float64MultiArray", [qos_profile(depth=100)])
    cols = {b: ("t",) + CHANNEL_MAP[b] for b in BOARDS}
    period = int(args.rate)
    cpu0 = time.process_time()
    w0 = time.perf_counter()
    max_lag = 0.0
    frame = np.empty((n, 5))
    for i in range(frames_total):
        target = w0 + i * frame_s
        now = time.perf_counter()
        if now < target:
            time.sleep(target - now)
        else:
            max_lag = max(max_lag, now - target)
        a = (i * n) % period
        t = (i * n + np.arange(n)) / args.rate
        frame[:, 0] = t
        t_ns = int(round(t[-1] * 1e9))
        for j, b in enumerate(BOARDS):
            frame[:, 1:] = volts[a:a + n, 4 * j:4 * j + 4] if a + n <= period else volts[:n, 4 * j:4 * j + 4]
            rec.write(f"/daq/raw/{b}", t_ns, codec.multiarray(cols[b], frame))
        if (i + 1) % int(round(1.0 / frame_s)) == 0:
            print(f"bench: {(i + 1) * frame_s:4.0f} s of {args.seconds:g} s, queue {rec._queue.qsize()}, "
                  f"lost {rec.status.lost}", flush=True)
    produce_wall = time.perf_counter() - w0
    st = rec.close()
    wall = time.perf_counter() - w0
    cpu = time.process_time() - cpu0
    size = (rec.bag_dir / f"{rec.bag_dir.name}_0.mcap").stat().st_size
    samples = st.written * n * 4
    result = {
        "target_samples_per_s": 12 * args.rate,
        "samples_written_per_s": samples / wall,
        "messages_written": st.written,
        "messages_lost": st.lost,
        "cpu_share_of_one_core": cpu / wall,
        "wall_s": wall,
        "drain_after_last_frame_s": wall - produce_wall,
        "max_lag_behind_wall_clock_s": max_lag,
        "bag_bytes": size,
        "bytes_per_s": size / wall,
    }
    print(f"bench_recorder: {result['samples_written_per_s'] / 1e6:.3f} MS/s written of "
          f"{result['target_samples_per_s'] / 1e6:.3f} MS/s offered (3 boards x 4 ch x {args.rate / 1e3:g} kS/s), "
          f"CPU {100 * result['cpu_share_of_one_core']:.0f} % of one core, {st.lost} messages lost, "
          f"max lag {1e3 * max_lag:.1f} ms, bag {size / 1e6:.1f} MB")
    print(json.dumps(result))
    if not args.out:
        shutil.rmtree(root, ignore_errors=True)
    sustained = st.lost == 0 and st.state == "closed" and result["samples_written_per_s"] >= 0.98 * 12 * args.rate
    return 0 if sustained else 1


if __name__ == "__main__":
    sys.exit(main())

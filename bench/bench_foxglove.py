"""Live-view benchmark: lockstep samples per wall second with and without the Foxglove live view.

One lockstep run (sim_node + controller_node + daq_node, levitated, as ``amb-bench up`` starts
them: no CPU pinning, no busy polling; ``--no-daq`` leaves daq_node out, as ``amb-bench up
--no-daq``), measured in alternating phases of ``--phase`` wall seconds (off, on, on, off, ...:
this shared machine's load drifts from second to second, so each "on" phase is compared with the
"off" phase next to it). Single 4-5 s windows of the same loop scatter by +-15 % here with no
viewer at all, so a 5 % effect needs many pairs: 24 by default, with a bootstrap interval of the
median ratio printed beside it.

* off: the loop's nodes only;
* on: daq_node's foxglove_bridge runs (started for the phase, stopped after it) with a Foxglove
  WebSocket client subscribed to every channel (a browser's stand-in: it receives and counts),
  so every bridged topic is forwarded; the phase is measured from ``--settle`` s after the
  client's first message, past the bridge's start-up.

The loop's rate is read off /clock (sim time per wall second x the control sample rate) by an
rclpy subscription in this process, alike in both phases. Target (issue 12): the live view
costs the lockstep loop at most 5 % (on/off >= 0.95, median of the pairs' ratios). Prints the
numbers and PASS/MISS; exit code 0 either way unless a run fails (speed is measured here,
never asserted in tests).
"""
from __future__ import annotations

import argparse
import json
import os
import random
import socket
import statistics
import sys
import threading
import time

import psutil
import websockets.sync.client as ws_client

from amb_plant import load_parameters
from sim_node.bringup import Bench


def _env(domain):
    return {**os.environ, "ROS_DOMAIN_ID": str(domain), "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
            "PYTHONUNBUFFERED": "1"}


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Viewer:
    """A Foxglove protocol client subscribed to every advertised channel; counts what arrives."""

    def __init__(self, port, timeout=120.0):
        deadline = time.monotonic() + timeout
        while True:
            try:
                self.ws = ws_client.connect(f"ws://127.0.0.1:{port}", subprotocols=["foxglove.sdk.v1"], proxy=None,
                                            max_size=None, open_timeout=5, legacy=True)
                break
            except OSError:
                if time.monotonic() > deadline:
                    raise RuntimeError(f"no Foxglove server on port {port} within {timeout:g} s") from None
                time.sleep(0.3)
        self.messages = 0
        self.bytes = 0
        self.channels = 0
        self._stop = False
        self.reader = threading.Thread(target=self._read, daemon=True)
        self.reader.start()

    def _read(self):
        while not self._stop:
            try:
                m = self.ws.recv(timeout=0.5)
            except TimeoutError:
                continue
            except Exception:  # noqa: BLE001 - closed
                return
            if isinstance(m, str):
                j = json.loads(m)
                if j["op"] == "advertise":
                    subs = [{"id": c["id"], "channelId": c["id"]} for c in j["channels"]]
                    self.channels += len(subs)
                    self.ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
            elif m[0] == 0x01:
                self.messages += 1
                self.bytes += len(m)

    def close(self):
        self._stop = True
        self.ws.close()
        self.reader.join(timeout=5)


class SimClock:
    """/clock in this process: (wall s, sim s) pairs, to measure the loop's rate over a window."""

    def __init__(self, domain):
        # rclpy is imported here, once the benchmark runs: `--help` needs no ROS
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from rosgraph_msgs.msg import Clock

        self.rclpy = rclpy
        self.ctx = Context()
        rclpy.init(context=self.ctx, domain_id=domain)
        self.node = Node("bench_foxglove_clock", context=self.ctx)
        self.executor = SingleThreadedExecutor(context=self.ctx)
        self.executor.add_node(self.node)
        self.lock = threading.Lock()
        self.samples: list[tuple[float, float]] = []
        self.node.create_subscription(Clock, "/clock", self._on, QoSProfile(
            depth=10, reliability=ReliabilityPolicy.BEST_EFFORT))
        self._stop = False
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()

    def _on(self, msg):
        with self.lock:
            self.samples.append((time.monotonic(), msg.clock.sec + 1e-9 * msg.clock.nanosec))

    def _spin(self):
        while not self._stop:
            self.executor.spin_once(timeout_sec=0.1)

    def sim_time(self) -> float:
        with self.lock:
            return self.samples[-1][1] if self.samples else -1.0

    def rate(self, w0, w1) -> float:
        """Sim seconds per wall second between wall times w0 and w1 (first and last /clock in it)."""
        with self.lock:
            inside = [s for s in self.samples if w0 <= s[0] <= w1]
        if len(inside) < 2:
            raise RuntimeError(f"fewer than 2 /clock messages in a {w1 - w0:.1f} s window: is sim_node running?")
        (wa, ta), (wb, tb) = inside[0], inside[-1]
        return (tb - ta) / (wb - wa)

    def close(self):
        self._stop = True
        self.thread.join(timeout=2)
        self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        self.rclpy.shutdown(context=self.ctx)


def _cpu_s(pid) -> float:
    t = psutil.Process(pid).cpu_times()
    return t.user + t.system


def phase_on(domain, clock, length, settle):
    """Bridge + viewer for one phase: (sim s per wall s, viewer messages/s, bridge CPU share)."""
    port = _free_port()
    view = Bench(sets={"foxglove_bridge.port": port}, nodes=("foxglove_bridge",), env=_env(domain), out=False)
    view.start()
    viewer = None
    try:
        viewer = Viewer(port)
        deadline = time.monotonic() + 120
        while viewer.messages == 0:
            if time.monotonic() > deadline or view.check() is not None:
                raise RuntimeError(f"the live view forwarded nothing: {view.check()}")
            time.sleep(0.05)
        time.sleep(settle)
        pid = view.procs["foxglove_bridge"].proc.pid
        m0, c0, w0 = viewer.messages, _cpu_s(pid), time.monotonic()
        time.sleep(length)
        w1 = time.monotonic()
        m1, c1 = viewer.messages, _cpu_s(pid)
        return clock.rate(w0, w1), (m1 - m0) / (w1 - w0), (c1 - c0) / (w1 - w0), viewer.channels
    finally:
        if viewer is not None:
            viewer.close()
        view.stop()


def phase_off(clock, length, settle):
    time.sleep(settle)
    w0 = time.monotonic()
    time.sleep(length)
    return clock.rate(w0, time.monotonic())


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--pairs", type=int, default=24, help="off/on pairs (medians are reported)")
    ap.add_argument("--phase", type=float, default=4.0, help="wall seconds measured per phase")
    ap.add_argument("--settle", type=float, default=3.0,
                    help="wall seconds left out at a phase's start (the bridge's start-up and DDS discovery)")
    ap.add_argument("--domain", type=int, default=int(os.environ.get("AMB_BENCH_DOMAIN", "198")))
    ap.add_argument("--no-daq", action="store_true",
                    help="run the loop without daq_node (amb-bench up --no-daq); default: with it, as amb-bench up")
    args = ap.parse_args(argv)
    rate_hz = load_parameters().controller.sample_rate
    nodes = ("sim_node", "controller_node") + (() if args.no_daq else ("daq_node",))
    print(f"live-view benchmark: {args.pairs} off/on pairs of {args.phase:g} s wall in one lockstep run "
          f"(levitated, {rate_hz:g} Hz), nodes {', '.join(nodes)}, ROS_DOMAIN_ID {args.domain}, no pinning "
          f"(as amb-bench up)", flush=True)
    loop = Bench(nodes=nodes, env=_env(args.domain), out=False)
    loop.start()
    clock = SimClock(args.domain)
    pairs = []
    try:
        deadline = time.monotonic() + 300
        while clock.sim_time() < 0.01:                 # past start-up and the first settling
            if time.monotonic() > deadline or loop.check() is not None:
                raise RuntimeError(f"the lockstep loop did not start: {loop.check()}")
            time.sleep(0.1)
        for i in range(args.pairs):
            order = ("off", "on") if i % 2 == 0 else ("on", "off")
            got = {}
            for what in order:
                got[what] = (phase_off(clock, args.phase, args.settle) if what == "off" else
                             phase_on(args.domain, clock, args.phase, args.settle))
                if loop.check() is not None:
                    raise RuntimeError(f"{loop.check()[0]} exited: {loop.procs[loop.check()[0]].last_error()}")
            off = got["off"] * rate_hz
            on, msgs, cpu, channels = got["on"]
            pairs.append((off, on * rate_hz, msgs, cpu))
            print(f"  pair {i + 1} ({', '.join(order)}): without {off:.0f}/s, with {on * rate_hz:.0f}/s "
                  f"= {100 * on * rate_hz / off:.1f} %; viewer {msgs:.0f} messages/s on {channels} channels, "
                  f"bridge CPU {100 * cpu:.0f} % of one core", flush=True)
    finally:
        clock.close()
        loop.stop()
    med = statistics.median
    ratios = [b / a for a, b, _m, _c in pairs]
    ratio = med(ratios)
    # 95 % bootstrap interval of the median ratio: how far the pairs' scatter lets the figure move
    rng = random.Random(12)
    boot = sorted(med(rng.choices(ratios, k=len(ratios))) for _ in range(4000))
    low, high = boot[int(0.025 * len(boot))], boot[int(0.975 * len(boot)) - 1]
    print()
    print(f"{'lockstep, levitated, without live view':44s} {med(p[0] for p in pairs):8.0f} samples/s")
    print(f"{'lockstep, levitated, with live view':44s} {med(p[1] for p in pairs):8.0f} samples/s  "
          f"= {100 * ratio:.1f} % (median of the pairs' ratios; range {100 * min(b / a for a, b, *_ in pairs):.0f}"
          f"-{100 * max(b / a for a, b, *_ in pairs):.0f} %, 95 % bootstrap interval of the median "
          f"{100 * low:.1f}-{100 * high:.1f} %) [target >= 95 %: {'PASS' if ratio >= 0.95 else 'MISS'}"
          f"{'' if (low >= 0.95) == (ratio >= 0.95) else ', not resolved by this many pairs'}]")
    print(f"{'messages to the viewer per wall second':44s} {med(p[2] for p in pairs):8.0f}")
    print(f"{'foxglove_bridge CPU (share of one core)':44s} {100 * med(p[3] for p in pairs):8.0f} %")
    return 0


if __name__ == "__main__":
    sys.exit(main())

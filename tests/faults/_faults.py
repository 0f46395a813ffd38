"""Helpers of the fault tests: the real nodes as processes (via sim_node.bringup.Bench and the
amb-bench CLI), independent rclpy clients, the DAQ's recording status, bag reading, RSS.

The domain pool and the observer node come from tests/ros/_graph.py (imported by path, not
copied): the ROS tests and these tests then never share a ROS_DOMAIN_ID on one machine.
"""
from __future__ import annotations

import functools
import json
import os
import signal
import struct
import subprocess
import sys
import threading
import time
from pathlib import Path

import yaml

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "ros"))

from _graph import STARTUP_S, Domain, Observer, orbit_radius  # noqa: E402,F401

from sim_node.bringup import Bench  # noqa: E402

BRINGUP = [sys.executable, "-m", "sim_node.bringup"]


# ---- nodes as processes ------------------------------------------------------------------------
def start(domain, sets=None, nodes=("sim_node", "controller_node"), log=None, env=None) -> Bench:
    """A running Bench of ``nodes`` on ``domain`` (log lines kept in each NodeProcess.tail)."""
    b = Bench(sets=sets, nodes=nodes, env={**domain.env(), **(env or {})},
              out=open(log, "a", buffering=1) if log else False)
    return b.start()


def amb_bench(domain, *args, env=None, **kw) -> subprocess.Popen:
    """The amb-bench CLI as a process on ``domain`` (stdout+stderr merged, text)."""
    e = {**os.environ, **domain.env(), "PYTHONUNBUFFERED": "1", **(env or {})}
    return subprocess.Popen(BRINGUP + list(args), env=e, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True, **kw)


def run_cli(domain, *args, timeout=STARTUP_S, env=None, prefix=()) -> tuple[int, str]:
    e = {**os.environ, **domain.env(), "PYTHONUNBUFFERED": "1", **(env or {})}
    p = subprocess.run(list(prefix) + BRINGUP + list(args), env=e, capture_output=True, text=True, timeout=timeout)
    return p.returncode, p.stdout + p.stderr


def kill9(bench: Bench, name: str) -> int:
    """SIGKILL one node of ``bench``; returns its exit code (-9)."""
    p = bench.procs[name]
    p.signal(signal.SIGKILL)
    return p.proc.wait(10)


def stop_all(*benches) -> dict:
    codes = {}
    for b in benches:
        if b is not None:
            codes.update(b.stop())
    return codes


# ---- diagnostics ---------------------------------------------------------------------------------
def statuses(observer, name: str) -> list[tuple]:
    """(level, message, values) of every /diagnostics status called ``name`` seen so far."""
    with observer.lock:
        msgs = list(observer.diagnostics)
    return [(s.level, s.message, {kv.key: kv.value for kv in s.values}) for m in msgs for s in m.status
            if s.name == name]


SIM_STATUS = "amb/sim_node: lockstep"
CONTROLLER_STATUS = "amb/controller_node: loop"
DAQ_STATUS = "daq_node: recorder"


# ---- the DAQ's recording status --------------------------------------------------------------------
class RecordingWatch:
    """/daq/recording (reliable, transient local) on the observer's node: every state seen."""

    def __init__(self, observer):
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
        from std_msgs.msg import String
        self.observer = observer
        self.states: list[dict] = []
        observer.node.create_subscription(
            String, "/daq/recording", self._on, QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                                                           durability=DurabilityPolicy.TRANSIENT_LOCAL))

    def _on(self, msg):
        with self.observer.lock:
            self.states.append(json.loads(msg.data))

    def closed_bags(self) -> list[str]:
        with self.observer.lock:
            out = []
            for s in self.states:
                if s.get("state") == "closed" and s.get("bag") and s["bag"] not in out and not s.get("recording"):
                    out.append(s["bag"])
            return out

    def wait_closed(self, n, timeout=STARTUP_S) -> str:
        """The n-th (1-based) bag closed since start."""
        self.observer.wait_for(lambda: len(self.closed_bags()) >= n, timeout, f"bag #{n} to be closed")
        return self.closed_bags()[n - 1]


# ---- independent clients ---------------------------------------------------------------------------
class Client:
    """An rclpy node in its own context (as another process would be), with a spinning thread."""

    def __init__(self, domain, name):
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node
        from std_srvs.srv import Trigger
        self.ctx = Context()
        rclpy.init(context=self.ctx, domain_id=domain.id)
        self.node = Node(name, namespace="amb", context=self.ctx)
        self.ex = SingleThreadedExecutor(context=self.ctx)
        self.ex.add_node(self.node)
        self.clis = {s: self.node.create_client(Trigger, s) for s in ("fail", "restore")}
        self._stop = False
        self.th = threading.Thread(target=self._spin, daemon=True)
        self.th.start()

    def _spin(self):
        while not self._stop:
            try:
                self.ex.spin_once(timeout_sec=0.02)
            except Exception:
                if self._stop:
                    return
                raise

    def ready(self, service, timeout=STARTUP_S):
        assert self.clis[service].wait_for_service(timeout_sec=timeout), f"{service} not available"

    def call_async(self, service):
        from std_srvs.srv import Trigger
        return self.clis[service].call_async(Trigger.Request())

    def close(self):
        import rclpy
        self._stop = True
        self.th.join(2.0)
        self.ex.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        rclpy.shutdown(context=self.ctx)


def concurrent(clients, service, timeout=STARTUP_S) -> list[tuple[bool, str, float]]:
    """The same Trigger service called by every client at once: [(success, message, wall s)]."""
    for c in clients:
        c.ready(service)
    barrier = threading.Barrier(len(clients))
    results = [None] * len(clients)

    def one(i, c):
        barrier.wait()
        t0 = time.monotonic()
        fut = c.call_async(service)
        deadline = t0 + timeout
        while not fut.done():
            if time.monotonic() > deadline:
                results[i] = (None, f"no answer within {timeout:g} s", time.monotonic() - t0)
                return
            time.sleep(0.002)
        r = fut.result()
        results[i] = (r.success, r.message, time.monotonic() - t0)

    threads = [threading.Thread(target=one, args=(i, c)) for i, c in enumerate(clients)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout + 5)
    return results


# ---- bags --------------------------------------------------------------------------------------------
def read_bag_raw(bag) -> tuple[dict, dict]:
    """({topic: [(log_time_ns, raw CDR bytes)]}, metadata's rosbag2_bagfile_information)."""
    from rosbags.highlevel import AnyReader
    msgs: dict[str, list] = {}
    with AnyReader([Path(bag)]) as r:
        for conn, t, raw in r.messages():
            msgs.setdefault(conn.topic, []).append((t, bytes(raw)))
    meta = yaml.safe_load((Path(bag) / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    return msgs, meta


@functools.lru_cache(maxsize=1)
def _typestore():
    """rosbags' Jazzy typestore, built once: get_typestore builds a new one on every call (~20 ms
    here), which made the window check of a 0.25 s demo bag (512 truth and loop batches) take 12 s
    instead of 0.4 s."""
    from rosbags.typesys import Stores, get_typestore
    return get_typestore(Stores.ROS2_JAZZY)


def deserialize(raw, msgtype):
    return _typestore().deserialize_cdr(raw, msgtype)


def loop_index(raw: bytes) -> int:
    """data[0] (the sample index k) of a loop Float64MultiArray in CDR, without deserializing.

    Little-endian CDR, empty layout: 4 B encapsulation, dim count (u32), data_offset (u32), data
    length (u32), padding to 8, then the doubles.
    """
    assert raw[1] == 1, "little-endian CDR"
    ndim, _off, n = struct.unpack_from("<III", raw, 4)
    assert ndim == 0 and n >= 1, (ndim, n)
    return int(struct.unpack_from("<d", raw, 4 + 16)[0])


def metadata_counts(meta) -> dict:
    return {t["topic_metadata"]["name"]: int(t["message_count"]) for t in meta["topics_with_message_count"]}


# ---- processes ----------------------------------------------------------------------------------------
def rss_mib(pid) -> float:
    import psutil
    return psutil.Process(pid).memory_info().rss / 2 ** 20


def children_named(pid, module) -> list:
    import psutil
    return [c for c in psutil.Process(pid).children() if module in " ".join(c.cmdline())]


def graph_nodes(observer, namespace="/amb") -> list[str]:
    return sorted(n for n, ns in observer.node.get_node_names_and_namespaces() if ns == namespace)


def _bag_rows(msgs, topic) -> list:
    import numpy as np
    out = []
    for _, raw in msgs.get(topic, []):
        m = deserialize(raw, "std_msgs/msg/Float64MultiArray")
        out.append(np.asarray(m.data).reshape(int(m.layout.dim[0].size), int(m.layout.dim[1].size)))
    return out


def window_coverage(msgs, t_cut, pre, post, rate) -> list[str]:
    """What a bag misses of its recording window [t_cut - pre, t_cut + post] (s, sim time): [] if it
    holds every control sample k of it (k Ts in the window, Ts = 1/rate) once in its truth rows
    (/amb/truth/signals, k = t / Ts) and in its loop rows (/amb/truth/loop, column k)."""
    import math
    import numpy as np
    first = math.ceil(round((t_cut - pre) * rate, 6))
    last = math.floor(round((t_cut + post) * rate, 6))
    want = np.arange(first, last + 1)
    problems = []
    for topic, k_of in (("/amb/truth/signals", lambda r: np.rint(r[:, 0] * rate)),
                        ("/amb/truth/loop", lambda r: r[:, 1])):
        parts = _bag_rows(msgs, topic)
        if not parts:
            problems.append(f"{topic}: no rows")
            continue
        k = k_of(np.concatenate(parts)).astype(np.int64)
        inside = np.sort(k[(k >= first) & (k <= last)])
        if not np.array_equal(inside, want):
            missing = np.setdiff1d(want, inside)
            problems.append(f"{topic}: {inside.size} rows in the window's {want.size} samples k {first}..{last} "
                            f"({missing.size} missing, first {missing[:3].tolist()}; rows span k {k.min()}..{k.max()})")
    return problems

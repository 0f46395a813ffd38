"""Test-side helpers: a private ROS domain, the bench's nodes as processes, and an observer node.

Domains 215-232 (the other high range ROS documents as safe on Linux) are handed out with a
file lock, so parallel test runs of this suite (and the two xdist workers of `make test`) never
share one; the DAQ tests draw theirs from 1-100 (DAQ_DOMAINS) through the same locks.
"""
from __future__ import annotations

import fcntl
import json
import math
import os
import random
import threading
import time
from pathlib import Path

import numpy as np

LOCK_DIR = Path("/tmp/amb_bench_ros_domains")
DOMAINS = range(215, 233)
DAQ_DOMAINS = range(1, 101)

# generous wall-clock limits: the first numba load, a loaded 2-core machine
STARTUP_S = 180.0


class Domain:
    """A ROS_DOMAIN_ID of ``ids`` held exclusively (flock on LOCK_DIR/<id>.lock) until :meth:`release`."""

    def __init__(self, ids=DOMAINS):
        LOCK_DIR.mkdir(exist_ok=True)
        pool = ids
        ids = list(pool)
        random.shuffle(ids)
        deadline = time.monotonic() + 600
        while True:
            for i in ids:
                f = open(LOCK_DIR / f"{i}.lock", "w")
                try:
                    fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
                except OSError:
                    f.close()
                    continue
                self.id, self._f = i, f
                return
            if time.monotonic() > deadline:
                raise RuntimeError(f"no free ROS domain in {pool.start}-{pool.stop - 1}")
            time.sleep(0.5)

    def env(self) -> dict:
        return {"ROS_DOMAIN_ID": str(self.id), "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}

    def release(self):
        fcntl.flock(self._f, fcntl.LOCK_UN)
        self._f.close()


def bench(domain, sets=None, nodes=("sim_node", "controller_node"), out=False):
    from sim_node.bringup import Bench
    return Bench(sets=sets, nodes=nodes, env=domain.env(), out=out)


class Observer:
    """An rclpy node on the test's domain that records what the bench publishes.

    Truth batches become numpy rows (``rows()``), events dicts, the ~1 kHz topics lists; an
    executor thread spins it, so tests wait on conditions with wall-clock deadlines.
    """

    def __init__(self, domain, sensor=False):
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node
        from diagnostic_msgs.msg import DiagnosticArray
        from geometry_msgs.msg import WrenchStamped
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Float64MultiArray, String

        from amb_ros import lockstep as LS

        self.ctx = Context()
        rclpy.init(context=self.ctx, domain_id=domain.id)
        self.node = Node("test_observer", namespace="amb", context=self.ctx)
        self.executor = SingleThreadedExecutor(context=self.ctx)
        self.executor.add_node(self.node)
        self.lock = threading.Lock()
        self.batches: list[np.ndarray] = []
        self.labels: list[tuple] = []
        self.events: list[dict] = []
        self.joints: list = []
        self.contacts = {"left": [], "right": []}
        self.diagnostics: list = []
        self.sensor: list[tuple] = []
        n = self.node
        n.create_subscription(Float64MultiArray, LS.TRUTH_SIGNALS_TOPIC, self._on_truth, LS.TRUTH_QOS)
        n.create_subscription(String, LS.EVENTS_TOPIC, self._on_event, LS.EVENTS_QOS)
        n.create_subscription(JointState, LS.JOINT_STATES_TOPIC, lambda m: self._append(self.joints, m),
                              LS.TRUTH_QOS)
        for cb, topic in zip(("left", "right"), LS.CONTACT_TOPICS):
            n.create_subscription(WrenchStamped, topic, lambda m, cb=cb: self._append(self.contacts[cb], m),
                                  LS.TRUTH_QOS)
        n.create_subscription(DiagnosticArray, "/diagnostics", lambda m: self._append(self.diagnostics, m), 50)
        self._stop = False
        self._threads = [threading.Thread(target=self._spin, daemon=True)]
        if sensor:
            # every sensor sample, read off its own wait set (an executor would fall behind)
            self.inbox = LS.Inbox(n, Float64MultiArray, LS.SENSOR_TOPIC,
                                  LS.LOOP_QOS.__class__(depth=100000, reliability=LS.LOOP_QOS.reliability,
                                                        history=LS.LOOP_QOS.history))
            self._threads.append(threading.Thread(target=self._drain, daemon=True))
        for t in self._threads:
            t.start()

    def _spin(self):
        while not self._stop:
            try:
                self.executor.spin_once(timeout_sec=0.05)
            except Exception:
                if self._stop:
                    return
                raise

    def _drain(self):
        while not self._stop:
            msg = self.inbox.take(0.1)
            if msg is not None:
                with self.lock:
                    self.sensor.append(tuple(msg.data))

    def _append(self, lst, m):
        with self.lock:
            lst.append(m)

    def _on_truth(self, msg):
        dims = msg.layout.dim
        rows = np.array(msg.data).reshape(dims[0].size, dims[1].size)
        with self.lock:
            self.labels.append((dims[0].label, dims[1].label))
            self.batches.append(rows)

    def _on_event(self, msg):
        with self.lock:
            self.events.append(json.loads(msg.data))

    # ---- queries --------------------------------------------------------------------------
    def rows(self) -> np.ndarray:
        with self.lock:
            if not self.batches:
                return np.zeros((0, 0))
            return np.concatenate(self.batches)

    def sim_time(self) -> float:
        with self.lock:
            return float(self.batches[-1][-1, 0]) if self.batches else -math.inf

    def wait_for(self, predicate, timeout, what):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if predicate():
                return
            time.sleep(0.05)
        raise AssertionError(f"timed out after {timeout:g} s (wall) waiting for {what}")

    def wait_sim_time(self, t, timeout=STARTUP_S):
        self.wait_for(lambda: self.sim_time() >= t, timeout, f"sim time {t:g} s")

    def kinds(self):
        with self.lock:
            return [e["kind"] for e in self.events]

    def trigger(self, service, timeout=STARTUP_S):
        """(success, message) of a std_srvs/Trigger call from this node's rclpy client."""
        from std_srvs.srv import Trigger
        cli = self.node.create_client(Trigger, service)
        try:
            if not cli.wait_for_service(timeout_sec=timeout):
                raise AssertionError(f"service {service} not available within {timeout:g} s")
            future = cli.call_async(Trigger.Request())
            deadline = time.monotonic() + timeout
            while not future.done():
                if time.monotonic() > deadline:
                    raise AssertionError(f"service {service} did not answer within {timeout:g} s")
                time.sleep(0.01)
            r = future.result()
            return r.success, r.message
        finally:
            self.node.destroy_client(cli)

    def close(self):
        import rclpy
        self._stop = True
        if hasattr(self, "inbox"):
            self.inbox.stopped = True
        for t in self._threads:
            t.join(timeout=2.0)
        self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        rclpy.shutdown(context=self.ctx)


def orbit_radius(rows, columns, cb):
    """Journal-centre distance from the housing axis at catcher bearing ``cb`` (m), per row."""
    c = {n: i for i, n in enumerate(columns)}
    return np.hypot(rows[:, c[f"{cb}_journal_x"]], rows[:, c[f"{cb}_journal_y"]])

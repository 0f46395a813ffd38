"""A stand-in for sim_node/controller_node in daq tests: publishes the bench's topic contract
(/clock, /amb/truth/signals and /amb/truth/loop batches, /amb/events, /amb/sensor_voltage,
/amb/control_current, /amb/truth/joint_states) from a real amb_plant drop, so daq_node can be
tested before (and independently of) the real nodes. Truth rows come from run_drop (100 kHz
output grid); each batch covers ``batch`` s of sim time. The loop batches have one row per truth
row (k = t / 10 us, the probe volts, constant currents and switches); the per-sample topics run
at a reduced rate (``controller_every``).
"""
from __future__ import annotations

import json
import time

import numpy as np
import rclpy
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from builtin_interfaces.msg import Time
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension, String

from amb_plant.truth import COLUMN, TRUTH_COLUMNS

LOOP_COLUMNS = ("t", "k", "v_x1", "v_y1", "v_x2", "v_y2", "i_x1", "i_y1", "i_x2", "i_y2",
                "zeta_x1", "zeta_y1", "zeta_x2", "zeta_y2")
CURRENTS = (0.1, 0.2, 0.3, 0.4)


def stamp(t: float) -> Time:
    ns = int(round(t * 1e9))
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def _batch(rows: np.ndarray, columns) -> Float64MultiArray:
    """A truth-style batch: dim[0] the samples, dim[1] the columns named in its label."""
    m = Float64MultiArray()
    m.layout.dim = [MultiArrayDimension(label="samples", size=rows.shape[0], stride=rows.size),
                    MultiArrayDimension(label=",".join(columns), size=rows.shape[1], stride=rows.shape[1])]
    m.data = rows.reshape(-1).tolist()
    return m


class BenchPublisher(Node):
    def __init__(self, name="fake_bench", context=None):
        super().__init__(name, context=context)
        rel = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        self.clock_pub = self.create_publisher(Clock, "/clock", 10)
        self.truth_pub = self.create_publisher(Float64MultiArray, "/amb/truth/signals", rel)
        self.loop_pub = self.create_publisher(Float64MultiArray, "/amb/truth/loop", rel)
        self.sv_pub = self.create_publisher(Float64MultiArray, "/amb/sensor_voltage", rel)
        self.cc_pub = self.create_publisher(Float64MultiArray, "/amb/control_current", rel)
        self.js_pub = self.create_publisher(JointState, "/amb/truth/joint_states", rel)
        self.ev_pub = self.create_publisher(String, "/amb/events", QoSProfile(
            depth=100, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL))
        self.published = {"/amb/truth/signals": [], "/amb/truth/loop": [], "/amb/events": [],
                          "/amb/sensor_voltage": [], "/amb/control_current": [], "/amb/truth/joint_states": []}

    def wait_for_subscriber(self, topic="/amb/truth/signals", timeout=20.0):
        pub = {"/amb/truth/signals": self.truth_pub}[topic]
        t0 = time.monotonic()
        while pub.get_subscription_count() == 0:
            if time.monotonic() - t0 > timeout:
                raise TimeoutError(f"no subscriber on {topic}")
            time.sleep(0.05)

    def play(self, result, t_start=None, t_end=None, batch=1e-3, controller_every=1e-4, pace=0.002,
             events=True, stop=None):
        """Publish the run's rows in [t_start, t_end] (sim s). ``stop()`` may end it early."""
        t = result.t
        rows_all = result.truth
        t_start = t[0] if t_start is None else t_start
        t_end = t[-1] if t_end is None else t_end
        evs = sorted(([{"t": result.t_cut, "kind": "power_cut", "cb": -1, "detail": "test"}] if events else [])
                     + [{"t": e.t, "kind": e.kind, "cb": e.cb, "detail": e.detail} for e in result.events
                        if e.kind != "power_cut"] if events else [], key=lambda e: e["t"])
        evs = [e for e in evs if t_start <= e["t"] <= t_end]
        ei = 0
        k = 0
        next_ctrl = t_start
        edge = t_start
        i0 = int(np.searchsorted(t, t_start))
        while edge < t_end - 1e-12:
            if stop is not None and stop():
                break
            edge = min(edge + batch, t_end)
            i1 = int(np.searchsorted(t, edge + 1e-12))
            if i1 <= i0:
                continue
            rows = rows_all[i0:i1]
            tb = float(rows[-1, 0])
            while ei < len(evs) and evs[ei]["t"] <= tb:
                text = json.dumps(evs[ei])
                self.ev_pub.publish(String(data=text))
                self.published["/amb/events"].append(text)
                ei += 1
            # controller signals at a reduced rate (test load), [k, t, ...]
            for r in rows:
                if r[0] + 1e-12 >= next_ctrl:
                    v = [float(k), float(r[0])] + [float(x) for x in r[1:5]]
                    self.sv_pub.publish(Float64MultiArray(data=v))
                    c = [float(k), float(r[0]), 0.1, 0.2, 0.3, 0.4, 1.0, 1.0, 1.0, 1.0]
                    self.cc_pub.publish(Float64MultiArray(data=c))
                    self.published["/amb/sensor_voltage"].append(v)
                    self.published["/amb/control_current"].append(c)
                    k += 1
                    next_ctrl = r[0] + controller_every
            self.truth_pub.publish(_batch(rows, TRUTH_COLUMNS))
            self.published["/amb/truth/signals"].append(rows.copy())
            loop = np.empty((rows.shape[0], len(LOOP_COLUMNS)))
            loop[:, 0] = rows[:, 0]
            loop[:, 1] = np.rint(rows[:, 0] * 1e5)
            loop[:, 2:6] = rows[:, 1:5]
            loop[:, 6:10] = CURRENTS
            loop[:, 10:14] = 1.0
            self.loop_pub.publish(_batch(loop, LOOP_COLUMNS))
            self.published["/amb/truth/loop"].append(loop)
            js = JointState(name=["rotor", "cb_left_inner_race"],
                            velocity=[float(rows[-1, COLUMN["rotor_speed"]]),
                                      float(rows[-1, COLUMN["left_inner_race_speed"]])])
            js.header.stamp = stamp(tb)
            self.js_pub.publish(js)
            self.published["/amb/truth/joint_states"].append(tb)
            self.clock_pub.publish(Clock(clock=stamp(tb)))
            i0 = i1
            if pace:
                time.sleep(pace)
        return self.published

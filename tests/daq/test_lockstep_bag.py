"""A bag of a real lockstep drop (sim_node + controller_node + daq_node over DDS) holds every
control sample of its window, once, with the values the plant published: its /amb/truth/loop
rows equal the batches an independent subscriber received, and their probe volts equal the
sensor_voltage samples seen on the wire (read off a wait set, as the controller reads them)."""
from __future__ import annotations

import json
import math
import time

import numpy as np
import pytest

from _graph import STARTUP_S, Observer

PRE, POST = 0.005, 0.03            # s of sim time around the cut


class _Watch:
    """/amb/truth/loop batches and /daq/recording states, on the observer's node."""

    def __init__(self, obs):
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
        from std_msgs.msg import Float64MultiArray, String
        from amb_ros import lockstep as LS
        self.obs = obs
        self.loop: list[np.ndarray] = []
        self.states: list[dict] = []
        obs.node.create_subscription(Float64MultiArray, "/amb/truth/loop", self._on_loop, LS.TRUTH_QOS)
        obs.node.create_subscription(String, "/daq/recording", self._on_state, QoSProfile(
            depth=10, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL))

    def _on_loop(self, msg):
        d = msg.layout.dim
        rows = np.array(msg.data).reshape(int(d[0].size), int(d[1].size))
        with self.obs.lock:
            self.loop.append(rows)

    def _on_state(self, msg):
        with self.obs.lock:
            self.states.append(json.loads(msg.data))

    def closed(self):
        with self.obs.lock:
            return [s for s in self.states if s.get("state") == "closed" and not s.get("recording")]


def _bag_rows(bag, topic):
    from pathlib import Path
    from rosbags.highlevel import AnyReader
    out = []
    with AnyReader([Path(bag)]) as r:
        conns = [c for c in r.connections if c.topic == topic]
        for conn, _t, raw in r.messages(connections=conns):
            m = r.deserialize(raw, conn.msgtype)
            out.append(np.asarray(m.data).reshape(int(m.layout.dim[0].size), int(m.layout.dim[1].size)))
    return out


@pytest.fixture()
def lockstep_drop(domain, tmp_path):
    from sim_node.bringup import Bench
    obs = Observer(domain, sensor=True)
    watch = _Watch(obs)
    sets = {"daq_node.bag_dir": str(tmp_path), "daq_node.pre_trigger_s": PRE, "daq_node.post_trigger_s": POST}
    rig = Bench(sets=sets, nodes=("sim_node", "daq_node"), env=domain.env(), out=False)
    ctrl = Bench(nodes=("controller_node",), env=domain.env(), out=False)
    try:
        rig.start()
        # every reader matched before the controller starts the loop: nobody misses a sample
        obs.wait_for(lambda: obs.node.count_subscribers("/amb/truth/loop") >= 2
                     and obs.node.count_publishers("/amb/truth/loop") >= 1
                     and obs.inbox.publisher_count() >= 1, STARTUP_S, "loop topics matched")
        time.sleep(1.0)
        ctrl.start()
        ok, message = obs.trigger("restore")
        assert ok, message
        ok, message = obs.trigger("fail")
        assert ok, message
        t_cut = float(message.split("t=")[1].split()[0])
        obs.wait_for(lambda: watch.closed(), STARTUP_S, "the drop's bag to be closed")
        state = watch.closed()[0]
        last = math.floor(round((t_cut + POST) * 1e5, 6))
        obs.wait_for(lambda: watch.loop and watch.loop[-1][-1, 1] >= last, 30, "the window's last loop batch")
        with obs.lock:
            loop, sensor = list(watch.loop), list(obs.sensor)
    finally:
        ctrl.stop()
        rig.stop()
        obs.close()
    return dict(t_cut=t_cut, state=state, loop=loop, sensor=sensor)


def test_a_lockstep_bag_holds_every_sample_of_its_window_as_published(lockstep_drop):
    d = lockstep_drop
    bag = d["state"]["bag"]
    assert d["state"]["missing_samples"] == 0 and d["state"]["lost"] == 0, d["state"]
    first = math.ceil(round((d["t_cut"] - PRE) * 1e5, 6))
    last = math.floor(round((d["t_cut"] + POST) * 1e5, 6))

    parts = _bag_rows(bag, "/amb/truth/loop")
    published = {int(rows[0, 1]): rows for rows in d["loop"]}
    for rows in parts:                                       # each batch as published, bit for bit
        np.testing.assert_array_equal(rows, published[int(rows[0, 1])])
    rows = np.concatenate(parts)
    k = rows[:, 1].astype(np.int64)
    assert np.array_equal(k, np.arange(k[0], k[0] + k.size)), "once each, in order"
    sent = np.concatenate(d["loop"])
    sent_k = sent[:, 1].astype(np.int64)
    in_window = (k >= first) & (k <= last)
    assert np.array_equal(k[in_window], np.arange(first, last + 1)), "every sample of the window"
    assert in_window.sum() == ((sent_k >= first) & (sent_k <= last)).sum() == last - first + 1

    # the probe volts are the sensor_voltage samples the plant sent (the handshake topic)
    wire = {}
    for s in d["sensor"]:
        wire.setdefault(int(s[0]), s)
    seen = [kk for kk in range(first, last + 1) if kk in wire]
    assert len(seen) == last - first + 1, f"the test's reader saw {len(seen)} of {last - first + 1} samples"
    w = np.array([wire[kk] for kk in seen])
    np.testing.assert_array_equal(rows[in_window][:, [1, 0, 2, 3, 4, 5]], w)

    # the analysis reads it: the loop is complete and the switches went off at the cut
    from amb_daq.bagread import load_run
    from amb_daq.report import loop_record
    run = load_run(bag, keep_raw=False)
    rec = loop_record(run)
    assert rec["complete"] and rec["samples"] == k.size
    assert rec["power_off_from_s"] == pytest.approx(d["t_cut"], abs=1.5e-5)

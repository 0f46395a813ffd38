"""A bag of a real lockstep drop (sim_node + controller_node + daq_node over DDS) holds every
control sample of its window, once, with the values the plant published: its /amb/truth/loop
rows equal the batches an independent subscriber received, and their probe volts equal the
sensor_voltage samples seen on the wire (read off a wait set, as the controller reads them).
The cut comes once daq_node says its ring holds the pre-trigger window (as amb-bench demo and
fail wait): the truth and loop rows cover [t_cut - pre, t_cut + post], the bag says so, and it
records the QoS sim_node publishes with."""
from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from _graph import STARTUP_S, Domain, Observer

# s of sim time around the cut; PRE is longer than the plant takes to levitate plus amb-bench's start (a
# cut at 37 ms came without the wait, tried), so
# a cut at the first chance would come before the recorder holds its window
PRE, POST = 0.15, 0.03
# s of sim time the bag stays open past its window for late topics (daq_node's default 0.1 s is for
# a power_cut that comes ~45 ms late after a controller timeout, docs/FAULTS.md). This cut is asked
# by amb-bench fail in the running loop: its event reaches a subscriber with the truth batch of its
# sample (0.3-1.2 ms ahead, measured in tests/faults/test_soak.py). 20 ms = 20 batches; a straggler
# later than that would show as a missing sample below: the checks get stricter, not looser.
SLACK = 0.02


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
    from rosbags.highlevel import AnyReader
    out = []
    with AnyReader([Path(bag)]) as r:
        conns = [c for c in r.connections if c.topic == topic]
        for conn, _t, raw in r.messages(connections=conns):
            m = r.deserialize(raw, conn.msgtype)
            out.append(np.asarray(m.data).reshape(int(m.layout.dim[0].size), int(m.layout.dim[1].size)))
    return out


@pytest.fixture(scope="module")
def lockstep_drop(tmp_path_factory):
    """One drop for the module's tests (a lockstep drop costs about a minute here)."""
    from sim_node.bringup import Bench
    domain = Domain()
    tmp_path = tmp_path_factory.mktemp("lockstep_bags")
    obs = Observer(domain, sensor=True)
    watch = _Watch(obs)
    # sim_node holds sample 0 until daq_node reads truth/loop (startup_recorders, set by Bench with
    # daq_node) and its handshake until the controller and this observer read sensor_voltage
    sets = {"daq_node.bag_dir": str(tmp_path), "daq_node.pre_trigger_s": PRE, "daq_node.post_trigger_s": POST,
            "daq_node.arrival_slack_s": SLACK, "sim_node.startup_subscribers": 2}
    rig = Bench(sets=sets, nodes=("sim_node", "daq_node"), env=domain.env(), out=False)
    ctrl = Bench(nodes=("controller_node",), env=domain.env(), out=False)
    try:
        rig.start()
        # every reader matched before the controller starts the loop: nobody misses a sample
        obs.wait_for(lambda: obs.node.count_subscribers("/amb/truth/loop") >= 2
                     and obs.node.count_publishers("/amb/truth/loop") >= 1
                     and obs.inbox.publisher_count() >= 1, STARTUP_S, "loop topics matched")
        ctrl.start()
        ok, message = obs.trigger("restore")
        assert ok, message
        # the user's command: amb-bench fail waits until daq_node holds its pre-trigger window
        cli = subprocess.run([str(Path(sys.executable).with_name("amb-bench")), "fail"], capture_output=True,
                             text=True, timeout=STARTUP_S, env={**os.environ, **domain.env()})
        assert cli.returncode == 0, cli.stdout + cli.stderr
        assert "recorder armed" in cli.stderr, cli.stderr
        message = cli.stdout.split("message:", 1)[1].strip()
        t_cut = float(message.split("t=")[1].split()[0])
        obs.wait_for(lambda: watch.closed(), STARTUP_S, "the drop's bag to be closed")
        state = watch.closed()[0]
        last = math.floor(round((t_cut + POST) * 1e5, 6))
        obs.wait_for(lambda: watch.loop and watch.loop[-1][-1, 1] >= last, 30, "the window's last loop batch")
        # and this test's own per-sample reader past it too: it runs behind under load (one callback per
        # sample), and the bag, which closes SLACK after the window, no longer gives it seconds to catch up
        obs.wait_for(lambda: obs.sensor and obs.sensor[-1][0] >= last, 60, "the test's sensor reader past the window")
        with obs.lock:
            loop, sensor = list(watch.loop), list(obs.sensor)
    finally:
        ctrl.stop()
        rig.stop()
        obs.close()
        domain.release()
    return dict(t_cut=t_cut, state=state, loop=loop, sensor=sensor)


def test_the_bag_covers_its_window_in_truth_and_loop_rows_and_says_so(lockstep_drop):
    """Issue 13.3: the demo's SDCB bag began 0.31 ms after its cut and was called complete. Read
    back with rosbags: both batch topics hold every sample of [t_cut - pre, t_cut + post] without
    a gap; custom_data says complete with the window asked for and covered; the report agrees."""
    import yaml
    d = lockstep_drop
    bag = d["state"]["bag"]
    ts = 1e-5
    for topic in ("/amb/truth/signals", "/amb/truth/loop"):
        t = np.concatenate([rows[:, 0] for rows in _bag_rows(bag, topic)])
        assert np.all(np.diff(t) > 0) and np.all(np.diff(t) < 1.5 * ts), f"{topic}: no gap, in order"
        assert t[0] <= d["t_cut"] - PRE + 1e-12 and t[-1] >= d["t_cut"] + POST - 1e-12, (topic, t[0], t[-1])
    custom = yaml.safe_load((Path(bag) / "metadata.yaml").read_text())["rosbag2_bagfile_information"]["custom_data"]
    assert custom["complete"] == "true" and d["state"]["complete"] is True
    assert float(custom["window_start_s"]) == pytest.approx(d["t_cut"] - PRE, abs=1e-9)
    assert float(custom["window_end_s"]) == pytest.approx(d["t_cut"] + POST, abs=1e-9)
    assert float(custom["covered_from_s"]) <= d["t_cut"] - PRE and float(custom["covered_to_s"]) >= d["t_cut"] + POST
    from amb_daq.bagread import load_run
    from amb_daq.report import loop_record
    assert loop_record(load_run(bag, keep_raw=False))["complete"] is True


def test_the_bag_records_the_qos_sim_node_publishes_with(lockstep_drop):
    """Issue 13.3: the demo bag said depth 100 for topics published with depth 200. The recorded
    offered_qos_profiles (channel metadata, read with the mcap reader) equal sim_node's own
    publisher profiles (amb_ros.lockstep): one publisher each, reliability, durability, history,
    depth."""
    import yaml
    from mcap.reader import make_reader
    from amb_ros import lockstep as LS
    bag = Path(lockstep_drop["state"]["bag"])
    with open(bag / f"{bag.name}_0.mcap", "rb") as f:
        channels = {c.topic: yaml.safe_load(c.metadata["offered_qos_profiles"])
                    for c in make_reader(f).get_summary().channels.values()}
    for topic, profile in (("/amb/truth/signals", LS.TRUTH_QOS), ("/amb/truth/loop", LS.TRUTH_QOS),
                           ("/amb/truth/joint_states", LS.TRUTH_QOS), ("/amb/truth/contact_left", LS.TRUTH_QOS),
                           ("/amb/events", LS.EVENTS_QOS)):
        (q,) = channels[topic]
        assert (q["reliability"], q["durability"], q["history"], q["depth"]) == (
            profile.reliability.name.lower(), profile.durability.name.lower(), profile.history.name.lower(),
            profile.depth), topic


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
    # The test's own per-sample reader is the weak link under load (one rclpy callback per 10 us
    # sample, the very cost that made the DAQ record /amb/truth/loop instead): it may drop a few
    # samples on a loaded 2-core machine (5 of 18001 seen once). Every sample it did see must equal
    # the bag's row, and it must have seen nearly all of them for the comparison to mean something.
    seen = [kk for kk in range(first, last + 1) if kk in wire]
    assert len(seen) >= 0.99 * (last - first + 1), f"the test's reader saw {len(seen)} of {last - first + 1} samples"
    w = np.array([wire[kk] for kk in seen])
    np.testing.assert_array_equal(rows[in_window][np.isin(k[in_window], seen)][:, [1, 0, 2, 3, 4, 5]], w)

    # the analysis reads it: the loop is complete and the switches went off at the cut
    from amb_daq.bagread import load_run
    from amb_daq.report import loop_record
    run = load_run(bag, keep_raw=False)
    rec = loop_record(run)
    assert rec["complete"] and rec["samples"] == k.size
    assert rec["power_off_from_s"] == pytest.approx(d["t_cut"], abs=1.5e-5)

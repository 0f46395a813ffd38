"""daq_node as a process: a real drop recorded through the running node and read back with
rosbags; SIGINT/SIGTERM/SIGKILL; parameter errors; a disk that fills during recording; a node
started after a cut; the publishers' QoS in the bag; a relative bag_dir.

No fixed sleeps: every wait is on a condition with a deadline - subscriptions matched, the
recorder state (/daq/recording: messages received per topic, written, closed)."""
from __future__ import annotations

import json
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from conftest import node_env, start_daq_node

TS = get_typestore(Stores.ROS2_JAZZY)


def _wait(pred, timeout, what):
    t0 = time.monotonic()
    while not pred():
        if time.monotonic() - t0 > timeout:
            raise TimeoutError(what)
        time.sleep(0.05)


class Harness:
    """The stand-in bench publisher plus a listener for daq_node's outputs, spinning in a thread."""

    def __init__(self, ctx):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import JointState
        from std_msgs.msg import String
        from std_srvs.srv import Trigger
        from bench_publisher import BenchPublisher
        self.rclpy = rclpy
        self.pub = BenchPublisher(context=ctx)
        self.speed = []
        self.status = []
        self.pub.create_subscription(JointState, "/daq/speed",
                                     lambda m: self.speed.append(
                                         (m.header.stamp.sec * 10**9 + m.header.stamp.nanosec,
                                          list(m.velocity))), QoSProfile(depth=1000))
        self.pub.create_subscription(String, "/daq/recording", lambda m: self.status.append(json.loads(m.data)),
                                     QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                                                durability=DurabilityPolicy.TRANSIENT_LOCAL))
        self.start_cli = self.pub.create_client(Trigger, "/daq/start_recording")
        self.stop_cli = self.pub.create_client(Trigger, "/daq/stop_recording")
        self.ex = SingleThreadedExecutor(context=ctx)
        self.ex.add_node(self.pub)
        self._run = True
        self.th = threading.Thread(target=self._spin, daemon=True)
        self.th.start()

    def _spin(self):
        while self._run:
            self.ex.spin_once(timeout_sec=0.02)

    def call(self, cli, timeout=20.0):
        from std_srvs.srv import Trigger
        assert cli.wait_for_service(timeout_sec=timeout)
        fut = cli.call_async(Trigger.Request())
        _wait(fut.done, timeout, "service call")
        return fut.result()

    def ready(self, loop_topics=False):
        """daq_node is up and every topic the stand-in publishes is matched with its reader."""
        p = self.pub
        pubs = [p.truth_pub, p.loop_pub, p.js_pub, p.ev_pub] + ([p.sv_pub, p.cc_pub] if loop_topics else [])
        _wait(lambda: all(x.get_subscription_count() >= 1 for x in pubs), 60, "daq_node's subscriptions matched")
        _wait(lambda: self.status, 20, "daq_node status")

    def last_status(self):
        return self.status[-1] if self.status else {}

    def wait_received(self, topics, timeout=60.0, before=None):
        """Until daq_node says (recorder state, ~1 Hz) it received every message published on
        ``topics`` so far (less ``before[topic]``, published before it ran)."""
        want = {t: len(self.pub.published[t]) - (before or {}).get(t, 0) for t in topics}
        _wait(lambda: all(self.last_status().get("received", {}).get(t, 0) >= n for t, n in want.items()),
              timeout, f"daq_node to receive {want} (has {self.last_status().get('received')})")

    def close(self):
        self._run = False
        self.th.join(5)
        self.ex.shutdown()
        self.pub.destroy_node()


def _read_bag(bag):
    msgs = {}
    with AnyReader([Path(bag)], default_typestore=TS) as r:
        types = {c.topic: c.msgtype for c in r.connections}
        for conn, t, raw in r.messages():
            msgs.setdefault(conn.topic, []).append((t, r.deserialize(raw, conn.msgtype)))
    meta = yaml.safe_load((Path(bag) / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    return msgs, types, meta


def _bags(root):
    return sorted(p for p in Path(root).iterdir() if p.is_dir())


@pytest.fixture()
def harness(ros_context):
    h = Harness(ros_context)
    yield h
    h.close()


def _stop(proc, sig=signal.SIGINT, timeout=30):
    if proc.poll() is None:
        proc.send_signal(sig)
    return proc.wait(timeout)


def test_drop_recorded_through_the_running_node(ddcb_drop, tmp_path, ros_domain, harness, params):
    r = ddcb_drop
    pre, post = 0.005, 0.08
    proc = start_daq_node(ros_domain, f"bag_dir:={tmp_path}", f"pre_trigger_s:={pre}",
                          f"post_trigger_s:={post}", "chunk_duration_s:=0.02", log=tmp_path / "node.log")
    try:
        harness.ready()
        harness.pub.play(r, t_start=r.t_cut - 0.04, t_end=r.t_cut + post + 0.12, pace=0.003)  # + arrival slack
        _wait(lambda: harness.status and harness.status[-1]["state"] == "closed", 60, "recording closed")
    finally:
        assert _stop(proc) == 0
    (bag,) = _bags(tmp_path)
    assert bag.name.endswith("_ddcb")
    msgs, types, meta = _read_bag(bag)
    # every topic, type and count of metadata.yaml is what is read
    listed = {t["topic_metadata"]["name"]: (t["topic_metadata"]["type"], t["message_count"])
              for t in meta["topics_with_message_count"]}
    assert {k: v for k, v in listed.items() if v[1]} == {k: (types[k], len(v)) for k, v in msgs.items()}
    assert meta["message_count"] == sum(len(v) for v in msgs.values())
    for topic in ("/amb/truth/signals", "/amb/truth/loop", "/amb/events",
                  "/daq/raw/mod1", "/daq/raw/mod2", "/daq/raw/mod3", "/daq/displacement", "/daq/speed",
                  "/daq/temperature/cb_left_inner_race", "/amb/truth/joint_states"):
        assert topic in msgs, topic
    # the per-sample loop topics are not even subscribed to by default (/amb/truth/loop has them)
    assert "/amb/sensor_voltage" not in listed and "/amb/control_current" not in listed
    # times: sim time, monotonic per topic, inside the trigger window
    t_cut_ns = int(round(r.t_cut * 1e9))
    for topic, items in msgs.items():
        ts = np.array([t for t, _ in items])
        assert np.all(np.diff(ts) >= 0), topic
        assert ts[0] >= t_cut_ns - int(pre * 1e9) - 2_000_000, topic
        assert ts[-1] <= t_cut_ns + int((post + 0.003) * 1e9), topic
    # values: the truth and loop batches are the published rows, every batch that reaches into
    # the window [t_cut - pre, t_cut + post], so every sample of the window is in the bag
    for topic in ("/amb/truth/signals", "/amb/truth/loop"):
        sent = harness.pub.published[topic]
        published = {round(float(rows[0, 0]), 9): rows for rows in sent}
        window = [rows for rows in sent if rows[-1, 0] >= r.t_cut - pre - 1e-12 and rows[0, 0] <= r.t_cut + post + 1e-12]
        got = msgs[topic]
        assert len(got) == len(window) >= int((pre + post) / 1e-3), topic
        for (t, m), want in zip(got, window):
            rows = np.asarray(m.data).reshape(int(m.layout.dim[0].size), -1)
            np.testing.assert_array_equal(rows, want)
            np.testing.assert_array_equal(rows, published[round(float(rows[0, 0]), 9)])
            assert t == int(round(rows[-1, 0] * 1e9))
        rows = np.vstack([np.asarray(m.data).reshape(int(m.layout.dim[0].size), -1) for _, m in got])
        assert rows[0, 0] <= r.t_cut - pre + 1e-9 and rows[-1, 0] >= r.t_cut + post - 1e-9, topic
    loop = np.vstack([np.asarray(m.data).reshape(int(m.layout.dim[0].size), -1) for _, m in msgs["/amb/truth/loop"]])
    assert np.array_equal(loop[:, 1], np.arange(loop[0, 1], loop[0, 1] + loop.shape[0])), "every k once, in order"
    kinds = [json.loads(m.data)["kind"] for _, m in msgs["/amb/events"]]
    assert "power_cut" in kinds
    # the DAQ's outputs in the bag are what the node published
    got = {t: v for t, v in harness.speed}
    for t, m in msgs["/daq/speed"]:
        assert t in got and got[t] == pytest.approx(list(m.velocity), nan_ok=True)   # NaN: no estimate
        assert list(m.name) == ["rotor", "cb_left_inner_race", "cb_left_intermediate_race", "cb_right_inner_race",
                                "cb_right_intermediate_race"]
    # and they measure the plant: probe displacement within 1 LSB (20 V / 2^16 over 20 V/mm)
    from amb_plant.truth import COLUMN
    disp = np.vstack([np.asarray(m.data).reshape(-1, 5) for _, m in msgs["/daq/displacement"]])
    allrows = np.vstack(harness.pub.published["/amb/truth/signals"])
    x1_true = np.interp(disp[:, 0], allrows[:, 0], allrows[:, COLUMN["probe_x1_voltage"]]) / 20e3 - 125e-6
    assert np.max(np.abs(disp[:, 1] - x1_true)) <= (20 / 65536) / 20e3
    assert meta["custom_data"]["trigger"] == "power_cut"
    assert float(meta["custom_data"]["t_cut"]) == pytest.approx(r.t_cut)


def test_the_per_sample_loop_topics_are_recorded_when_asked(ddcb_drop, tmp_path, ros_domain, harness):
    r = ddcb_drop
    proc = start_daq_node(ros_domain, f"bag_dir:={tmp_path}", "auto_trigger:=false", "record_loop_topics:=true",
                          log=tmp_path / "node.log")
    try:
        harness.ready(loop_topics=True)
        assert harness.call(harness.start_cli).success
        harness.pub.play(r, t_start=r.t_cut - 0.01, t_end=r.t_cut + 0.02, pace=0.003)
        harness.wait_received(("/amb/sensor_voltage", "/amb/control_current", "/amb/truth/loop"))
        res = harness.call(harness.stop_cli)
        assert res.success and "lockstep samples never reached" not in res.message, res.message
    finally:
        assert _stop(proc) == 0
    (bag,) = _bags(tmp_path)
    msgs, types, meta = _read_bag(bag)
    for topic in ("/amb/sensor_voltage", "/amb/control_current"):
        sent = harness.pub.published[topic]
        assert [list(m.data) for _, m in msgs[topic]] == sent, topic
        assert [t for t, _ in msgs[topic]] == [int(round(v[1] * 1e9)) for v in sent]
    assert len(msgs["/amb/truth/loop"]) == len(harness.pub.published["/amb/truth/loop"])


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_sigint_and_sigterm_leave_a_complete_bag(sig, ddcb_drop, tmp_path, ros_domain, harness):
    r = ddcb_drop
    proc = start_daq_node(ros_domain, f"bag_dir:={tmp_path}", "auto_trigger:=false", log=tmp_path / "node.log")
    try:
        harness.ready()
        res = harness.call(harness.start_cli)
        assert res.success, res.message
        harness.pub.play(r, t_start=r.t_cut - 0.01, t_end=r.t_cut + 0.03, pace=0.003)
        harness.wait_received(("/amb/truth/signals",))
    finally:
        assert _stop(proc, sig) == 0
    (bag,) = _bags(tmp_path)
    msgs, types, meta = _read_bag(bag)
    assert len(msgs["/amb/truth/signals"]) == len(harness.pub.published["/amb/truth/signals"])
    assert meta["message_count"] == sum(len(v) for v in msgs.values())
    assert meta["custom_data"]["trigger"] == "service"


def test_sigkill_loses_at_most_the_last_chunk_and_repair_restores_the_rest(ddcb_drop, tmp_path, ros_domain,
                                                                           harness):
    """Killed mid-stream: the repaired bag is a prefix of what was sent, short of what the node had
    received when it was killed by at most the open chunk (chunk_duration) and the messages the
    writer held for log-time order (arrival_slack of sim time), plus one batch in the queue."""
    r = ddcb_drop
    chunk, slack = 0.01, 0.005
    proc = start_daq_node(ros_domain, f"bag_dir:={tmp_path}", "auto_trigger:=false",
                          f"chunk_duration_s:={chunk}", f"arrival_slack_s:={slack}", log=tmp_path / "node.log")
    stop = threading.Event()
    try:
        harness.ready()
        assert harness.call(harness.start_cli).success
        player = threading.Thread(target=harness.pub.play, args=(r,), kwargs=dict(
            t_start=r.t_cut - 0.01, t_end=r.t_cut + 0.2, pace=0.02, stop=stop.is_set), daemon=True)
        player.start()
        _wait(lambda: harness.last_status().get("received", {}).get("/amb/truth/signals", 0) >= 40, 60,
              "40 truth batches received")
        received = harness.last_status()["received"]["/amb/truth/signals"]
    finally:
        proc.kill()
        proc.wait(10)
        stop.set()
    player.join(10)
    (bag,) = _bags(tmp_path)
    assert not (bag / "metadata.yaml").exists()
    out = subprocess.run([str(Path(sys.executable).with_name("amb-bag-repair")), str(bag)],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert "recovered" in out.stdout
    msgs, types, meta = _read_bag(bag)
    sent = harness.pub.published["/amb/truth/signals"]
    got = msgs["/amb/truth/signals"]
    assert received - int(round((chunk + slack) / 1e-3)) - 2 <= len(got) < len(sent), (received, len(got))
    for (t, m), rows in zip(got, sent):          # a prefix of what was sent, in order
        np.testing.assert_array_equal(np.asarray(m.data).reshape(rows.shape), rows)
    assert meta["message_count"] == sum(len(v) for v in msgs.values())


def _run_bad(tmp_path, ros_domain, *args):
    exe = str(Path(sys.executable).with_name("daq_node"))
    cmd = [exe, "--ros-args"] + [x for a in args for x in ("-p", a)]
    return subprocess.run(cmd, env=node_env(ros_domain), capture_output=True, text=True, timeout=60)


@pytest.mark.parametrize("arg,expect", [
    ("pre_trigger_s:=20.0", ["pre_trigger_s", "20.0", "[0, 10]"]),
    ("daq.ni9215.sample_rate_hz:=200000.0", ["daq.ni9215.sample_rate_hz", "200000.0", "(0, 100000] Hz"]),
    ("catcher:=tdcb", ["catcher", "tdcb", "ddcb | sdcb"]),
    ("run_label:=../../escape", ["run_label", "'../../escape'", "no path separator, no '..'"]),
])
def test_bad_start_up_value_exits_non_zero_with_one_line(arg, expect, tmp_path, ros_domain):
    out = _run_bad(tmp_path, ros_domain, f"bag_dir:={tmp_path}", arg)
    assert out.returncode == 2
    lines = [ln for ln in out.stderr.splitlines() if ln.startswith("daq_node:")]
    assert len(lines) == 1, out.stderr
    for e in expect:
        assert e in lines[0], lines[0]


def test_bad_value_in_the_instrument_file_exits_non_zero(tmp_path, ros_domain):
    from amb_daq.params import DEFAULT_INSTRUMENTS_FILE
    bad = tmp_path / "inst.yaml"
    bad.write_text(DEFAULT_INSTRUMENTS_FILE.read_text().replace("resolution_bits: 16", "resolution_bits: 40"))
    out = _run_bad(tmp_path, ros_domain, f"instruments_file:={bad}")
    assert out.returncode == 2
    assert "daq.ni9215.resolution_bits = 40 is out of range: accepted [1, 24] bit" in out.stderr


def test_bad_runtime_value_is_refused(tmp_path, ros_domain, harness):
    from rclpy.parameter import Parameter
    from rclpy.parameter_client import AsyncParameterClient
    proc = start_daq_node(ros_domain, f"bag_dir:={tmp_path}", log=tmp_path / "node.log")
    try:
        harness.ready()
        cli = AsyncParameterClient(harness.pub, "daq_node")
        assert cli.wait_for_services(timeout_sec=20)

        def set_(name, value):
            fut = cli.set_parameters([Parameter(name, value=value)])
            _wait(fut.done, 20, "set_parameters")
            return fut.result().results[0]
        bad = set_("pre_trigger_s", 20.0)
        assert not bad.successful and "pre_trigger_s" in bad.reason and "out of range" in bad.reason, bad.reason
        ro = set_("daq.ni9215.sample_rate_hz", 10000.0)
        assert not ro.successful, ro.reason
        assert "read-only" in ro.reason and "daq.ni9215.sample_rate_hz" in ro.reason, ro.reason
        # the catcher is the plant's (read-only there too): bags cannot be labelled with another one
        ch = set_("catcher", "sdcb")
        assert not ch.successful and "read-only" in ch.reason, ch.reason
        # a run_label is part of the bag's directory name: no way out of bag_dir (issue 19 item 6)
        for label in ("../../escape", "a/b", "..", "x\\y"):
            bad = set_("run_label", label)
            assert not bad.successful and "run_label" in bad.reason and "no path separator" in bad.reason, bad.reason
        assert set_("run_label", "rig-2.b_1").successful
        ok = set_("pre_trigger_s", 0.1)
        assert ok.successful
    finally:
        assert _stop(proc) == 0


@pytest.fixture()
def small_disk(tmp_path):
    """A 1.5 MiB tmpfs (root) where the bag directory fills up during a recording."""
    mnt = tmp_path / "small"
    mnt.mkdir()
    res = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=1536k", "tmpfs", str(mnt)], capture_output=True)
    if res.returncode != 0:
        pytest.skip(f"cannot mount a size-limited tmpfs here: {res.stderr.decode().strip()}")
    yield mnt
    subprocess.run(["umount", "-l", str(mnt)])


def test_disk_full_stops_recording_keeps_serving_and_keeps_the_data(ddcb_drop, tmp_path, ros_domain, harness,
                                                                    small_disk):
    r = ddcb_drop
    proc = start_daq_node(ros_domain, f"bag_dir:={small_disk}", "auto_trigger:=false", "chunk_duration_s:=0.01",
                          "compression:=none", log=tmp_path / "node.log")
    try:
        harness.ready()
        assert harness.call(harness.start_cli).success
        harness.pub.play(r, t_start=r.t_cut - 0.01, t_end=r.t_cut + 0.12, pace=0.003,
                         stop=lambda: harness.status and harness.status[-1]["state"] == "failed")
        _wait(lambda: harness.status and harness.status[-1]["state"] == "failed", 30, "recording failure")
        st = harness.status[-1]
        assert "disk full" in st["error"] and "salvaged" in st["salvaged"]
        # the node keeps serving: services answer, parameters work, DAQ still publishes
        res = harness.call(harness.stop_cli)
        assert not res.success and "not recording" in res.message
        n_speed = len(harness.speed)
        harness.pub.play(r, t_start=r.t_cut + 0.12, t_end=r.t_cut + 0.14, pace=0.003)
        _wait(lambda: len(harness.speed) > n_speed, 10, "DAQ output after the failure")
        assert proc.poll() is None
    finally:
        assert _stop(proc) == 0
    (bag,) = _bags(small_disk)
    msgs, types, meta = _read_bag(bag)                 # what was written is a readable bag
    assert len(msgs["/amb/truth/signals"]) > 5
    assert meta["message_count"] == sum(len(v) for v in msgs.values())


def test_unwritable_bag_directory_is_refused_and_the_node_keeps_serving(tmp_path, ros_domain, harness):
    blocker = tmp_path / "not_a_directory"
    blocker.write_text("a file where the bag directory should go")
    proc = start_daq_node(ros_domain, f"bag_dir:={blocker}", "auto_trigger:=false", log=tmp_path / "node.log")
    try:
        harness.ready()
        res = harness.call(harness.start_cli)
        assert not res.success and "cannot create bag directory" in res.message
        res = harness.call(harness.stop_cli)
        assert not res.success and "not recording" in res.message
        assert proc.poll() is None
    finally:
        assert _stop(proc) == 0


def test_a_node_started_after_a_cut_makes_no_bag_and_records_the_publishers_qos(ddcb_drop, tmp_path, ros_domain,
                                                                               harness):
    """Issue 14.5: the stand-in bench cuts before daq_node runs; /amb/events (transient local)
    hands the old power_cut to the new node, which must not record a drop from it. A manual
    recording afterwards carries no t_cut, goes to $AMB_BAG_BASE/<relative bag_dir> (not the
    node's working directory, issue 13.8), and its offered_qos_profiles are the publishers':
    the graph's policies (a 4 s lifespan set on the contact publisher) with the contract's depth."""
    from geometry_msgs.msg import WrenchStamped
    from rclpy.duration import Duration
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from bench_publisher import stamp
    r = ddcb_drop
    harness.pub.play(r, t_start=r.t_cut - 0.01, t_end=r.t_cut + 0.01, pace=0.0)     # nobody records this
    before = {t: len(v) for t, v in harness.pub.published.items()}
    assert any('"power_cut"' in e for e in harness.pub.published["/amb/events"])
    contact = harness.pub.create_publisher(WrenchStamped, "/amb/truth/contact_left", QoSProfile(
        depth=7, reliability=ReliabilityPolicy.RELIABLE, lifespan=Duration(seconds=4)))
    base, cwd = tmp_path / "base", tmp_path / "cwd"
    base.mkdir()
    cwd.mkdir()
    proc = start_daq_node(ros_domain, "bag_dir:=rel/bags", "pre_trigger_s:=0.005", "post_trigger_s:=0.01",
                          log=tmp_path / "node.log", cwd=cwd, env={"AMB_BAG_BASE": str(base)})
    try:
        harness.ready()
        _wait(lambda: contact.get_subscription_count() >= 1, 30, "contact_left matched")
        _wait(lambda: harness.last_status().get("received", {}).get("/amb/events", 0) >= 1, 30,
              "the replayed events")
        harness.pub.play(r, t_start=r.t_cut + 0.05, t_end=r.t_cut + 0.08, pace=0.003)
        harness.wait_received(("/amb/truth/signals", "/amb/truth/loop"), before=before)
        st = harness.last_status()
        assert st["ignored_cuts"] >= 1 and st["t_cut"] is None and not st["recording"], st
        assert not (base / "rel" / "bags").exists() or not any((base / "rel" / "bags").iterdir()), "no drop bag"
        _wait(lambda: harness.last_status().get("armed"), 30, "the recorder armed")
        assert harness.call(harness.start_cli).success
        for i in range(3):
            w = WrenchStamped()
            w.header.stamp = stamp(r.t_cut + 0.081 + i * 1e-3)
            contact.publish(w)
        harness.pub.play(r, t_start=r.t_cut + 0.08, t_end=r.t_cut + 0.09, pace=0.003)
        harness.wait_received(("/amb/truth/signals",), before=before)
        _wait(lambda: harness.last_status().get("received", {}).get("/amb/truth/contact_left", 0) >= 3, 30,
              "the contact messages")
        res = harness.call(harness.stop_cli)
        assert res.success, res.message
    finally:
        assert _stop(proc) == 0
    assert not any(cwd.iterdir()), "nothing under the working directory"
    (bag,) = _bags(base / "rel" / "bags")
    msgs, types, meta = _read_bag(bag)
    assert meta["custom_data"]["trigger"] == "service" and "t_cut" not in meta["custom_data"]
    qos = {t["topic_metadata"]["name"]: t["topic_metadata"]["offered_qos_profiles"]
           for t in meta["topics_with_message_count"]}
    (c,) = qos["/amb/truth/contact_left"]
    assert c["lifespan"] == {"sec": 4, "nsec": 0} and c["reliability"] == "reliable"
    assert c["history"] == "keep_last" and c["depth"] == 200, "depth is not on the graph: the contract's"
    (e,) = qos["/amb/events"]
    assert e["durability"] == "transient_local" and e["lifespan"]["sec"] == 9223372036
    assert len(msgs["/amb/truth/contact_left"]) == 3

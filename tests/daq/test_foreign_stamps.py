"""Foreign stamps (issue 19 item 3): a /diagnostics message stamped with wall time by a node without
use_sim_time must not move the recorder's clock. Only the bench's own time (/clock, the truth rows)
does: the next power cut still triggers a bag with its whole window, the pre-trigger ring stays
bounded, and the foreign stamps are counted (daq_node puts the status on /diagnostics). The bag is
read back with rosbags' reader; the expected window is the cut time +- the options."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from rosbags.highlevel import AnyReader

from amb_daq.clock import BenchClock
from amb_daq.params import load_instruments
from amb_daq.session import DaqSession, RosbagsCodec, SessionOptions
from amb_plant import load_parameters

LOOP_COLUMNS = ("t", "k", "v_x1", "v_y1", "v_x2", "v_y2", "i_x1", "i_y1", "i_x2", "i_y2",
                "zeta_x1", "zeta_y1", "zeta_x2", "zeta_y2")
TS = 1e-5                       # s, control sample period
WALL_STAMP_S = 1_797_606_823    # a wall-clock stamp (2026), as a node without use_sim_time sends


def _loop_batch(codec, k0, n=100):
    k = np.arange(k0, k0 + n, dtype=float)
    rows = np.zeros((n, len(LOOP_COLUMNS)))
    rows[:, 0], rows[:, 1], rows[:, 2:6], rows[:, 10:14] = k * TS, k, 2.5, 1.0
    return codec.multiarray(LOOP_COLUMNS, rows)


def _diagnostics(codec, sec):
    T = codec.ts.types
    msg = T["diagnostic_msgs/msg/DiagnosticArray"](
        header=T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=sec, nanosec=0), frame_id=""),
        status=[])
    return bytes(codec.ts.serialize_cdr(msg, "diagnostic_msgs/msg/DiagnosticArray"))


def _event(codec, kind, t):
    S = codec.ts.types["std_msgs/msg/String"]
    text = json.dumps({"t": t, "kind": kind, "cb": None, "detail": "test"})
    return bytes(codec.ts.serialize_cdr(S(data=text), "std_msgs/msg/String"))


def test_a_wall_stamped_diagnostics_message_does_not_move_the_recorder_clock(tmp_path):
    codec = RosbagsCodec()
    pre, post = 0.002, 0.003
    s = DaqSession(load_parameters(), load_instruments(), codec,
                   SessionOptions(bag_root=str(tmp_path), pre_trigger=pre, post_trigger=post, arrival_slack=0.001,
                                  record_truth=False))
    ring_sizes = []
    for k0 in range(0, 1000, 100):                  # 10 ms of loop rows, a foreign status after each batch
        s.on_input("/amb/truth/loop", _loop_batch(codec, k0))
        s.on_input("/diagnostics", _diagnostics(codec, WALL_STAMP_S))
        ring_sizes.append(len(s.ring))
    assert s.latest_ns == round(999 * TS * 1e9), "the clock is the newest loop row"
    st = s.status()
    assert st["foreign_stamps"] == 10 and "/diagnostics" in st["last_foreign_stamp"]
    assert st["armed"], "the ring holds the pre-trigger window"
    # bounded: pre + slack = 3 ms of 1 ms batches and their statuses (not every message since the start)
    assert max(ring_sizes) <= 2 * 5, ring_sizes
    t_cut = 0.00905
    s.on_input("/amb/events", _event(codec, "power_cut", t_cut))
    assert s.recorder is not None, s.status()["last_ignored_cut"]
    for k0 in range(1000, 1500, 100):
        s.on_input("/amb/truth/loop", _loop_batch(codec, k0))
        s.on_input("/diagnostics", _diagnostics(codec, WALL_STAMP_S))
    assert s.recorder is None and s.last_bag, "the triggered bag closed by itself"
    ks, diag_times = [], []
    with AnyReader([Path(s.last_bag)]) as r:
        for conn, t_log, raw in r.messages():
            if conn.topic == "/amb/truth/loop":
                m = r.deserialize(raw, conn.msgtype)
                ks.append(np.asarray(m.data).reshape(int(m.layout.dim[0].size), -1)[:, 1])
            elif conn.topic == "/diagnostics":
                diag_times.append(t_log * 1e-9)
    k = np.concatenate(ks)
    first, last = round((t_cut - pre) / TS), round((t_cut + post) / TS)
    assert k[0] <= first and k[-1] >= last and np.array_equal(k, np.arange(k[0], k[-1] + 1))
    # the foreign statuses are in the bag, at the bench's time of their arrival (not 1.8e9 s)
    assert diag_times and max(diag_times) < 0.02


def test_a_power_cut_stamped_far_ahead_of_the_bench_is_not_the_plants():
    codec = RosbagsCodec()
    s = DaqSession(load_parameters(), load_instruments(), codec,
                   SessionOptions(pre_trigger=0.002, arrival_slack=0.001, record_truth=False, auto_trigger=True))
    for k0 in range(0, 500, 100):
        s.on_input("/amb/truth/loop", _loop_batch(codec, k0))
    s.on_input("/amb/events", _event(codec, "power_cut", float(WALL_STAMP_S)))
    assert s.recorder is None and s.ignored_cuts == 1
    assert "ahead of the bench's time" in s.status()["last_ignored_cut"]


def test_the_bench_clock_rule():
    c = BenchClock()
    lead = 1_000_000
    assert c.place("/diagnostics", 5, lead) is None, "nothing to judge against before a clock message"
    assert c.place("/amb/truth/loop", 10_000_000, lead) == 10_000_000
    assert c.place("/amb/truth/joint_states", 10_500_000, lead) == 10_500_000, "within the lead: its own stamp"
    assert c.place("/diagnostics", 3_000_000, lead) == 3_000_000, "a late message keeps its stamp"
    assert c.place("/diagnostics", WALL_STAMP_S * 10 ** 9, lead) == 10_000_000 and c.foreign == 1
    assert c.now_ns == 10_000_000, "only a clock topic moves the clock"
    assert c.place("/clock", 9_000_000, lead) == 9_000_000 and c.now_ns == 10_000_000, "never back"


def test_a_manual_recording_is_complete_to_the_last_sample(tmp_path):
    """/daq/start_recording then /daq/stop_recording (issue 19 item 4): the window ends at the last
    sample the truth and loop rows reached, so the bag is complete - not one sample short because a
    1 kHz joint state of the next batch's first sample came first, nor one batch short because the
    stop fell between the truth and the loop batch of the same samples."""
    from amb_plant.truth import TRUTH_COLUMNS
    codec = RosbagsCodec()
    s = DaqSession(load_parameters(), load_instruments(), codec,
                   SessionOptions(bag_root=str(tmp_path), pre_trigger=0.001, arrival_slack=0.002, auto_trigger=False))
    T = codec.ts.types
    cols = list(TRUTH_COLUMNS)

    def truth(k0):
        rows = np.zeros((100, len(cols)))
        rows[:, 0] = np.arange(k0, k0 + 100) * TS
        return codec.multiarray(cols, rows)

    def joint_state(k):
        ns = round(k * TS * 1e9)
        msg = T["sensor_msgs/msg/JointState"](
            header=T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=ns // 10 ** 9,
                                                                                   nanosec=ns % 10 ** 9), frame_id="rotor"),
            name=["rotor"], position=np.zeros(1), velocity=np.zeros(1), effort=np.zeros(0))
        return bytes(codec.ts.serialize_cdr(msg, "sensor_msgs/msg/JointState"))

    for k0 in range(0, 1000, 100):
        s.on_input("/amb/truth/joint_states", joint_state(k0))    # published before its batch is full
        s.on_input("/amb/truth/signals", truth(k0))
        s.on_input("/amb/truth/loop", _loop_batch(codec, k0))
        if k0 == 300:
            assert s.start_recording()[0]
    s.on_input("/amb/truth/joint_states", joint_state(1000))
    s.on_input("/amb/truth/signals", truth(1000))                   # its loop batch not yet in
    ok, message = s.stop_recording()
    assert ok and "complete window" in message, message
    w = s.last_window
    assert w["complete"] == "true"
    assert float(w["window_end_s"]) == pytest.approx(999 * TS), "the last sample both topics reached"

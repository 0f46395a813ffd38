"""The recorder session without ROS: lockstep samples that never reach the DAQ are counted, not
silently missing; which power cuts trigger a bag; what a bag says it covers; QoS and bag_dir."""
import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from amb_daq.session import DaqSession, SessionOptions
from amb_plant import load_parameters
from amb_daq.params import load_instruments


class _Msg:
    def __init__(self, k, t):
        self.data = [float(k), t, 2.5, 2.5, 2.5, 2.5]


class _Codec:
    def decode(self, data, msgtype):
        raise AssertionError("messages are passed decoded")


def test_gaps_in_the_sample_index_are_counted_while_recording(tmp_path):
    s = DaqSession(load_parameters(), load_instruments(), _Codec(),
                   SessionOptions(bag_root=str(tmp_path), pre_trigger=0.0, auto_trigger=False))
    for k in range(5):                                   # before recording: not counted
        s.on_input("/amb/sensor_voltage", b"x", msg=_Msg(2 * k, 2e-5 * k))
    ok, _ = s.start_recording()
    assert ok
    for k in list(range(10, 20)) + list(range(23, 30)):  # 20, 21, 22 never arrive
        s.on_input("/amb/sensor_voltage", b"x", msg=_Msg(k, 1e-5 * k))
    assert s.status()["missing_samples"] == 3
    ok, msg = s.stop_recording()
    assert ok and "3 lockstep samples never reached the DAQ (/amb/sensor_voltage: 3)" in msg


LOOP_COLUMNS = ("t", "k", "v_x1", "v_y1", "v_x2", "v_y2", "i_x1", "i_y1", "i_x2", "i_y2",
                "zeta_x1", "zeta_y1", "zeta_x2", "zeta_y2")


def _loop_batch(codec, k0, n=100, ts=1e-5):
    k = np.arange(k0, k0 + n, dtype=float)
    rows = np.zeros((n, len(LOOP_COLUMNS)))
    rows[:, 0], rows[:, 1], rows[:, 2:6], rows[:, 10:14] = k * ts, k, 2.5, 1.0
    return codec.multiarray(LOOP_COLUMNS, rows)


def test_gaps_between_loop_batches_are_counted_while_recording(tmp_path):
    from amb_daq.session import RosbagsCodec
    codec = RosbagsCodec()
    s = DaqSession(load_parameters(), load_instruments(), codec,
                   SessionOptions(bag_root=str(tmp_path), pre_trigger=0.0, auto_trigger=False))
    s.on_input("/amb/truth/loop", _loop_batch(codec, 0))
    s.on_input("/amb/truth/loop", _loop_batch(codec, 200))            # before recording: not counted
    assert s.start_recording()[0]
    for k0 in (300, 400, 600, 700):                                   # 500..599 never arrive
        s.on_input("/amb/truth/loop", _loop_batch(codec, k0))
    assert s.status()["missing_samples"] == 100
    ok, msg = s.stop_recording()
    assert ok and "100 lockstep samples never reached the DAQ (/amb/truth/loop: 100)" in msg


def test_a_batch_that_reaches_into_the_window_is_in_the_bag(tmp_path):
    """Window [t_cut - pre, t_cut + post] with t_cut mid-batch: the batches at both ends are kept
    whole, so every sample of the window is in the bag."""
    import json
    from rosbags.highlevel import AnyReader
    from pathlib import Path
    from amb_daq.session import RosbagsCodec
    codec = RosbagsCodec()
    s = DaqSession(load_parameters(), load_instruments(), codec,
                   SessionOptions(bag_root=str(tmp_path), pre_trigger=0.0015, post_trigger=0.0021,
                                  arrival_slack=0.002, record_truth=False, record_plant=False))
    S = codec.ts.types["std_msgs/msg/String"]
    t_cut = 0.00505                                         # sample 505, inside the batch 500..599
    for k0 in range(0, 1500, 100):
        s.on_input("/amb/truth/loop", _loop_batch(codec, k0))
        if k0 == 500:
            ev = json.dumps({"t": t_cut, "kind": "power_cut", "cb": None, "detail": "test"})
            s.on_input("/amb/events", bytes(codec.ts.serialize_cdr(S(data=ev), "std_msgs/msg/String")))
    assert s.recorder is None and s.last_bag, "the recording ended by itself"
    ks = []
    with AnyReader([Path(s.last_bag)]) as r:
        for conn, _t, raw in r.messages():
            m = r.deserialize(raw, conn.msgtype)
            ks.append(np.asarray(m.data).reshape(int(m.layout.dim[0].size), -1)[:, 1])
    k = np.concatenate(ks)
    # window samples 355..715: batches 300..399 (ends after 355) to 700..799 (starts before 715)
    assert k[0] == 300 and k[-1] == 799 and np.array_equal(k, np.arange(300, 800))


# ---- which cuts trigger, what the bag says it covers (issues 13.3, 14.5) -------------------------
TS = 1e-5                                                  # s, the control sample period


class _Feed:
    """A DaqSession fed like daq_node is: loop and truth batches of 100 samples (1 ms), events.
    The truth batches carry the columns of a real drop (ddcb_drop rows), so the instruments run."""

    def __init__(self, tmp_path, drop, **opt):
        from amb_daq.session import RosbagsCodec
        from amb_plant.truth import TRUTH_COLUMNS
        self.codec = RosbagsCodec()
        self.drop = drop
        self.cols = list(TRUTH_COLUMNS)
        self.states = []
        self.logs = []
        self.s = DaqSession(load_parameters(), load_instruments(), self.codec,
                            SessionOptions(bag_root=str(tmp_path), **opt),
                            log=lambda level, text: self.logs.append((level, text)),
                            on_recording_change=self.states.append)
        self.S = self.codec.ts.types["std_msgs/msg/String"]

    def batches(self, k0, k1):
        """Samples k0..k1-1 (time k * TS), truth rows from the drop at those times."""
        t = self.drop.t
        for kb in range(k0, k1, 100):
            k = np.arange(kb, min(kb + 100, k1))
            tt = k * TS
            rows = self.drop.truth[np.clip(np.searchsorted(t, tt - 1e-12), 0, len(t) - 1)].copy()
            rows[:, 0] = tt
            self.s.on_input("/amb/truth/signals", self.codec.multiarray(self.cols, rows))
            self.s.on_input("/amb/truth/loop", _loop_batch(self.codec, kb, n=k.size, ts=TS))

    def event(self, kind, t):
        ev = json.dumps({"t": t, "kind": kind, "cb": None, "detail": "test"})
        self.s.on_input("/amb/events", bytes(self.codec.ts.serialize_cdr(self.S(data=ev), "std_msgs/msg/String")))


def _bag_rows(bag, topic):
    from rosbags.highlevel import AnyReader
    out = []
    with AnyReader([Path(bag)]) as r:
        for conn, _t, raw in r.messages(connections=[c for c in r.connections if c.topic == topic]):
            m = r.deserialize(raw, conn.msgtype)
            out.append(np.asarray(m.data).reshape(int(m.layout.dim[0].size), -1))
    return np.concatenate(out) if out else np.zeros((0, 1))


def _custom(bag):
    return yaml.safe_load((Path(bag) / "metadata.yaml").read_text())["rosbag2_bagfile_information"]["custom_data"]


def test_a_bag_whose_ring_did_not_span_the_pre_trigger_is_not_complete(tmp_path, ddcb_drop):
    """The demo's SDCB bag (issue 13.3): the recorder's data began 0.31 ms after the cut, the
    report said complete. Here the ring holds 5 ms when a 20 ms pre-trigger cut comes: the bag's
    custom_data and the analysis (rows read back with rosbags) both say complete: false, and the
    status was not armed at the cut; the same drop with the ring filled is complete."""
    from amb_daq.bagread import load_run
    from amb_daq.report import loop_record
    pre, post = 0.02, 0.01
    results = {}
    for name, k_start in (("short", 3000), ("full", 0)):
        f = _Feed(tmp_path / name, ddcb_drop, pre_trigger=pre, post_trigger=post, arrival_slack=0.002)
        f.batches(k_start, 3500)                           # data from 30 ms (short) or 0 ms
        armed_at_cut = f.s.status()["armed"]
        f.event("power_cut", 0.03505)
        f.batches(3500, 5000)
        assert f.s.recorder is None and f.s.last_bag, "the recording ended by itself"
        run = load_run(f.s.last_bag, keep_raw=False)
        results[name] = (armed_at_cut, _custom(f.s.last_bag), loop_record(run), run)
    armed, custom, loop, run = results["short"]
    assert not armed
    assert custom["complete"] == "false" and custom["window_start_s"].startswith("0.01505")
    assert float(custom["covered_from_s"]) == pytest.approx(0.030, abs=1e-9)
    assert loop["complete"] is False and loop["contiguous"] is True, "contiguous, but not the window"
    assert run.loop_col("t")[0] > 0.03505 - pre
    armed, custom, loop, run = results["full"]
    assert armed
    assert custom["complete"] == "true" and loop["complete"] is True
    t = run.col("t")
    assert t[0] <= 0.03505 - pre and t[-1] >= 0.03505 + post
    assert loop["window_s"] == pytest.approx([0.03505 - pre, 0.03505 + post])


def test_armed_once_the_ring_spans_the_pre_trigger_and_again_after_a_bag(tmp_path, ddcb_drop):
    """``armed`` goes true when the ring holds pre_trigger of truth and loop rows without a gap,
    false while a bag is open, true again once the ring has refilled; each change is published."""
    f = _Feed(tmp_path, ddcb_drop, pre_trigger=0.01, post_trigger=0.005, arrival_slack=0.002)
    f.batches(0, 900)
    assert not f.s.status()["armed"] and not any(s["armed"] for s in f.states)
    f.batches(900, 1100)
    st = f.s.status()
    assert st["armed"] and st["buffer_to_s"] - st["buffer_from_s"] >= 0.01 - TS
    assert [s["armed"] for s in f.states] == [True]
    f.event("power_cut", 0.0105)
    assert not f.s.status()["armed"] and f.s.status()["recording"]
    f.batches(1100, 1800)                                  # bag closes at 0.0155 + slack
    assert f.s.recorder is None and not f.s.status()["armed"], "the ring refills after a bag"
    f.batches(1800, 3000)
    assert f.s.status()["armed"]


def test_a_cut_replayed_to_a_late_recorder_makes_no_bag_and_no_stale_t_cut(tmp_path, ddcb_drop):
    """Issue 14.5: /amb/events is transient local, so a recorder that starts after a cut is handed
    it again. Before any data (judged at the first row) and while data flow (older than the
    ring): no bag, no t_cut; a manual recording then carries no t_cut."""
    f = _Feed(tmp_path, ddcb_drop, pre_trigger=0.005, post_trigger=0.005, arrival_slack=0.002)
    f.event("start", 0.0)
    f.event("power_cut", 0.0123)                           # replayed before any sample
    f.batches(3000, 3500)                                  # the recorder's data begin at 30 ms
    f.event("power_cut", 0.0123)                           # the same again, while data flow
    f.batches(3500, 4000)
    assert not list(Path(tmp_path).iterdir()), "no bag"
    st = f.s.status()
    assert st["t_cut"] is None and st["ignored_cuts"] == 2
    assert any("ignored" in text and "before the first sample" in text for _, text in f.logs)
    assert f.s.start_recording()[0]
    f.batches(4000, 4200)
    assert f.s.stop_recording()[0]
    assert "t_cut" not in _custom(f.s.last_bag)


def test_restore_clears_t_cut_and_a_cut_older_than_the_ring_is_ignored(tmp_path, ddcb_drop):
    f = _Feed(tmp_path, ddcb_drop, pre_trigger=0.005, post_trigger=0.005, arrival_slack=0.002, auto_trigger=False)
    f.batches(0, 1000)
    f.event("power_cut", 0.0095)                           # live: accepted
    assert f.s.t_cut == pytest.approx(0.0095)
    assert f.s.start_recording()[0]
    f.batches(1000, 1100)
    assert f.s.stop_recording()[0]
    assert float(_custom(f.s.last_bag)["t_cut"]) == pytest.approx(0.0095), "the cut of this session"
    f.event("restore", 0.011)
    assert f.s.t_cut is None
    assert f.s.start_recording()[0]
    f.batches(1100, 1200)
    assert f.s.stop_recording()[0]
    assert "t_cut" not in _custom(f.s.last_bag), "no stale t_cut after the restore"
    f.batches(1200, 3000)
    f.event("power_cut", 0.015)                            # 15 ms old, the ring keeps 7 ms
    assert f.s.t_cut is None and f.s.ignored_cuts == 1


def test_a_plant_restart_is_a_new_session_whose_cut_triggers(tmp_path, ddcb_drop):
    """The loop index going back (sim_node restarted, sim time from 0 again): the new session's
    cut at a small t is not 'older than the ring' of the old session."""
    f = _Feed(tmp_path, ddcb_drop, pre_trigger=0.002, post_trigger=0.002, arrival_slack=0.001)
    f.batches(0, 5000)                                     # old session to 50 ms
    f.event("start", 0.0)
    f.batches(0, 600)                                      # new session: k and t from 0
    f.event("power_cut", 0.0045)
    f.batches(600, 1000)
    assert f.s.last_bag and _custom(f.s.last_bag)["complete"] == "true"
    assert f.s.ignored_cuts == 0


def test_the_bag_records_the_publishers_qos_from_the_graph(tmp_path, ddcb_drop):
    """offered_qos_profiles: the graph's profile per publisher (here two publishers, one with a
    3 s lifespan), history and depth from the contract where the graph reports them unknown (DDS
    discovery does not carry them), the contract's profile for a topic with no publisher seen."""
    from amb_daq.bagmeta import qos_profile
    graph = {"/amb/truth/loop": [dict(qos_profile(), history="unknown", depth=0),
                                 dict(qos_profile(), history="unknown", depth=0,
                                      lifespan={"sec": 3, "nsec": 0})]}
    f = _Feed(tmp_path, ddcb_drop, pre_trigger=0.001, post_trigger=0.001, arrival_slack=0.001)
    f.s.graph_qos = graph.get
    f.batches(0, 300)
    assert f.s.start_recording()[0]
    f.batches(300, 400)
    assert f.s.stop_recording()[0]
    meta = yaml.safe_load((Path(f.s.last_bag) / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    qos = {t["topic_metadata"]["name"]: t["topic_metadata"]["offered_qos_profiles"]
           for t in meta["topics_with_message_count"]}
    loop = qos["/amb/truth/loop"]
    assert len(loop) == 2 and [q["depth"] for q in loop] == [200, 200]
    assert {q["history"] for q in loop} == {"keep_last"} and loop[1]["lifespan"] == {"sec": 3, "nsec": 0}
    assert qos["/amb/truth/signals"] == [qos_profile(depth=200)]          # no publisher seen
    assert qos["/amb/events"] == [qos_profile(durability="transient_local", depth=100)]


def test_a_relative_bag_dir_resolves_against_its_documented_base(tmp_path):
    """Issue 13.8: a relative bag_dir is resolved against $AMB_BAG_BASE, else the bench checkout
    amb_daq runs from (this repository, whose bags/ the default names), else the working dir."""
    from amb_daq import bagdir
    repo = Path(__file__).resolve().parents[2]
    assert bagdir.resolve_bag_dir("bags", env={"AMB_BAG_BASE": str(tmp_path)}) == tmp_path / "bags"
    assert bagdir.resolve_bag_dir("bags", env={}) == repo / "bags"
    assert bagdir.resolve_bag_dir(tmp_path / "x", env={"AMB_BAG_BASE": "/elsewhere"}) == tmp_path / "x"

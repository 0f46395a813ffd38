"""Lockstep samples that never reach the DAQ are counted, not silently missing from the bag."""
import numpy as np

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

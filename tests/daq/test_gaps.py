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

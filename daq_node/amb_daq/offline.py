"""Record an in-process drop (amb_plant.scenario.run_drop) into a bag without ROS.

The same :class:`~amb_daq.session.DaqSession` as daq_node, fed with the run's truth rows in
batches of ``batch`` seconds and its events, serialized with rosbags: the bag has the DAQ topics,
the truth batches and the events (no controller topics: the controller ran embedded).

    from amb_daq.offline import record_drop
    bag = record_drop(result, "bags", catcher="ddcb")
"""
from __future__ import annotations

import json

import numpy as np

from amb_plant.truth import TRUTH_COLUMNS

from .params import load_instruments
from .session import DaqSession, RosbagsCodec, SessionOptions


def record_drop(result, bag_root="bags", catcher=None, instruments=None, batch=1e-3, label="",
                pre_trigger=0.05, post_trigger=None, progress=None) -> str:
    """Write ``result`` (a DropResult) to ``bag_root/<run>``; returns the bag directory."""
    inst = instruments or load_instruments()
    codec = RosbagsCodec()
    t = result.t
    post = (t[-1] - result.t_cut) if post_trigger is None else post_trigger
    opt = SessionOptions(bag_root=str(bag_root), catcher=catcher or result.catcher, run_label=label,
                         pre_trigger=pre_trigger, post_trigger=post + 1.0,   # stop by hand at the end
                         record_controller=False)
    s = DaqSession(result.params, inst, codec, opt)
    S = codec.ts.types["std_msgs/msg/String"]
    events = [{"t": e.t, "kind": e.kind, "cb": e.cb, "detail": e.detail} for e in result.events]
    if not any(e["kind"] == "power_cut" for e in events):   # the relay's cut, as sim_node reports it
        events.append({"t": float(result.t_cut), "kind": "power_cut", "cb": -1, "detail": "run_drop"})
    events.sort(key=lambda e: e["t"])
    ev_i = 0
    cols = list(TRUTH_COLUMNS)
    edges = np.arange(t[0], t[-1] + batch, batch)
    start = 0
    for k, e in enumerate(edges[1:]):
        stop = int(np.searchsorted(t, e, side="right"))
        if stop <= start:
            continue
        rows = result.truth[start:stop]
        while ev_i < len(events) and events[ev_i]["t"] <= t[stop - 1]:
            text = json.dumps(events[ev_i])
            s.on_input("/amb/events", bytes(codec.ts.serialize_cdr(S(data=text), "std_msgs/msg/String")))
            ev_i += 1
        s.on_input("/amb/truth/signals", codec.multiarray(cols, rows))
        start = stop
        if progress and k % 50 == 0:
            progress(t[stop - 1] - t[0], t[-1] - t[0])
    bag = s.last_bag
    s.close()
    if not bag:
        raise RuntimeError("the run never reached its power cut: nothing was recorded")
    return bag

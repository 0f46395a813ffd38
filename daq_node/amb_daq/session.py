"""The DAQ's behaviour without ROS: instruments on truth batches, pre-trigger buffer, recording.

:class:`DaqSession` is what daq_node runs; the node only moves bytes between DDS and it. Every
message - the instruments' outputs it produces and the bench topics it records - passes through
as CDR bytes with its sim time, so the recording happens inside the node with no extra DDS hop.
A ``codec`` serializes and deserializes with a standard library: :class:`RosbagsCodec` (rosbags'
Jazzy typestore, no ROS needed; offline use, tests, bench) or the node's rclpy codec.

Recording: messages are kept in a ring buffer covering the last ``pre_trigger`` s of sim time.
A trigger - the plant's ``power_cut`` event (``auto_trigger``) or :meth:`start_recording` -
opens ``bags/<run>/`` and writes the buffer first, so the bag starts ``pre_trigger`` before the
trigger; an automatic recording stops ``post_trigger`` s after it, a manual one at
:meth:`stop_recording`. A batch (a 2-D Float64MultiArray: truth, loop, raw frames) belongs to the
bag if any of its rows falls inside the window, so the bag holds every sample of the window.
Run names: ``<UTC yyyymmdd-HHMMSS>_<catcher>[_<label>]``.

**Armed.** The status says whether a trigger now would get its whole pre-trigger window:
``armed`` is true while no bag is open and the ring holds truth and loop rows (the recorded
ones) without a gap over at least ``pre_trigger`` s up to the newest row (``buffer_from_s``,
``buffer_to_s``). ``amb-bench demo`` and ``amb-bench fail`` wait for it before they cut.

**Which cuts trigger.** ``/amb/events`` is transient local: a recorder that starts (or restarts)
after a cut is handed the old ``power_cut`` again. A cut triggers a bag only if it is from the
plant's latest session (not received before its latest ``start`` event; a loop index that goes
back also starts a new session) and not older than what the ring can hold: at or after the first
row this recorder received and the ring's horizon (newest time - pre_trigger - arrival_slack).
An event that comes before any data waits for the first row to be judged. A ``restore`` clears
the cut time, so a later manual recording carries no stale ``t_cut``.

**What the bag says it holds.** At its end the bag's ``custom_data`` gets the window asked for
(``window_start_s``, ``window_end_s``: ``[t_trigger - pre_trigger, t_trigger + post_trigger]``,
or up to the stop for a manual recording), the stretch its truth and loop rows cover without a
gap (``covered_from_s``, ``covered_to_s``, per topic in ``coverage``), and ``complete`` = every
sample of the window is there (:mod:`amb_daq.coverage`).

**QoS in the bag.** A topic's channel is added when its first message is written, so the
publisher has been seen on the graph; its ``offered_qos_profiles`` are one entry per publisher
from the graph's endpoint info (``graph_qos``). DDS discovery does not carry history and depth
(the graph reports ``unknown``/0): those come from the bench's contract (:data:`INPUT_TOPICS`,
the QoS sim_node publishes with). A topic that never had a message gets the contract's profile.

The control loop is recorded from ``/amb/truth/loop`` (sim_node's batches of the samples as the
plant saw them: one message per 100 samples). The per-sample handshake topics
``/amb/sensor_voltage`` and ``/amb/control_current`` are only subscribed to with
``record_loop_topics``: at ~3000 lockstep samples/s they cost one executor callback each
(~130-240 us of CPU in rclpy), more than the DAQ gets on a loaded 2-core machine, and the bags
missed 5-43 % of them (history overflow behind the slow reader).
"""
from __future__ import annotations

import collections
import datetime as _dt
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .bag import BagError, BagRecorder, typestore
from .bagdir import check_run_label
from .clock import CLOCK_TOPICS, BenchClock
from .bagmeta import qos_profile
from .coverage import runs_from_spans, window_coverage
from .instruments import (BOARDS, DISPLACEMENT_COLUMNS, SPEED_FRAME, TEMPERATURE_FRAMES, TEMPERATURE_NAMES,
                          DaqFrontEnd)

FLOAT64_MULTIARRAY = "std_msgs/msg/Float64MultiArray"
JOINT_STATE = "sensor_msgs/msg/JointState"
TEMPERATURE = "sensor_msgs/msg/Temperature"

#: What daq_node publishes: topic -> (type, QoS profile dict). All in sim time.
OUTPUT_TOPICS = {
    **{f"/daq/raw/{b}": (FLOAT64_MULTIARRAY, qos_profile(depth=100)) for b in BOARDS},
    "/daq/displacement": (FLOAT64_MULTIARRAY, qos_profile(depth=100)),
    "/daq/speed": (JOINT_STATE, qos_profile(depth=100)),
    **{f"/daq/temperature/{n}": (TEMPERATURE, qos_profile(depth=10)) for n in TEMPERATURE_NAMES},
}

#: Bench topics daq_node records (topic -> (type, group, QoS the publisher offers by the bench's
#: contract, INTERFACES / sim_node.lockstep; daq_node subscribes with the same depth, and a bag
#: records the publishers' own profiles from the graph, with history and depth from here).
TRUTH = "truth"
CONTROLLER = "controller"
LOOP_SAMPLES = "loop_samples"
PLANT = "plant"
INPUT_TOPICS = {
    "/amb/truth/signals": (FLOAT64_MULTIARRAY, TRUTH, qos_profile(depth=200)),
    "/amb/truth/loop": (FLOAT64_MULTIARRAY, CONTROLLER, qos_profile(depth=200)),
    "/amb/truth/joint_states": (JOINT_STATE, TRUTH, qos_profile(depth=200)),
    "/amb/truth/contact_left": ("geometry_msgs/msg/WrenchStamped", TRUTH, qos_profile(depth=200)),
    "/amb/truth/contact_right": ("geometry_msgs/msg/WrenchStamped", TRUTH, qos_profile(depth=200)),
    "/amb/truth/journal_left": ("geometry_msgs/msg/PointStamped", TRUTH, qos_profile(depth=200)),
    "/amb/truth/journal_right": ("geometry_msgs/msg/PointStamped", TRUTH, qos_profile(depth=200)),
    "/amb/sensor_voltage": (FLOAT64_MULTIARRAY, LOOP_SAMPLES, qos_profile(depth=1000)),
    "/amb/control_current": (FLOAT64_MULTIARRAY, LOOP_SAMPLES, qos_profile(depth=1000)),
    "/amb/events": ("std_msgs/msg/String", PLANT, qos_profile(durability="transient_local", depth=100)),
    "/diagnostics": ("diagnostic_msgs/msg/DiagnosticArray", PLANT, qos_profile(depth=10)),
}
TRUTH_TOPIC = "/amb/truth/signals"
LOOP_BATCH_TOPIC = "/amb/truth/loop"
LOOP_TOPICS = ("/amb/sensor_voltage", "/amb/control_current")
EVENTS_TOPIC = "/amb/events"
#: the batch topics whose rows a bag's window is measured on (each one row per control sample)
COVERAGE_TOPICS = (TRUTH_TOPIC, LOOP_BATCH_TOPIC)
#: inputs that carry no sample data (their times do not show what the recorder has seen)
_NOT_DATA = (EVENTS_TOPIC, "/diagnostics")


def merge_offered_qos(graph: list | None, contract: dict) -> list:
    """The offered QoS profiles to record: the graph's, one per publisher, with history and
    depth from ``contract`` where the graph does not know them (DDS discovery does not carry
    them); ``contract`` alone when no publisher was seen."""
    out = []
    for q in graph or ():
        q = dict(q)
        if q.get("history") not in ("keep_last", "keep_all") or (q.get("history") == "keep_last"
                                                                  and not q.get("depth")):
            q["history"], q["depth"] = contract["history"], contract["depth"]
        out.append({**contract, **q})
    return out or [dict(contract)]


def subscribed_inputs(record_loop_topics: bool) -> dict:
    """The bench topics daq_node subscribes to: all but the per-sample loop topics, unless asked."""
    return {t: v for t, v in INPUT_TOPICS.items() if record_loop_topics or v[1] != LOOP_SAMPLES}


def message_time_ns(topic: str, msgtype: str, msg) -> int | None:
    """Sim time (ns) a message carries: header stamp, the t inside a MultiArray (a batch: its last
    row's), an event's t."""
    span = message_span_ns(topic, msgtype, msg)
    return None if span is None else span[1]


def message_span_ns(topic: str, msgtype: str, msg) -> tuple[int, int] | None:
    """(first, last) sim time (ns) of a message: a batch's first and last row (t in column 0),
    else its one time twice."""
    try:
        if hasattr(msg, "header"):
            t = int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)
            return t, t
        if hasattr(msg, "clock"):
            t = int(msg.clock.sec) * 1_000_000_000 + int(msg.clock.nanosec)
            return t, t
        if msgtype == FLOAT64_MULTIARRAY:
            data = msg.data
            dims = msg.layout.dim
            if len(dims) >= 2 and dims[0].label == "samples":      # batch: t in column 0
                n, m = int(dims[0].size), int(dims[1].size)
                if not n:
                    return None
                off = msg.layout.data_offset
                return (int(round(float(data[off]) * 1e9)),
                        int(round(float(data[off + (n - 1) * m]) * 1e9)))
            if len(data) >= 2:                                      # [k, t, ...]
                t = int(round(float(data[1]) * 1e9))
                return t, t
        if msgtype == "std_msgs/msg/String":
            t = int(round(float(json.loads(msg.data)["t"]) * 1e9))
            return t, t
    except (ValueError, KeyError, IndexError, TypeError, AttributeError):
        return None
    return None


class RosbagsCodec:
    """CDR through rosbags' Jazzy typestore (ROS-free)."""

    def __init__(self):
        self.ts = typestore()
        T = self.ts.types
        self._F = T[FLOAT64_MULTIARRAY]
        self._L = T["std_msgs/msg/MultiArrayLayout"]
        self._D = T["std_msgs/msg/MultiArrayDimension"]
        self._J = T[JOINT_STATE]
        self._T = T[TEMPERATURE]
        self._H = T["std_msgs/msg/Header"]
        self._Time = T["builtin_interfaces/msg/Time"]

    def _stamp(self, t):
        ns = int(round(t * 1e9))
        return self._Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)

    def multiarray(self, columns, rows) -> bytes:
        rows = np.ascontiguousarray(rows, dtype=np.float64)
        n, m = rows.shape
        msg = self._F(layout=self._L(dim=[self._D(label="samples", size=n, stride=n * m),
                                          self._D(label=",".join(columns), size=m, stride=m)],
                                     data_offset=0), data=rows.reshape(-1))
        return bytes(self.ts.serialize_cdr(msg, FLOAT64_MULTIARRAY))

    def joint_state(self, t, names, velocities, frame_id="") -> bytes:
        msg = self._J(header=self._H(stamp=self._stamp(t), frame_id=frame_id), name=list(names),
                      position=np.zeros(0), velocity=np.asarray(velocities, dtype=np.float64),
                      effort=np.zeros(0))
        return bytes(self.ts.serialize_cdr(msg, JOINT_STATE))

    def temperature(self, t, frame_id, value, variance) -> bytes:
        msg = self._T(header=self._H(stamp=self._stamp(t), frame_id=frame_id), temperature=float(value),
                      variance=float(variance))
        return bytes(self.ts.serialize_cdr(msg, TEMPERATURE))

    def decode(self, data: bytes, msgtype: str):
        return self.ts.deserialize_cdr(data, msgtype)

    @staticmethod
    def batch(msg):
        dims = msg.layout.dim
        cols = dims[1].label.split(",")
        n = int(dims[0].size)
        return cols, np.asarray(msg.data, dtype=float)[msg.layout.data_offset:][: n * len(cols)].reshape(n, len(cols))


@dataclass
class SessionOptions:
    bag_root: str = "bags"
    catcher: str = "ddcb"
    run_label: str = ""
    auto_trigger: bool = True
    pre_trigger: float = 0.05        # s (sim)
    post_trigger: float = 0.5        # s (sim); 0 = until stop
    record_truth: bool = True
    record_controller: bool = True   # /amb/truth/loop
    record_loop_topics: bool = False  # also the per-sample /amb/sensor_voltage, /amb/control_current
    record_plant: bool = True
    chunk_duration: float = 0.2      # s (sim), <= 1 s
    compression: str = "zstd"
    queue_size: int = 50000
    # Topics reach the DAQ in their own order and with their own delay: under lockstep load the
    # power_cut event arrived up to ~45 ms of sim time after the loop samples of its instant (1.5 s
    # wall at ~3000 samples/s, tests/faults). The pre-trigger ring therefore keeps this much sim
    # time beyond pre_trigger, and a triggered bag stays open this long past its window end
    # (writing only what falls inside the window).
    arrival_slack: float = 0.1       # s (sim)


def _ns(t: float) -> int:
    return int(round(t * 1e9))


def run_name(catcher: str, label: str = "", when: _dt.datetime | None = None) -> str:
    when = when or _dt.datetime.now(_dt.timezone.utc)
    name = f"{when:%Y%m%d-%H%M%S}_{catcher}"
    return f"{name}_{label}" if label else name


class DaqSession:
    """The DAQ (instruments, pre-trigger ring, recorder) fed message by message.

    ``graph_qos(topic)`` (optional) returns the offered QoS profiles (dicts as rosbag2 records
    them) of the topic's publishers as the ROS graph reports them, or None; ``log(level, text)``
    and ``on_recording_change(status)`` report to the caller (daq_node publishes the status).
    """

    def __init__(self, params, instruments, codec, options: SessionOptions | None = None, seed=0,
                 log=None, on_recording_change=None, graph_qos=None):
        self.params = params
        self.inst = instruments
        self.codec = codec
        self.opt = options or SessionOptions()
        self.front = DaqFrontEnd(params, instruments, seed=seed)
        self.log = log or (lambda level, text: None)
        self.on_recording_change = on_recording_change
        self.graph_qos = graph_qos
        self.ring: collections.deque = collections.deque()
        self.clock = BenchClock()     # the bench's time (amb_daq.clock): only /clock and truth rows move it
        self.window_start_ns = 0      # sim time (ns) from which the open bag takes messages
        self._last_k: dict = {}       # last lockstep sample index seen per loop topic
        self.missing_samples: dict = {}   # loop samples that never arrived while recording
        self.recorder: BagRecorder | None = None
        self.stop_at_ns = None
        self.last_bag: str = ""
        self.last_status = None
        self.t_cut = None             # s: the accepted power cut of the plant's session, until a restore
        self.ignored_cuts = 0
        self.last_ignored_cut = ""    # why the latest ignored power_cut was ignored
        # the plant session as this recorder saw it
        self.first_data_ns = None     # first sample row received in this plant session
        self.start_event_ns = None    # t of the latest `start` event
        self._pending_cut = None      # a power_cut received before any data: judged at the first row
        self._session_k = None        # last loop index seen: one lower means a new plant session
        # what the ring covers without a gap, per coverage topic
        self._ring_spans = {t: collections.deque() for t in COVERAGE_TOPICS}   # (t_first, t_last) ns
        self._contiguous_since = {}   # topic -> t_first (ns) of the batch after the last gap
        self._ring_last = {}          # topic -> t_last (ns) of the newest ring batch
        self._dt = {}                 # topic -> row spacing (ns)
        self.armed = False
        # the open bag: batch spans written (for the coverage) and channels added
        self._bag_spans: dict = {}
        self._registered: set = set()
        self.last_window: dict = {}   # window_record() of the last bag
        self.received: dict = {}      # input topic -> messages received

    @property
    def latest_ns(self) -> int | None:
        """The bench's time (ns, sim): the newest truth/loop row received (:class:`BenchClock`)."""
        return self.clock.now_ns

    @latest_ns.setter
    def latest_ns(self, value):
        self.clock.now_ns = value

    # ------------------------------------------------------------------------- topics
    def recorded_inputs(self) -> dict:
        groups = {TRUTH: self.opt.record_truth, CONTROLLER: self.opt.record_controller,
                  LOOP_SAMPLES: self.opt.record_controller and self.opt.record_loop_topics,
                  PLANT: self.opt.record_plant}
        return {k: v for k, v in INPUT_TOPICS.items() if groups[v[1]]}

    def coverage_topics(self) -> tuple:
        """The recorded batch topics a window is measured on."""
        rec = self.recorded_inputs()
        return tuple(t for t in COVERAGE_TOPICS if t in rec)

    def qos_for(self, topic) -> list:
        """Offered QoS profiles to record for ``topic`` (graph's, contract's history/depth)."""
        if topic in OUTPUT_TOPICS:
            return [OUTPUT_TOPICS[topic][1]]
        contract = INPUT_TOPICS[topic][2]
        graph = self.graph_qos(topic) if self.graph_qos is not None else None
        return merge_offered_qos(graph, contract)

    def _msgtype(self, topic) -> str:
        return (OUTPUT_TOPICS.get(topic) or INPUT_TOPICS[topic])[0]

    # ------------------------------------------------------------------------- inputs
    def on_input(self, topic: str, data: bytes, msg=None, now_ns: int | None = None):
        """A bench message arrived (CDR bytes; ``msg`` its deserialized form if the caller has it).
        Returns the DAQ outputs [(topic, stamp_ns, bytes)] to publish."""
        entry = INPUT_TOPICS.get(topic)
        msgtype = entry[0] if entry else None
        self.received[topic] = self.received.get(topic, 0) + 1
        if msg is None and msgtype is not None:
            msg = self.codec.decode(data, msgtype)
        span = message_span_ns(topic, msgtype, msg) if msg is not None else None
        if span is None:
            t_ns = now_ns if now_ns is not None else (self.latest_ns or 0)
            span = (t_ns, t_ns)
        t_first_ns, t_ns = span
        if topic == LOOP_BATCH_TOPIC and msg is not None:
            self._check_session(msg)
        if topic not in _NOT_DATA and entry is not None:
            self._data_seen(t_first_ns, t_ns)
        # only the bench's own time moves the clock; a stamp far ahead of it is foreign (amb_daq.clock)
        foreign_before = self.clock.foreign
        placed = self.clock.place(topic, t_ns, int(self.opt.arrival_slack * 1e9))
        if self.clock.foreign != foreign_before:
            n = self.clock.foreign
            if n <= 3 or n % 1000 == 0:
                self.log("warn", f"foreign stamp #{n} filed at the bench's time: {self.clock.last_foreign} "
                                 f"(only /clock and the truth rows move the recorder's clock)")
        if placed is not None and placed != t_ns:
            t_first_ns = t_ns = placed
        outputs = []
        if topic == TRUTH_TOPIC:
            cols, rows = self.codec.batch(msg)
            outputs = self._instruments(rows)
        if topic in LOOP_TOPICS and msg is not None:
            self._count_gaps(topic, msg)
        if topic == LOOP_BATCH_TOPIC and msg is not None:
            self._count_batch_gaps(topic, msg)
        if topic in self.recorded_inputs() and placed is not None:
            # (before the bench's first truth row a message has no bench time to be filed under)
            dt = _row_spacing_ns(msg, t_first_ns, t_ns) if topic in COVERAGE_TOPICS else None
            self._record(topic, t_ns, data, t_first_ns, dt)
        for ot, ons, ob, ofirst in outputs:
            self._record(ot, ons, ob, ofirst)
        if topic == EVENTS_TOPIC:
            self._event(msg.data, span[1])
        self._advance(topic in CLOCK_TOPICS)
        return [(ot, ons, ob) for ot, ons, ob, _ in outputs]

    def _check_session(self, msg):
        """A loop index lower than the last one: the plant restarted (a new session, sim time
        from 0 again): what the recorder knew of the old one no longer applies."""
        k = _batch_k(msg)
        if k is None:
            return
        first, last = k
        if self._session_k is not None and first < self._session_k:
            self.log("info", f"the plant restarted (loop sample {first} after {self._session_k}): new session")
            if self.recorder is not None:
                self.stop_recording(reason="the plant restarted")
            self._new_session()
        self._session_k = last

    def _new_session(self):
        self.clock.now_ns = None
        self.first_data_ns = None
        self.t_cut = None
        self._pending_cut = None
        self._last_k = {}
        self._clear_ring()

    def _clear_ring(self):
        self.ring.clear()
        for dq in self._ring_spans.values():
            dq.clear()
        self._contiguous_since = {}
        self._ring_last = {}
        self._set_armed()

    def _data_seen(self, t_first_ns, t_ns):
        if self.first_data_ns is None:
            self.first_data_ns = t_first_ns
            if self._pending_cut is not None:
                cut, self._pending_cut = self._pending_cut, None
                if self.latest_ns is None or t_ns > self.latest_ns:
                    self.latest_ns = t_ns
                self._power_cut(cut)

    def _count_gaps(self, topic, msg):
        """Lockstep samples carry their index k: a jump in k while recording is samples that never
        reached the DAQ (DDS history overflow under load); they are counted, never silently lost."""
        try:
            k = int(msg.data[0])
        except (IndexError, TypeError, ValueError):
            return
        self._gap(topic, k, k)

    def _count_batch_gaps(self, topic, msg):
        """The same for /amb/truth/loop: k (column 1) continues from one batch to the next."""
        k = _batch_k(msg)
        if k is not None:
            self._gap(topic, k[0], k[1])

    def _gap(self, topic, first, last_of_message):
        last = self._last_k.get(topic)
        if self.recorder is not None and last is not None and first > last + 1:
            self.missing_samples[topic] = self.missing_samples.get(topic, 0) + (first - last - 1)
        self._last_k[topic] = last_of_message

    def _instruments(self, rows):
        out = self.front.process(rows)
        res = []
        c = self.codec
        for b, fr in out.frames.items():
            if fr.shape[0]:
                res.append((f"/daq/raw/{b}", _ns(fr[-1, 0]), c.multiarray(("t",) + self.front.channel_map[b], fr),
                            _ns(fr[0, 0])))
        d = out.displacement
        if d is not None and d.shape[0]:
            res.append(("/daq/displacement", _ns(d[-1, 0]), c.multiarray(DISPLACEMENT_COLUMNS, d), _ns(d[0, 0])))
        for i, tu in enumerate(out.speed_times if out.speed_times is not None else ()):
            res.append(("/daq/speed", _ns(tu), c.joint_state(tu, self.front.speed_names, out.speeds[i],
                                                                 frame_id=SPEED_FRAME), _ns(tu)))
        res_ir = self.inst.ir_thermometer.resolution
        var = (res_ir ** 2) / 12.0
        for i, tu in enumerate(out.temperature_times if out.temperature_times is not None else ()):
            for j, n in enumerate(TEMPERATURE_NAMES):
                res.append((f"/daq/temperature/{n}", _ns(tu), c.temperature(tu, TEMPERATURE_FRAMES[n], out.temperatures[i, j], var),
                            _ns(tu)))
        return res

    # ------------------------------------------------------------------------- events
    def _event(self, text, t_ns):
        try:
            ev = json.loads(text)
            kind = ev.get("kind")
            t = int(round(float(ev.get("t", t_ns * 1e-9)) * 1e9))
        except (ValueError, TypeError, AttributeError):
            return
        if kind == "start":
            # a cut received before the plant's latest start belongs to an earlier session
            self.start_event_ns = t
            self.t_cut = None
            self._pending_cut = None
        elif kind == "restore":
            self.t_cut = None
            self._pending_cut = None
        elif kind == "power_cut":
            if self.first_data_ns is None:
                self._pending_cut = t          # judged when the first row arrives
            else:
                self._power_cut(t)

    def stale_cut_reason(self, t_cut_ns) -> str:
        """Why a power_cut at ``t_cut_ns`` must not trigger a bag ('' if it may)."""
        if self.start_event_ns is not None and t_cut_ns < self.start_event_ns:
            return (f"it is from before the plant's latest start (t={self.start_event_ns * 1e-9:.6f} s)")
        if self.first_data_ns is not None and t_cut_ns < self.first_data_ns:
            return (f"it is from before the first sample this recorder received (t="
                    f"{self.first_data_ns * 1e-9:.6f} s): an old event handed to a late joiner")
        if self.clock.is_foreign(t_cut_ns, int(self.opt.arrival_slack * 1e9)):
            return (f"it is ahead of the bench's time (newest sample t={self.latest_ns * 1e-9:.6f} s) by more "
                    f"than arrival_slack_s: not the plant's")
        if self.latest_ns is not None:
            horizon = self.latest_ns - int(self.opt.pre_trigger * 1e9) - int(self.opt.arrival_slack * 1e9)
            if t_cut_ns < horizon:
                return (f"it is older than the pre-trigger ring, which keeps t >= {horizon * 1e-9:.6f} s "
                        f"(newest sample t={self.latest_ns * 1e-9:.6f} s)")
        return ""

    def _power_cut(self, t_ns):
        reason = self.stale_cut_reason(t_ns)
        if reason:
            self.ignored_cuts += 1
            self.last_ignored_cut = f"power_cut at t={t_ns * 1e-9:.6f} s ignored: {reason}"
            self.log("warn", self.last_ignored_cut)
            return
        self.t_cut = t_ns * 1e-9
        if self.opt.auto_trigger and self.recorder is None:
            self.start_recording(trigger="power_cut", t_trigger_ns=t_ns)

    # ------------------------------------------------------------------------- ring and bag
    def _record(self, topic, t_ns, data, t_first_ns=None, dt_ns=None):
        """Record (or keep in the pre-trigger ring) a message whose rows span [t_first_ns, t_ns]."""
        first = t_ns if t_first_ns is None else t_first_ns
        if self.recorder is not None:
            # topics arrive in their own order: a message stamped before the trigger window that
            # arrives after the trigger (e.g. a delayed probe sample) belongs to no bag; a batch
            # that reaches into the window does
            if t_ns >= self.window_start_ns and (self.stop_at_ns is None or first <= self.stop_at_ns):
                self._write(topic, t_ns, data, first, dt_ns)
        elif self.opt.pre_trigger > 0:
            self.ring.append((topic, t_ns, data, first, dt_ns))
            if topic in self._ring_spans:
                self._ring_span(topic, first, t_ns, dt_ns)

    def _write(self, topic, t_ns, data, t_first_ns, dt_ns):
        rec = self.recorder
        if topic not in self._registered:
            # added at its first message: its publisher is on the graph by now
            rec.add_topic(topic, self._msgtype(topic), self.qos_for(topic))
            self._registered.add(topic)
        if rec.write(topic, t_ns, data) and topic in COVERAGE_TOPICS:
            self._bag_spans.setdefault(topic, []).append((t_first_ns * 1e-9, t_ns * 1e-9,
                                                          dt_ns * 1e-9 if dt_ns else None))

    def _ring_span(self, topic, first, last, dt_ns):
        if dt_ns:
            self._dt[topic] = dt_ns
        step = self._dt.get(topic)
        prev = self._ring_last.get(topic)
        if prev is None or (step and first - prev > 1.5 * step) or first < prev - (step or 0):
            self._contiguous_since[topic] = first
        self._ring_last[topic] = last
        self._ring_spans[topic].append((first, last))
        self._set_armed()

    def buffer_span_ns(self):
        """(from, to) ns: the stretch the ring holds without a gap on every coverage topic, or None."""
        lo, hi = None, None
        for topic in self.coverage_topics():
            dq = self._ring_spans[topic]
            if not dq:
                return None
            a = max(dq[0][0], self._contiguous_since.get(topic, dq[0][0]))
            b = dq[-1][1]
            lo = a if lo is None else max(lo, a)
            hi = b if hi is None else min(hi, b)
        if lo is None or hi < lo:
            return None
        return lo, hi

    def _set_armed(self):
        if self.recorder is not None:
            armed = False
        elif self.opt.pre_trigger <= 0 or not self.coverage_topics():
            armed = True
        else:
            span = self.buffer_span_ns()
            step = max((self._dt.get(t, 0) for t in self.coverage_topics()), default=0)
            armed = span is not None and span[1] - span[0] >= int(self.opt.pre_trigger * 1e9) - step
        if armed != self.armed:
            self.armed = armed
            if self.on_recording_change:
                self.on_recording_change(self.status())

    def _advance(self, clock_moved: bool):
        """After a message: with the bench's clock moved, drop what left the pre-trigger ring and end a
        triggered bag whose window is complete; always, take note of a failed writer."""
        if clock_moved and self.latest_ns is not None:
            self._pop_ring()
        self._check_writer()

    def _pop_ring(self):
        slack = int(self.opt.arrival_slack * 1e9)
        horizon = self.latest_ns - int(self.opt.pre_trigger * 1e9) - slack
        ring = self.ring
        popped = False
        while ring and ring[0][1] < horizon:
            ring.popleft()
            popped = True
        if popped:
            for dq in self._ring_spans.values():
                while dq and dq[0][1] < horizon:
                    dq.popleft()
            self._set_armed()
        if (self.recorder is not None and self.stop_at_ns is not None
                and self.latest_ns > self.stop_at_ns + slack):
            self.stop_recording(reason="post-trigger window complete")

    def _check_writer(self):
        if self.recorder is not None and self.recorder.status.state == "failed":
            # the writer thread stopped on a write error and salvaged the bag: report, keep serving
            rec, self.recorder = self.recorder, None
            self.stop_at_ns = None
            self.last_status = rec.status
            self.log("error", rec.status.error + "; " + rec.status.salvaged)
            self._set_armed()
            if self.on_recording_change:
                self.on_recording_change(self.status())

    # ------------------------------------------------------------------------- recording
    def start_recording(self, trigger="service", t_trigger_ns=None, label=None):
        """Open a new bag with the pre-trigger buffer. Returns (ok, message)."""
        if self.recorder is not None:
            return False, f"already recording to {self.recorder.bag_dir}"
        bad_label = check_run_label(self.opt.run_label if label is None else label)
        if bad_label:
            self.log("error", f"cannot start recording: {bad_label}")
            return False, f"cannot start recording: {bad_label}"
        t_trig = t_trigger_ns if t_trigger_ns is not None else (self.latest_ns or 0)
        root = Path(self.opt.bag_root)
        base = run_name(self.opt.catcher, self.opt.run_label if label is None else label)
        name, k = base, 1
        while (root / name).exists():
            k += 1
            name = f"{base}_{k}"
        p = self.params
        custom = {
            "run": name, "catcher": self.opt.catcher, "trigger": trigger,
            "trigger_time": f"{t_trig * 1e-9:.9f}", "pre_trigger_s": f"{self.opt.pre_trigger:g}",
            "post_trigger_s": f"{self.opt.post_trigger:g}",
            "wall_time_utc": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
            "journal_radius_m": repr(p.rotor.journal_radius), "bore_radius_m": repr(p.contact.bore_radius),
            "sensor_offset_m": repr(p.rotor.sensor_offset), "cb_offset_m": repr(p.rotor.cb_offset),
            "channel_map": json.dumps(self.front.channel_map), "instruments": json.dumps(self.inst.yaml_values()),
            "parameters_source": str(p.source),
        }
        if self.t_cut is not None:
            custom["t_cut"] = f"{self.t_cut:.9f}"
        try:
            rec = BagRecorder(root / name, queue_size=self.opt.queue_size, chunk_duration=self.opt.chunk_duration,
                              compression=self.opt.compression, custom_data=custom,
                              reorder_window=self.opt.arrival_slack)
        except BagError as exc:
            self.log("error", f"cannot start recording: {exc}")
            return False, f"cannot start recording: {exc}"
        self.recorder = rec
        self._registered = set()
        self._bag_spans = {}
        for topic, (msgtype, qos) in OUTPUT_TOPICS.items():
            rec.add_topic(topic, msgtype, [qos])
            self._registered.add(topic)
        start = t_trig - int(self.opt.pre_trigger * 1e9)
        self.window_start_ns = start
        self.stop_at_ns = (t_trig + int(self.opt.post_trigger * 1e9)
                           if trigger == "power_cut" and self.opt.post_trigger > 0 else None)
        for topic, t_ns, data, first, dt_ns in self.ring:
            if t_ns >= start:
                self._write(topic, t_ns, data, first, dt_ns)
        self.missing_samples = {}
        self._last_k = {}
        self.last_status = None
        self.last_bag = str(rec.bag_dir)
        self._clear_ring()
        msg = (f"recording to {rec.bag_dir} (trigger {trigger} at t={t_trig * 1e-9:.4f} s, "
               f"pre-trigger {self.opt.pre_trigger:g} s)")
        self.log("info", msg)
        if self.on_recording_change:
            self.on_recording_change(self.status())
        return True, msg

    def window_record(self) -> dict:
        """custom_data keys of the open bag that only its end knows: the window asked for, the
        stretch its truth and loop rows cover without a gap, whether that is the whole window."""
        start_ns = self.window_start_ns
        end_ns = self.stop_at_ns if self.stop_at_ns is not None else self._manual_end_ns(start_ns)
        ws, we = start_ns * 1e-9, end_ns * 1e-9
        out = {"window_start_s": f"{ws:.9f}", "window_end_s": f"{we:.9f}"}
        per_topic, lo, hi, complete = {}, None, None, True
        for topic in self.coverage_topics():
            cov = window_coverage(runs_from_spans(self._bag_spans.get(topic, ())), ws, we)
            per_topic[topic] = [cov["covered_from_s"], cov["covered_to_s"]]
            complete = complete and cov["complete"]
            if cov["covered_from_s"] is None:
                lo = hi = None
                complete = False
                break
            lo = cov["covered_from_s"] if lo is None else max(lo, cov["covered_from_s"])
            hi = cov["covered_to_s"] if hi is None else min(hi, cov["covered_to_s"])
        complete = complete and not sum(self.missing_samples.values())
        out["covered_from_s"] = "" if lo is None else f"{lo:.9f}"
        out["covered_to_s"] = "" if hi is None else f"{hi:.9f}"
        out["coverage"] = json.dumps(per_topic)
        out["complete"] = "true" if complete else "false"
        if self.t_cut is not None:
            out["t_cut"] = f"{self.t_cut:.9f}"
        return out

    def _manual_end_ns(self, start_ns) -> int:
        """End of a manual recording's window: the bench's time at the stop (its newest truth/loop
        row), or the newest row every coverage topic has reached when one lags by at most
        arrival_slack (the truth and loop batches of the same samples arrive one after the other,
        so a stop between them would call the bag one batch short)."""
        end_ns = self.latest_ns or start_ns
        lasts = [max(b for _a, b, _dt in self._bag_spans.get(t, ())) if self._bag_spans.get(t) else None
                 for t in self.coverage_topics()]
        if lasts and None not in lasts:
            lagging = _ns(min(lasts))
            if 0 <= end_ns - lagging <= int(self.opt.arrival_slack * 1e9):
                end_ns = lagging
        return end_ns

    def stop_recording(self, reason="service"):
        if self.recorder is None:
            return False, "not recording" + (f" (last bag {self.last_bag})" if self.last_bag else "")
        rec = self.recorder
        # every subscribed topic is listed, as rosbag2 does, also those that had no message
        for topic in self.recorded_inputs():
            if topic not in self._registered:
                rec.add_topic(topic, self._msgtype(topic), self.qos_for(topic))
                self._registered.add(topic)
        window = self.window_record()
        self.last_window = window
        self.recorder = None
        self.stop_at_ns = None
        st = rec.close(custom_data=window)
        self.last_status = st
        if st.state == "closed":
            cov = ("complete window" if window["complete"] == "true" else
                   f"INCOMPLETE window: rows cover {window['covered_from_s'] or '-'} .. "
                   f"{window['covered_to_s'] or '-'} s of {window['window_start_s']} .. {window['window_end_s']} s")
            msg = f"stopped ({reason}): {rec.bag_dir} holds {st.written} messages, {st.lost} lost, {cov}"
            missing = sum(self.missing_samples.values())
            if missing:
                msg += (f"; {missing} lockstep samples never reached the DAQ ("
                        + ", ".join(f"{t}: {n}" for t, n in sorted(self.missing_samples.items())) + ")")
            self.log("warn" if missing or window["complete"] != "true" else "info", msg)
        else:
            msg = f"recording failed: {st.error}; {st.salvaged}"
            self.log("error", msg)
        self._set_armed()
        if self.on_recording_change:
            self.on_recording_change(self.status())
        return st.state == "closed", msg

    def status(self) -> dict:
        r = self.recorder
        st = r.status if r is not None else self.last_status
        span = self.buffer_span_ns()
        written_to = r.written_to_ns if r is not None else None
        return {"state": st.state if st else "idle", "recording": r is not None and r.status.state == "recording",
                "bag": self.last_bag, "written": st.written if st else 0, "lost": st.lost if st else 0,
                "missing_samples": sum(self.missing_samples.values()),
                "error": st.error if st else "", "salvaged": st.salvaged if st else "",
                "armed": bool(self.armed), "pre_trigger_s": float(self.opt.pre_trigger),
                "buffer_from_s": None if span is None else span[0] * 1e-9,
                "buffer_to_s": None if span is None else span[1] * 1e-9,
                "written_to_s": None if written_to is None else written_to * 1e-9,
                "complete": (None if r is not None or not self.last_window
                             else self.last_window.get("complete") == "true"),
                "t_cut": self.t_cut, "ignored_cuts": self.ignored_cuts, "last_ignored_cut": self.last_ignored_cut,
                "foreign_stamps": self.clock.foreign, "last_foreign_stamp": self.clock.last_foreign,
                "received": dict(self.received)}

    def close(self):
        """Finish an open recording (SIGINT/SIGTERM path)."""
        if self.recorder is not None:
            return self.stop_recording(reason="shutdown")
        return True, "not recording"


def _batch_k(msg):
    """(first, last) sample index k of a loop batch (column ``k``), or None."""
    try:
        dims = msg.layout.dim
        n, m = int(dims[0].size), int(dims[1].size)
        j = msg.layout.data_offset + dims[1].label.split(",").index("k")
        return int(msg.data[j]), int(msg.data[j + (n - 1) * m])
    except (IndexError, TypeError, ValueError, AttributeError):
        return None


def _row_spacing_ns(msg, t_first_ns, t_last_ns):
    """Row spacing (ns) of a batch, None for a one-row batch."""
    try:
        n = int(msg.layout.dim[0].size)
    except (IndexError, AttributeError, TypeError):
        return None
    return (t_last_ns - t_first_ns) / (n - 1) if n > 1 else None

"""The live view: the bench's topics on a Foxglove WebSocket server (foxglove-sdk), ROS-free.

``daq_node.foxglove_bridge`` (the rclpy adapter) hands every message it takes off DDS to
:meth:`LiveView.on_message` as CDR bytes; the view forwards them unchanged in encoding to the
Foxglove app: channels with message encoding ``cdr`` and the ROS 2 schema (``ros2msg``, the full
concatenated definition rosbags' Jazzy typestore generates, the same text the bags carry), so a
layout made for a bag works on the live server and back (``docs/foxglove/bench_layout.json``).

What reaches a browser, per topic (:func:`live_topics`; a topic nobody subscribed to in the app
costs one check per message):

* **state** topics (1 kHz of sim time: joint states, contact wrenches, journal positions, DAQ
  speeds and temperatures): at most ``max_rate_hz`` messages per wall second each on average
  (a token bucket, bursts of 3: the adapter takes queued messages in batches); the others are
  dropped, not averaged. Lockstep runs at ~3000 samples per wall second, so 1 kHz of sim
  time is ~30 messages per wall second and passes whole at the default 50 Hz; the embedded
  placement (~10x faster) is thinned to 50 Hz.
* **batch** topics (a row per control sample, 100 kHz: ``/amb/truth/signals``,
  ``/amb/truth/loop``, ``/daq/raw/mod*``, ``/daq/displacement``): the same wall-rate cap, and of
  the rows of a passed batch every ``batch_row_stride``-th is kept (default 10: 10 kHz of sim
  time, 50 points per revolution of a 200 Hz whirl). The batch stays a batch: same topic, type
  and column label, ``dim[0].size`` = the rows kept; the stride is counted across the batches that
  pass, so their kept samples are evenly spaced.
* **event** topics (``/amb/events``, ``/diagnostics``): every message; the last
  :data:`EVENT_HISTORY` events are sent again when a client subscribes, and before them the
  session's ``start`` and every cut and restore since (:data:`MILESTONE_KINDS`), so a browser that
  connects late lists the start and every cut however many events came since (the layout's
  event table drops repeats).
* **latched** (``/daq/recording``, the recorder's state, and ``/amb/plant_state``, the plant's
  power state: both published on change, transient local): every message, and the latest again
  to each new subscriber.

Not carried: the per-sample loop topics ``/amb/sensor_voltage`` and ``/amb/control_current``
(one DDS callback per 100 kHz sample would slow the lockstep loop; ``/amb/truth/loop`` holds
the same samples). ``/clock`` becomes the server's time (``time`` capability, at most 20
updates per wall second) and every message is logged at its sim time (header stamp, a batch's
last row, an event's ``t``), as in the bags.

Services: ``/amb/fail``, ``/amb/restore``, ``/daq/start_recording``, ``/daq/stop_recording``
(std_srvs/srv/Trigger, CDR), each forwarded by the adapter to the ROS service of that name; a
failed or unanswered call reaches the app as a service-call failure with the reason.

Parameters (``parameters`` capability): the nodes' ROS parameters, named
``<node's full name>.<parameter>`` (``/amb/controller_node.kp``, as ros-foxglove-bridge names
them). The adapter reads and sets them through each node's rcl_interfaces services, so a value is
checked as ``ros2 param set`` checks it; a refused value keeps the old one, comes back to the app
with it and the node's reason as an error status, and the node keeps running. A change made
elsewhere (``ros2 param set``, ``/parameter_events``) reaches the clients that subscribed to it.

Network: the server binds to loopback unless asked for another address on purpose
(:func:`check_bind_address`), like the bench's DDS traffic.
"""
from __future__ import annotations

import collections
import ipaddress
import json
import struct
import threading
import time
from dataclasses import dataclass
from typing import Callable, Protocol

import foxglove
from foxglove import MessageSchema, Schema, Service, ServiceSchema
from foxglove.websocket import Capability, Parameter, ParameterType, StatusLevel

from .bag import message_definition, qos_profile
from .clock import BenchClock
from .session import INPUT_TOPICS, LOOP_SAMPLES, OUTPUT_TOPICS, RosbagsCodec

STATE, BATCH, EVENT, LATCHED = "state", "batch", "event", "latched"
FLOAT64_MULTIARRAY = "std_msgs/msg/Float64MultiArray"
RECORDING_TOPIC = "/daq/recording"
#: sim_node's latched power state (amb_ros.lockstep.PLANT_STATE_TOPIC / PLANT_STATE_QOS: reliable,
#: transient local, depth 1; std_msgs/String JSON with the change's ``t``, ``kind`` and ``power``)
PLANT_STATE_TOPIC = "/amb/plant_state"
LATCHED_TOPICS = (RECORDING_TOPIC, PLANT_STATE_TOPIC)
EVENTS_TOPIC = "/amb/events"
DIAGNOSTICS_TOPIC = "/diagnostics"
#: events kept for late subscribers (the depth of the events topic's transient-local history)
EVENT_HISTORY = 100
#: event kinds a late subscriber gets however many events came since: the session's ``start``
#: and every power cut (and restore) of that session, however old
MILESTONE_KINDS = ("start", "power_cut", "restore")
#: wall seconds between two time updates to the app
TIME_PERIOD_S = 0.05
#: how far (ns, sim) a message's stamp may run ahead of the bench's time and still be logged at it:
#: daq_node's default arrival_slack_s (0.1 s); a stamp further ahead is foreign (amb_daq.clock)
FOREIGN_LEAD_NS = 100_000_000
DEFAULT_PORT = 8765
LOOPBACK_NAMES = ("localhost",)

#: std_srvs/srv/Trigger, as its .srv file defines it (request empty)
TRIGGER_TYPE = "std_srvs/srv/Trigger"
TRIGGER_REQUEST_SCHEMA = ""
TRIGGER_RESPONSE_SCHEMA = "bool success\nstring message"
SERVICES = ("/amb/fail", "/amb/restore", "/daq/start_recording", "/daq/stop_recording")

_STAMP = struct.Struct("<iI")      # builtin_interfaces/Time after the 4-byte CDR header (LE)


class LiveViewError(ValueError):
    """A setting of the live view is refused: the message is the one line to print."""


def is_loopback(address: str) -> bool:
    """Whether ``address`` (an IP address or ``localhost``) is this machine's loopback."""
    if address.strip().lower() in LOOPBACK_NAMES:
        return True
    try:
        return ipaddress.ip_address(address.strip()).is_loopback
    except ValueError:
        return False


def check_bind_address(address: str, open_to_network: bool) -> str:
    """The address to bind to; a non-loopback one only with ``open_to_network`` (on purpose).

    Raises LiveViewError naming the parameter, the value and what is accepted.
    """
    if not address or not address.strip():
        raise LiveViewError("parameter address = '' is refused: accepted an IP address, e.g. 127.0.0.1")
    if is_loopback(address) or open_to_network:
        return address.strip()
    raise LiveViewError(
        f"parameter address = {address!r} is refused: not a loopback address, and the live view is "
        f"closed to other machines by default; serve it on another address on purpose with "
        f"open_to_network: true (amb-bench up --foxglove-address {address})")


def check_port(port: int) -> int:
    if not 0 <= int(port) <= 65535:
        raise LiveViewError(f"parameter port = {port} is out of range: accepted [0, 65535] (0 = any free port)")
    return int(port)


@dataclass(frozen=True)
class LiveTopic:
    """One bridged topic: ROS type, how it is thinned, the QoS to subscribe with."""
    topic: str
    msgtype: str
    kind: str
    qos: dict


def live_topics() -> dict[str, LiveTopic]:
    """Every topic the live view carries (the bench's and the DAQ's, as the bags hold them).

    Subscriptions to the thinned topics are best effort (a viewer never holds the plant's
    reliable writers back); events and the recorder state keep the publisher's reliable,
    transient-local history so a late start still gets them.
    """
    table = {}
    sources = [(t, ty, q) for t, (ty, group, q) in INPUT_TOPICS.items() if group != LOOP_SAMPLES]
    sources += [(t, ty, q) for t, (ty, q) in OUTPUT_TOPICS.items()]
    sources += [(t, "std_msgs/msg/String", qos_profile(durability="transient_local", depth=1))
                for t in LATCHED_TOPICS]
    for topic, msgtype, q in sources:
        if topic in (EVENTS_TOPIC, DIAGNOSTICS_TOPIC):
            kind = EVENT
        elif topic in LATCHED_TOPICS:
            kind = LATCHED
        elif msgtype == FLOAT64_MULTIARRAY:
            kind = BATCH
        else:
            kind = STATE
        if kind in (STATE, BATCH):
            q = qos_profile(reliability="best_effort", depth=10)
        table[topic] = LiveTopic(topic, msgtype, kind, q)
    return table


def header_stamp_ns(raw: bytes) -> int:
    """Sim time (ns) of a message that starts with a std_msgs/Header (or is a Clock), from its CDR."""
    sec, nsec = _STAMP.unpack_from(raw, 4)
    return sec * 1_000_000_000 + nsec


class RateCap:
    """Passes at most ``rate_hz`` calls per wall second on average, bursts of ``burst`` (drops the rest).

    A token bucket: the adapter takes the queued messages every few tens of ms, so two of a
    topic may come at once although their rate is below the cap.
    """

    def __init__(self, rate_hz: float, burst: int = 3):
        self.rate = float(rate_hz)
        self.burst = float(burst)
        self.tokens = self.burst
        self.last = None

    def admit(self, now: float) -> bool:
        if self.last is not None:
            self.tokens = min(self.burst, self.tokens + (now - self.last) * self.rate)
        self.last = now
        if self.tokens < 1.0:
            return False
        self.tokens -= 1.0
        return True


class BatchThinner:
    """Keeps every ``stride``-th row of consecutive batches (the count runs across batches)."""

    def __init__(self, codec: RosbagsCodec, stride: int):
        self.codec = codec
        self.stride = int(stride)
        self.phase = 0          # rows still to skip before the next kept one

    def thin(self, raw: bytes) -> tuple[bytes | None, int | None]:
        """(CDR of the thinned batch or None if no row is kept, sim time (ns) of its last row).

        A Float64MultiArray that is not a labelled batch passes unchanged, timed by its
        ``[k, t, ...]`` layout when it has one.
        """
        msg = self.codec.decode(raw, FLOAT64_MULTIARRAY)
        dims = msg.layout.dim
        if len(dims) < 2 or dims[0].label != "samples":
            data = msg.data
            return raw, (int(round(float(data[1]) * 1e9)) if len(data) >= 2 else None)
        columns, rows = self.codec.batch(msg)
        n = len(rows)
        kept = rows[self.phase::self.stride] if self.stride > 1 else rows
        self.phase = (self.phase - n) % self.stride if self.stride > 1 else 0
        if not len(kept):
            return None, None
        return self.codec.multiarray(columns, kept), int(round(float(kept[-1, 0]) * 1e9))


def parameter_name(node: str, name: str) -> str:
    """The app's name of parameter ``name`` of the node whose full name is ``node``."""
    return f"{node}.{name}"


def split_parameter_name(full: str) -> tuple[str, str]:
    """(node's full name, parameter name) of an app's parameter name; ROS node names hold no dot.

    Raises ValueError naming what is accepted.
    """
    node, dot, name = full.partition(".")
    if not (node.startswith("/") and dot and name):
        raise ValueError(f"parameter {full!r} is not a node parameter: accepted '/<node>.<parameter>', "
                         f"e.g. '/amb/controller_node.kp'")
    return node, name


def to_foxglove_parameter(name: str, value) -> Parameter:
    """A parameter for the app from its Python value (floats keep their type: 50.0 is not 50)."""
    if isinstance(value, (bytes, bytearray)):
        return Parameter(name, value=bytes(value))          # a byte array (base64 on the wire)
    if isinstance(value, float):
        return Parameter(name, value=value, type=ParameterType.Float64)
    if isinstance(value, (list, tuple)):
        value = list(value)
        if value and all(isinstance(v, float) for v in value):
            return Parameter(name, value=value, type=ParameterType.Float64Array)
    return Parameter(name, value=value)


class _Listener:
    """Foxglove server callbacks: which channels just got a subscriber (for the replays), and the
    app's parameter requests (handed to the view)."""

    def __init__(self, view=None):
        self.view = view
        self.lock = threading.Lock()
        self.new_subscriptions: set[int] = set()

    def on_subscribe(self, client, channel):
        with self.lock:
            self.new_subscriptions.add(channel.id)

    def on_unsubscribe(self, client, channel):
        pass

    def on_get_parameters(self, client, param_names, request_id=None):
        return self.view.get_parameters(list(param_names))

    def on_set_parameters(self, client, parameters, request_id=None):
        return self.view.set_parameters(parameters)

    def on_parameters_subscribe(self, param_names):
        pass                                   # the server keeps who subscribed to what

    def on_parameters_unsubscribe(self, param_names):
        pass

    def take(self) -> set[int]:
        with self.lock:
            out, self.new_subscriptions = self.new_subscriptions, set()
        return out


def trigger_service_schema() -> ServiceSchema:
    return ServiceSchema(
        TRIGGER_TYPE,
        request=MessageSchema(encoding="cdr", schema=Schema(
            name=f"{TRIGGER_TYPE}_Request", encoding="ros2msg", data=TRIGGER_REQUEST_SCHEMA.encode())),
        response=MessageSchema(encoding="cdr", schema=Schema(
            name=f"{TRIGGER_TYPE}_Response", encoding="ros2msg", data=TRIGGER_RESPONSE_SCHEMA.encode())))


class ParameterAccess(Protocol):
    """The nodes' parameters as the adapter reaches them (names as :func:`parameter_name` makes them,
    values as Python values: bool, int, float, str, bytes or a list of one of them)."""

    def get(self, names: list[str]) -> list[tuple[str, object]]:
        """(name, value) of each of ``names`` that exists; of every parameter of every node if empty."""

    def set(self, changes: list[tuple[str, object]]) -> tuple[list[tuple[str, object]], list[str]]:
        """Set each (name, value) as ``ros2 param set`` does -> ((name, value now) of each, one line
        per refused change with the node's reason)."""


class LiveView:
    """The Foxglove server, one channel per bridged topic, the thinning, the service forwarding.

    ``call_service(name) -> bytes`` (from the adapter) calls the ROS service ``name`` and returns
    the CDR of its std_srvs/Trigger response, or raises with the reason (sent to the app).
    ``parameters`` (a :class:`ParameterAccess`, from the adapter) serves the nodes' parameters:
    with it the server has the ``parameters`` capability. ``clock`` gives wall seconds (monotonic).
    """

    def __init__(self, call_service: Callable[[str], bytes], address="127.0.0.1", port=DEFAULT_PORT,
                 open_to_network=False, max_rate_hz=50.0, batch_row_stride=10, name="AMB rotor-drop bench",
                 clock=time.monotonic, parameters: ParameterAccess | None = None):
        self.address = check_bind_address(address, open_to_network)
        port = check_port(port)
        if not max_rate_hz > 0:
            raise LiveViewError(f"parameter max_rate_hz = {max_rate_hz} is out of range: accepted (0, 1000] Hz")
        self.topics = live_topics()
        self.clock = clock
        self.codec = RosbagsCodec()
        self.context = foxglove.Context()
        self.listener = _Listener(self)
        self.parameters = parameters
        self.channels = {}
        for t in self.topics.values():
            text, _hash = message_definition(t.msgtype)
            self.channels[t.topic] = foxglove.Channel(
                t.topic, schema=Schema(name=t.msgtype, encoding="ros2msg", data=text.encode()),
                message_encoding="cdr", context=self.context)
        self._topic_of = {ch.id(): topic for topic, ch in self.channels.items()}
        self.set_rates(max_rate_hz, batch_row_stride)
        self.history = {EVENTS_TOPIC: collections.deque(maxlen=EVENT_HISTORY),
                        **{t: collections.deque(maxlen=1) for t in LATCHED_TOPICS}}
        # the app's time: moved by /clock and the truth rows only, as the recorder's (amb_daq.clock)
        self.bench_time = BenchClock(now_ns=0)
        self.milestones: list[tuple[bytes, int]] = []     # this session's start, cuts and restores
        self._time_cap = RateCap(1.0 / TIME_PERIOD_S, burst=1)
        self.forwarded = collections.Counter()
        self.dropped = collections.Counter()
        services = [Service(n, schema=trigger_service_schema(), handler=self._service_handler(call_service))
                    for n in SERVICES]
        capabilities = [Capability.Services, Capability.Time]
        if parameters is not None:
            capabilities.append(Capability.Parameters)
        try:
            self.server = foxglove.start_server(
                name=name, host=self.address, port=port, capabilities=capabilities,
                supported_encodings=["cdr"], services=services, context=self.context,
                server_listener=self.listener)
        except (RuntimeError, OSError) as exc:
            raise LiveViewError(f"parameter port = {port} is refused: cannot listen on {self.address}:{port} "
                                f"({exc})") from None

    # ---- settings ------------------------------------------------------------------------------
    def set_rates(self, max_rate_hz: float, batch_row_stride: int):
        """Wall-rate cap of the thinned topics and the row stride of the batches (run time too)."""
        self.max_rate_hz = float(max_rate_hz)
        self.batch_row_stride = int(batch_row_stride)
        self.caps = {t: RateCap(self.max_rate_hz) for t, lt in self.topics.items() if lt.kind in (STATE, BATCH)}
        self.thinners = {t: BatchThinner(self.codec, self.batch_row_stride)
                         for t, lt in self.topics.items() if lt.kind == BATCH}

    @property
    def sim_time_ns(self) -> int:
        """The bench's time (ns, sim) as the view knows it."""
        return self.bench_time.now_ns

    @property
    def foreign_stamps(self) -> int:
        """Messages whose stamp ran ahead of the bench's time (logged at the bench's time instead)."""
        return self.bench_time.foreign

    @property
    def port(self) -> int:
        return self.server.port

    @property
    def url(self) -> str:
        host = f"[{self.address}]" if ":" in self.address else self.address
        return f"ws://{host}:{self.port}"

    # ---- data ----------------------------------------------------------------------------------
    def on_message(self, topic: str, raw: bytes):
        """One message of a bridged topic, as CDR bytes."""
        lt = self.topics[topic]
        kind = lt.kind
        if kind in (EVENT, LATCHED):
            t_ns = self._place(topic, self._event_time(topic, raw))
            if topic in self.history:
                self.history[topic].append((raw, t_ns))
            if topic == EVENTS_TOPIC:
                self._keep_milestone(raw, t_ns)
            self._log(topic, raw, t_ns)
            return
        channel = self.channels[topic]
        if not channel.has_sinks():
            return
        if not self.caps[topic].admit(self.clock()):
            self.dropped[topic] += 1
            return
        if kind == BATCH:
            raw, t_ns = self.thinners[topic].thin(raw)
            if raw is None:
                return
        else:
            t_ns = header_stamp_ns(raw)
        self._log(topic, raw, self._place(topic, t_ns))

    def on_clock(self, raw: bytes):
        """A /clock message: the app's current time, at most every TIME_PERIOD_S wall seconds."""
        self.bench_time.place("/clock", header_stamp_ns(raw), 0)
        if self._time_cap.admit(self.clock()):
            self.server.broadcast_time(self.sim_time_ns)

    def _keep_milestone(self, raw, t_ns):
        """Keep a start, cut or restore event for late subscribers; a start begins a new session."""
        try:
            kind = json.loads(self.codec.decode(raw, "std_msgs/msg/String").data).get("kind")
        except (ValueError, AttributeError):
            return
        if kind == "start":
            self.milestones = []
        if kind in MILESTONE_KINDS:
            self.milestones.append((raw, t_ns))

    def replay(self, topic) -> list[tuple[bytes, int]]:
        """What a new subscriber of ``topic`` gets: for the events, the session's start, cuts and
        restores older than the kept history, then the last EVENT_HISTORY events; else the kept
        history (a latched topic's latest message)."""
        kept = list(self.history.get(topic, ()))
        if topic != EVENTS_TOPIC:
            return kept
        recent = {raw for raw, _ in kept}
        return [m for m in self.milestones if m[0] not in recent] + kept

    def tick(self):
        """Send the kept events and latched states to channels that got a subscriber (adapter timer)."""
        for channel_id in self.listener.take():
            topic = self._topic_of.get(channel_id)
            for raw, t_ns in self.replay(topic):
                self._log(topic, raw, t_ns, count=False)

    def recorder_state(self) -> dict | None:
        """The recorder's last state (``/daq/recording`` JSON), None before the first one."""
        kept = list(self.history[RECORDING_TOPIC])
        if not kept:
            return None
        try:
            return json.loads(self.codec.decode(kept[-1][0], "std_msgs/msg/String").data)
        except ValueError:
            return None

    def _event_time(self, topic, raw) -> int:
        if topic in (EVENTS_TOPIC, PLANT_STATE_TOPIC):
            try:
                return int(round(float(json.loads(self.codec.decode(raw, "std_msgs/msg/String").data)["t"]) * 1e9))
            except (ValueError, KeyError, TypeError):
                return self.sim_time_ns
        if topic == DIAGNOSTICS_TOPIC:
            return header_stamp_ns(raw) or self.sim_time_ns
        return self.sim_time_ns

    def _place(self, topic, t_ns):
        """The sim time to log a message at: its own, unless it is foreign (amb_daq.clock)."""
        if t_ns is None:
            return self.sim_time_ns
        return self.bench_time.place(topic, t_ns, FOREIGN_LEAD_NS)

    def _log(self, topic, raw, t_ns, count=True):
        if t_ns is None:
            t_ns = self.sim_time_ns
        self.channels[topic].log(raw, log_time=max(int(t_ns), 0))
        if count:
            self.forwarded[topic] += 1

    # ---- parameters ----------------------------------------------------------------------------
    def get_parameters(self, names: list[str]) -> list[Parameter]:
        """The app's getParameters (all of them if ``names`` is empty); runs on a foxglove-sdk thread."""
        try:
            values = self.parameters.get(names)
        except Exception as exc:  # noqa: BLE001 - whatever failed, the app gets the reason
            self.server.publish_status(f"parameters not read: {exc}", StatusLevel.Error)
            return []
        return [to_foxglove_parameter(n, v) for n, v in values]

    def set_parameters(self, parameters: list[Parameter]) -> list[Parameter]:
        """The app's setParameters: each refused change comes back as an error status with the
        node's reason, and every named parameter with its value now (the old one if refused)."""
        changes = [(p.name, p.get_value()) for p in parameters]
        try:
            values, refusals = self.parameters.set(changes)
        except Exception as exc:  # noqa: BLE001 - whatever failed, the app gets the reason
            values, refusals = [], [f"parameters not set: {exc}"]
        for reason in refusals:
            self.server.publish_status(reason, StatusLevel.Error)
        return [to_foxglove_parameter(n, v) for n, v in values]

    def publish_parameters(self, values: list[tuple[str, object]]):
        """Parameter values changed elsewhere, to the clients that subscribed to them."""
        if values:
            self.server.publish_parameter_values([to_foxglove_parameter(n, v) for n, v in values])

    # ---- services ------------------------------------------------------------------------------
    @staticmethod
    def _service_handler(call_service):
        def handle(request) -> bytes:
            # runs on a foxglove-sdk worker thread; may block until the ROS service answers
            return call_service(request.service_name)
        return handle

    def close(self):
        self.server.stop()

"""foxglove_bridge: the bench live in the Foxglove app (thin adapter around amb_daq.live_view).

    amb-bench up --foxglove [PORT]                     # starts it with the bench (default 8765)
    ros2 launch sim_node bench.launch.py foxglove:=true foxglove_port:=8765

Subscribes (raw CDR, best effort for the 1 kHz and batch topics) to the bench's and the DAQ's
topics and hands the bytes to :class:`amb_daq.live_view.LiveView`, which serves them on a
Foxglove WebSocket server (foxglove-sdk) with their ROS 2 schemas, thinned to a browser's rate
(see that module for how). The subscriptions are not served by the executor: every
``poll_period_s`` (20 ms) the node takes whatever queued on all of them at once, so the process
wakes ~50 times per wall second whatever the message rate (one executor callback per message
woke it ~300 times and took the CPU from the lockstep loop at every wake-up); the executor only
runs while a forwarded service call waits for its answer, and each poll answers the requests
queued on the node's own services (its parameters). The app's service calls on ``/amb/fail``,
``/amb/restore``, ``/daq/start_recording`` and ``/daq/stop_recording`` are forwarded to the ROS services of the
same names and answered with their std_srvs/Trigger response. Like ``amb-bench fail``, a Fail
press waits until daq_node (if it is on the graph) holds its pre-trigger window, so the bag of
the drop is whole.

The app's Parameters panel reads and sets the parameters of every node on the graph (hidden ones
aside), named ``<node>.<parameter>``: the bridge forwards each request to the node's
rcl_interfaces ListParameters / GetParameters / SetParameters services (as ``ros2 param`` does), so
a value is checked by the node itself; a refused one keeps the old value and its reason reaches
the app as an error status. Changes announced on ``/parameter_events`` go to the app's
subscribers. A node that does not answer within ``PARAMETER_WAIT_S`` is left out of a read (a
warning in the log) or named in the status of a set.

Parameters (read-only unless said): ``port`` (8765; 0 = any free port), ``address``
(127.0.0.1), ``open_to_network`` (false: an address that is not loopback is refused, exit code
2), ``max_rate_hz`` (50, per topic, settable at run time), ``batch_row_stride`` (10, settable at
run time), ``service_timeout_s`` (120 s wall, settable at run time). A bad value at start-up
ends the node with exit code 2 and one line naming the parameter, the value and the accepted
range; so does a port that cannot be bound. SIGINT/SIGTERM stop the server and exit 0.
"""
from __future__ import annotations

import sys
import threading
import time

from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterEvent, ParameterType,
                                ParameterValue, SetParametersResult)
from rcl_interfaces.srv import GetParameters, ListParameters, SetParameters
from rclpy.node import Node
from rclpy.parameter import Parameter as RclpyParameter
from rclpy.parameter import parameter_value_to_python
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy, qos_profile_parameter_events
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock as ClockMsg
from std_srvs.srv import Trigger

from amb_daq.live_view import (DEFAULT_PORT, RECORDING_TOPIC, SERVICES, LiveView, LiveViewError, is_loopback,
                                live_topics, parameter_name, split_parameter_name)
from daq_node.node import MSG_CLASSES
from daq_node.process import ParameterSetupError, run
from amb_ros.lockstep import NotExecuted
from amb_ros.rosparams import integers_as_doubles

# name -> (default, type, description with unit, range or None, read_only)
BRIDGE_PARAMETERS = {
    "port": (DEFAULT_PORT, "int", "TCP port of the Foxglove WebSocket server (0 = any free port)", (0, 65535), True),
    "address": ("127.0.0.1", "string", "address the server binds to; not loopback only with open_to_network",
                None, True),
    "open_to_network": (False, "bool", "allow a non-loopback address (the live view opened to other machines "
                        "on purpose)", None, True),
    "max_rate_hz": (50.0, "double", "most messages per wall second per thinned topic (Hz)", (0.1, 1000.0), False),
    "batch_row_stride": (10, "int", "keep every n-th row of the 100 kHz batches (rows)", (1, 100000), False),
    "service_timeout_s": (120.0, "double", "longest wait for a forwarded service's answer (s, wall clock)",
                          (0.1, 3600.0), False),
    "poll_period_s": (0.02, "double", "wall seconds between two takes of the queued messages (s)", (0.001, 1.0),
                      True),
}
FAIL_SERVICE = "/amb/fail"
#: wall seconds after start-up the bridge looks for a recorder (daq_node) before a cut
RECORDER_DISCOVERY_S = 6.0
#: wall seconds a forwarded call waits for its ROS service to be discovered
SERVICE_WAIT_S = 5.0
#: most messages taken from one subscription per poll (its queue depth is 10, events 100)
TAKE_LIMIT = 200
#: wall seconds a parameter request waits for a node's answer (after SERVICE_WAIT_S at most for its
#: service to be discovered): the app's request waits on a foxglove-sdk thread meanwhile
PARAMETER_WAIT_S = 5.0
#: the rcl_interfaces services of a node's parameters, by use
PARAMETER_SERVICES = {"list": ("list_parameters", ListParameters), "get": ("get_parameters", GetParameters),
                      "set": ("set_parameters", SetParameters)}
_ARRAY_TYPES = (ParameterType.PARAMETER_BYTE_ARRAY, ParameterType.PARAMETER_BOOL_ARRAY,
                ParameterType.PARAMETER_INTEGER_ARRAY, ParameterType.PARAMETER_DOUBLE_ARRAY,
                ParameterType.PARAMETER_STRING_ARRAY)


def _qos(q: dict) -> QoSProfile:
    return QoSProfile(
        depth=int(q.get("depth", 10)) or 10, history=HistoryPolicy.KEEP_LAST,
        reliability=(ReliabilityPolicy.BEST_EFFORT if q.get("reliability") == "best_effort"
                     else ReliabilityPolicy.RELIABLE),
        durability=(DurabilityPolicy.TRANSIENT_LOCAL if q.get("durability") == "transient_local"
                    else DurabilityPolicy.VOLATILE))


def _ignore(_msg) -> None:
    pass


def python_value(value: ParameterValue):
    """The Python value of an rcl_interfaces ParameterValue (a byte array as bytes; None if not set)."""
    v = parameter_value_to_python(value)
    if value.type == ParameterType.PARAMETER_BYTE_ARRAY:
        return b"".join(v)
    return list(v) if value.type in _ARRAY_TYPES else v


def ros_value(value, current: ParameterValue | None = None) -> ParameterValue:
    """The ParameterValue of a value from the app, typed as ``ros2 param set`` types it (2 is an
    integer, 2.0 a double; a list of numbers with a double in it is a double array); an empty list
    takes the type of the parameter's current value. Raises TypeError for a value ROS has no type for.
    """
    if isinstance(value, (bytes, bytearray)):
        value = [bytes([b]) for b in value]
    elif isinstance(value, (list, tuple)):
        value = list(value)
        if not value and current is not None and current.type in _ARRAY_TYPES:
            return ParameterValue(type=current.type)
        numbers = all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)
        if numbers and any(isinstance(v, float) for v in value):
            value = [float(v) for v in value]
    return RclpyParameter("value", value=value).get_parameter_value()


class NodeParameters:
    """The nodes' parameters for the live view (amb_daq.live_view.ParameterAccess), through each
    node's rcl_interfaces services; ``call(client, request, what)`` waits for the answer."""

    def __init__(self, node: Node, call):
        self.node = node
        self.call = call
        self.lock = threading.Lock()
        self.clients = {}

    def nodes(self) -> list[str]:
        """Full names of the nodes on the graph that serve their parameters (hidden nodes aside)."""
        out = set()
        for name, namespace in self.node.get_node_names_and_namespaces():
            if name.startswith("_"):
                continue                                  # hidden: the ros2 CLI's own nodes
            full = namespace.rstrip("/") + "/" + name
            try:
                services = {srv for srv, _types in self.node.get_service_names_and_types_by_node(name, namespace)}
            except Exception:  # noqa: BLE001 - the node left the graph meanwhile
                continue
            if f"{full}/get_parameters" in services:
                out.add(full)
        return sorted(out)

    def _client(self, node: str, use: str):
        with self.lock:
            if (node, use) not in self.clients:
                service, srv_type = PARAMETER_SERVICES[use]
                self.clients[(node, use)] = self.node.create_client(srv_type, f"{node}/{service}")
            return self.clients[(node, use)]

    def _request(self, node, use, request):
        return self.call(self._client(node, use), request, f"{node}/{PARAMETER_SERVICES[use][0]}")

    def _current(self, node: str, names: list[str]) -> dict[str, ParameterValue]:
        response = self._request(node, "get", GetParameters.Request(names=names))
        return {n: v for n, v in zip(names, response.values) if v.type != ParameterType.PARAMETER_NOT_SET}

    def _values(self, node: str, names: list[str]) -> list[tuple[str, object]]:
        return [(parameter_name(node, n), python_value(v)) for n, v in self._current(node, names).items()]

    def get(self, names: list[str]) -> list[tuple[str, object]]:
        out = []
        if not names:
            for node in self.nodes():
                try:
                    listed = self._request(node, "list", ListParameters.Request(
                        depth=ListParameters.Request.DEPTH_RECURSIVE)).result.names
                    out += self._values(node, sorted(listed))
                except RuntimeError as exc:
                    self.node.get_logger().warning(f"parameters of {node} not read: {exc}")
            return out
        by_node: dict[str, list[str]] = {}
        for full in names:
            try:
                node, name = split_parameter_name(full)
            except ValueError:
                continue                                  # not a node parameter: it has no value
            by_node.setdefault(node, []).append(name)
        for node, node_names in by_node.items():
            out += self._values(node, node_names)
        return out

    def set(self, changes: list[tuple[str, object]]) -> tuple[list[tuple[str, object]], list[str]]:
        values, refusals = [], []
        by_node: dict[str, list[tuple[str, object]]] = {}
        for full, value in changes:
            try:
                node, name = split_parameter_name(full)
            except ValueError as exc:
                refusals.append(str(exc))
                continue
            by_node.setdefault(node, []).append((name, value))
        on_graph = self.nodes() if by_node else []
        for node, items in by_node.items():
            if node not in on_graph:
                refusals.append(f"{', '.join(parameter_name(node, n) for n, _ in items)}: no node {node} serves "
                                f"its parameters on the graph; nothing set")
                continue
            try:
                current = self._current(node, [n for n, _ in items])
                request = SetParameters.Request()
                for name, value in items:
                    try:
                        request.parameters.append(ParameterMsg(name=name, value=ros_value(value, current.get(name))))
                    except TypeError:
                        refusals.append(f"{parameter_name(node, name)} = {value!r} is refused: ROS has no parameter "
                                        f"type for it (accepted a bool, integer, double, string, byte array or a "
                                        f"list of one of them); the old value is kept")
                if request.parameters:
                    response = self._request(node, "set", request)
                    for p, result in zip(request.parameters, response.results):
                        if not result.successful:
                            refusals.append(f"{parameter_name(node, p.name)} = {python_value(p.value)!r} is refused "
                                            f"by {node}: {result.reason}")
                values += self._values(node, [n for n, _ in items])
            except RuntimeError as exc:
                refusals.append(f"{', '.join(parameter_name(node, n) for n, _ in items)}: not set ({exc})")
        return values, refusals

    @staticmethod
    def changed(event: ParameterEvent) -> list[tuple[str, object]]:
        """(name, value) of the parameters a /parameter_events message declares or changes."""
        return [(parameter_name(event.node, p.name), python_value(p.value))
                for p in list(event.new_parameters) + list(event.changed_parameters)]


class FoxgloveBridge(Node):
    def __init__(self):
        super().__init__("foxglove_bridge")
        self._declare_all()
        p = {n: self.get_parameter(n).value for n in BRIDGE_PARAMETERS}
        self.service_timeout_s = p["service_timeout_s"]
        self.clients_by_name = {name: self.create_client(Trigger, name) for name in SERVICES}
        self.calls_lock = threading.Lock()
        self.started = time.monotonic()
        self.calls_in_flight = 0            # forwarded service calls waiting for their answer
        self.node_parameters = NodeParameters(self, self._call)
        try:
            self.view = LiveView(self._call_service, address=p["address"], port=p["port"],
                                 open_to_network=p["open_to_network"], max_rate_hz=p["max_rate_hz"],
                                 batch_row_stride=p["batch_row_stride"], parameters=self.node_parameters)
        except LiveViewError as exc:
            raise ParameterSetupError(str(exc)) from None
        polled = NotExecuted()
        self.polled = [(topic, self.create_subscription(MSG_CLASSES[lt.msgtype], topic, _ignore, _qos(lt.qos),
                                                        raw=True, callback_group=polled))
                       for topic, lt in live_topics().items()]
        self.clock_sub = self.create_subscription(ClockMsg, "/clock", _ignore, QoSProfile(
            depth=1, reliability=ReliabilityPolicy.BEST_EFFORT), raw=True, callback_group=polled)
        self.parameter_events = self.create_subscription(ParameterEvent, "/parameter_events", _ignore,
                                                         qos_profile_parameter_events, callback_group=polled)
        self.poll_period_s = p["poll_period_s"]
        integers_as_doubles(self)          # `ros2 param set ... 3` for a double means 3.0
        self.add_on_set_parameters_callback(self._on_set)
        where = "OPEN to other machines" if not is_loopback(self.view.address) else "loopback only"
        self.get_logger().info(f"Foxglove live view on {self.view.url} ({where}): {len(self.view.channels)} topics, "
                               f"services {', '.join(SERVICES)}; thinned topics at most {p['max_rate_hz']:g} Hz, "
                               f"batches every {p['batch_row_stride']}th row")

    def _declare_all(self):
        kinds = {"string": ParameterType.PARAMETER_STRING, "bool": ParameterType.PARAMETER_BOOL,
                 "double": ParameterType.PARAMETER_DOUBLE, "int": ParameterType.PARAMETER_INTEGER}
        for name, (default, kind, desc, rng, ro) in BRIDGE_PARAMETERS.items():
            d = ParameterDescriptor(name=name, description=desc, read_only=ro, type=kinds[kind])
            if rng and kind == "double":
                d.floating_point_range = [FloatingPointRange(from_value=float(rng[0]), to_value=float(rng[1]))]
            if rng and kind == "int":
                d.integer_range = [IntegerRange(from_value=int(rng[0]), to_value=int(rng[1]), step=1)]
            try:
                self.declare_parameter(name, default, d)
            except Exception as exc:  # noqa: BLE001 - rclpy raises several types; all end start-up
                ov = self._parameter_overrides.get(name)
                given = ov.value if ov is not None else "?"
                what = (f"accepted [{rng[0]:g}, {rng[1]:g}]" if rng else f"accepted a {type(default).__name__}")
                raise ParameterSetupError(f"parameter {name} = {given!r} is refused: {what} "
                                          f"({exc.__class__.__name__})") from None

    def _on_set(self, params):
        values = {n: self.get_parameter(n).value for n in ("max_rate_hz", "batch_row_stride", "service_timeout_s")}
        values.update({p.name: p.value for p in params if p.name in values})
        self.view.set_rates(values["max_rate_hz"], values["batch_row_stride"])
        self.service_timeout_s = values["service_timeout_s"]
        return SetParametersResult(successful=True)

    def poll(self):
        """Forward every message queued on the bridged topics since the last poll."""
        on_message = self.view.on_message
        for topic, sub in self.polled:
            handle, msg_type = sub.handle, sub.msg_type
            for _ in range(TAKE_LIMIT):
                taken = handle.take_message(msg_type, True)
                if taken is None:
                    break
                try:
                    on_message(topic, taken[0])
                except Exception as exc:  # noqa: BLE001 - a malformed message must not stop the view
                    self.get_logger().warning(f"{topic}: message not forwarded ({exc.__class__.__name__}: {exc})",
                                              throttle_duration_sec=5.0)
        latest = None
        while (taken := self.clock_sub.handle.take_message(self.clock_sub.msg_type, True)) is not None:
            latest = taken[0]
        if latest is not None:
            self.view.on_clock(latest)
        changed = []
        for _ in range(TAKE_LIMIT):
            taken = self.parameter_events.handle.take_message(self.parameter_events.msg_type, False)
            if taken is None:
                break
            changed += NodeParameters.changed(taken[0])
        self.view.publish_parameters(changed)
        self.view.tick()
        for service in self.services:
            self._answer(service)

    @staticmethod
    def _answer(service):
        """Answer the requests queued on one of the node's own services (its parameters: ``ros2
        param set`` on the bridge), as the executor would; the executor spins only while a forwarded
        call waits."""
        for _ in range(TAKE_LIMIT):
            with service.handle:
                request, header = service.handle.service_take_request(service.srv_type.Request)
            if header is None:
                return
            service.send_response(service.callback(request, service.srv_type.Response()), header)

    def _wait_for_recorder(self):
        """Before a cut: with a recorder on the graph, wait until it is armed (or recording)."""
        deadline = self.started + RECORDER_DISCOVERY_S
        while self.count_publishers(RECORDING_TOPIC) == 0 or self.view.recorder_state() is None:
            if time.monotonic() > deadline:
                return                                   # no recorder: cut without waiting
            time.sleep(0.05)
        deadline = time.monotonic() + self.service_timeout_s
        while not ((st := self.view.recorder_state() or {}).get("armed") or st.get("recording")):
            if time.monotonic() > deadline:
                raise RuntimeError(f"daq_node did not hold its pre-trigger window within {self.service_timeout_s:g} s")
            time.sleep(0.05)

    def _call(self, client, request, name: str, timeout_s: float = PARAMETER_WAIT_S):
        """The response of a ROS service call (from a foxglove-sdk worker thread; the main loop
        spins the executor while a call waits). Raises RuntimeError naming the service."""
        if not client.wait_for_service(timeout_sec=SERVICE_WAIT_S):
            raise RuntimeError(f"service {name} not available (waited {SERVICE_WAIT_S:g} s)")
        done = threading.Event()
        with self.calls_lock:
            self.calls_in_flight += 1
        try:
            future = client.call_async(request)
            future.add_done_callback(lambda _f: done.set())
            if not done.wait(timeout_s):
                future.cancel()
                raise RuntimeError(f"service {name} did not answer within {timeout_s:g} s")
        finally:
            with self.calls_lock:
                self.calls_in_flight -= 1
        return future.result()

    def _call_service(self, name: str) -> bytes:
        """Call the ROS Trigger service ``name`` (from a foxglove-sdk worker thread) -> CDR response."""
        if name == FAIL_SERVICE:
            self._wait_for_recorder()
        response = self._call(self.clients_by_name[name], Trigger.Request(), name, self.service_timeout_s)
        self.get_logger().info(f"{name} called from Foxglove: success={response.success}, {response.message}")
        return serialize_message(response)


def _serve(node, executor, stop):
    next_poll = time.monotonic()
    while not stop.set:
        wait = max(next_poll - time.monotonic(), 0.0)
        if node.calls_in_flight:
            executor.spin_once(timeout_sec=wait)    # the answers of forwarded service calls
        else:
            time.sleep(wait)                         # the topics are polled, not spun
        if time.monotonic() >= next_poll:
            node.poll()
            next_poll = max(next_poll + node.poll_period_s, time.monotonic())


def _close(node) -> str:
    node.view.close()
    return (f"forwarded {sum(node.view.forwarded.values())} messages, "
            f"{sum(node.view.dropped.values())} thinned out")


def main(args=None) -> int:
    return run("foxglove_bridge", FoxgloveBridge, _serve, _close, args)


if __name__ == "__main__":
    sys.exit(main())

"""daq_node: the rig's DAQ on the ROS graph (thin adapter around amb_daq.session.DaqSession).

Subscribes (raw CDR, so recorded bytes are exactly what was published) to the plant's truth
batches and events, the control loop as the plant saw it (/amb/truth/loop batches) and the
plant's other truth topics - the per-sample /amb/sensor_voltage and /amb/control_current only
with ``record_loop_topics`` (one callback per 100 kHz sample; the DAQ cannot keep up with them
under lockstep load) - and publishes the instruments (sim time stamps):

==============================  =================================  ==========================
topic                           type                               content
==============================  =================================  ==========================
/daq/raw/mod1..mod3             std_msgs/Float64MultiArray         NI-9215 frames, V: rows =
                                                                   samples, columns t + ai0..3
                                                                   (channel map: label)
/daq/displacement               std_msgs/Float64MultiArray         t, x1, y1, x2, y2 (m), probe
                                                                   planes, from the sampled V
/daq/speed                      sensor_msgs/JointState             velocity (rad/s) of rotor,
                                                                   cb_{left,right}_{inner,
                                                                   intermediate}_race (joint
                                                                   names); magnitudes unless
                                                                   daq.stripe_sensors.quadrature
/daq/temperature/cb_<cb>_inner_race sensor_msgs/Temperature        IR thermometer (degC)
/daq/recording                  std_msgs/String (transient local)  recorder state (JSON):
                                                                   also ``armed`` = a trigger now
                                                                   gets its whole pre-trigger
                                                                   window
/diagnostics                    diagnostic_msgs/DiagnosticArray    recorder health (1 Hz wall)
==============================  =================================  ==========================

Services (std_srvs/Trigger): /daq/start_recording, /daq/stop_recording. Recording also starts
by itself at the plant's power_cut event (parameter auto_trigger) with a pre-trigger window.

Every parameter is declared with a descriptor (range, unit in the description). A bad value at
start-up (parameter file, command line, instrument YAML) ends the process with exit code 2 and
one line naming parameter, value and accepted range; a bad value at run time is refused.
SIGINT and SIGTERM finish the open bag (summary, metadata.yaml) before exiting.
"""
from __future__ import annotations

import json
import sys

from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType,
                                SetParametersResult)
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy)

from std_msgs.msg import Float64MultiArray, String
from sensor_msgs.msg import JointState, Temperature
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PointStamped, WrenchStamped
from std_srvs.srv import Trigger

from amb_daq.bagdir import bag_base, check_run_label, resolve_bag_dir
from amb_daq.params import SPECS, InstrumentParameterError, load_instruments
from amb_daq.session import (OUTPUT_TOPICS, DaqSession, RosbagsCodec, SessionOptions,
                             subscribed_inputs)
from amb_plant import ParameterError, load_parameters
from amb_ros.rosparams import integers_as_doubles

from .process import ParameterSetupError, run

MSG_CLASSES = {
    "std_msgs/msg/Float64MultiArray": Float64MultiArray, "std_msgs/msg/String": String,
    "sensor_msgs/msg/JointState": JointState, "sensor_msgs/msg/Temperature": Temperature,
    "geometry_msgs/msg/WrenchStamped": WrenchStamped, "geometry_msgs/msg/PointStamped": PointStamped,
    "diagnostic_msgs/msg/DiagnosticArray": DiagnosticArray,
}
CHOICES = {"catcher": ("ddcb", "sdcb"), "compression": ("zstd", "lz4", "none")}


def _qos_from_dict(q) -> QoSProfile:
    return QoSProfile(
        history=HistoryPolicy.KEEP_ALL if q.get("history") == "keep_all" else HistoryPolicy.KEEP_LAST,
        depth=int(q.get("depth", 10)) or 10,
        reliability=(ReliabilityPolicy.BEST_EFFORT if q.get("reliability") == "best_effort"
                     else ReliabilityPolicy.RELIABLE),
        durability=(DurabilityPolicy.TRANSIENT_LOCAL if q.get("durability") == "transient_local"
                    else DurabilityPolicy.VOLATILE))


def _qos_to_dict(p) -> dict:
    """An endpoint's QoS as rosbag2 writes it in metadata (v9)."""
    def d(x):
        ns = x.nanoseconds if hasattr(x, "nanoseconds") else 0
        if ns <= 0 or ns >= 9223372036854775807:
            return {"sec": 9223372036, "nsec": 854775807}
        return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}

    def name(policy):
        return policy.name.lower() if hasattr(policy, "name") else str(policy)
    return {"history": name(p.history), "depth": int(p.depth), "reliability": name(p.reliability),
            "durability": name(p.durability), "deadline": d(p.deadline), "lifespan": d(p.lifespan),
            "liveliness": name(p.liveliness), "liveliness_lease_duration": d(p.liveliness_lease_duration),
            "avoid_ros_namespace_conventions": bool(p.avoid_ros_namespace_conventions)}


# name -> (default, type, description with unit, range (lo, hi) or None, read_only)
NODE_PARAMETERS = {
    "instruments_file": ("", "string", "instrument YAML with a `daq:` section ('' = amb_daq default)", None, True),
    "parameters_file": ("", "string", "plant parameter YAML ('' = amb_plant paper.yaml)", None, True),
    "bag_dir": ("bags", "string", "directory the bags are written into; a relative one is resolved against "
                "$AMB_BAG_BASE, else the bench checkout amb_daq runs from, else the working directory",
                None, False),
    # read-only: a catcher changed at run time would label bags with another catcher than the plant's
    "catcher": ("ddcb", "string", "catcher bearing of the run, for run names and metadata: ddcb | sdcb "
                "(the plant's, sim_node catcher; read-only like it)", None, True),
    "run_label": ("", "string", "optional suffix of run names: letters, digits and . _ + - (no path separator, "
                  "no '..')", None, False),
    "auto_trigger": (True, "bool", "start a recording at the plant's power_cut event", None, False),
    "pre_trigger_s": (0.05, "double", "pre-trigger window kept before a trigger (s, sim time)", (0.0, 10.0), False),
    "post_trigger_s": (0.5, "double", "automatic recording length after the trigger (s, sim time; 0 = until "
                       "stop service)", (0.0, 3600.0), False),
    "record_truth": (True, "bool", "record the plant's truth topics", None, False),
    "record_controller": (True, "bool", "record the control loop: /amb/truth/loop (batches of every sample as the "
                          "plant saw it; with record_loop_topics also the per-sample topics)", None, False),
    "record_loop_topics": (False, "bool", "subscribe to and record the per-sample handshake topics "
                           "/amb/sensor_voltage and /amb/control_current too: one executor callback per control "
                           "sample, which the DAQ cannot keep up with under lockstep load (the bag misses "
                           "samples, counted as missing_samples); /amb/truth/loop holds the same samples",
                           None, True),
    "record_plant": (True, "bool", "record /amb/events and /diagnostics", None, False),
    "arrival_slack_s": (0.1, "double", "sim time the pre-trigger ring keeps beyond pre_trigger_s and a triggered "
                        "bag stays open past its window, for topics that arrive late (s)", (0.0, 10.0), False),
    "chunk_duration_s": (0.2, "double", "sim time per MCAP chunk: a killed recorder loses at most this (s)",
                         (0.001, 1.0), False),
    "compression": ("zstd", "string", "MCAP chunk compression: zstd | lz4 | none", None, False),
    "queue_size": (50000, "int", "recorder queue (messages); a full queue drops and counts", (100, 10_000_000), True),
    "seed": (0, "int", "seed of the instruments' noise", (0, 2**31 - 1), True),
}


class DaqNode(Node):
    def __init__(self, **kwargs):
        super().__init__("daq_node", **kwargs)
        self._declare_all()
        p = self._values()
        try:
            self.params = load_parameters(p["parameters_file"] or None)
        except ParameterError as exc:
            raise ParameterSetupError(f"parameters_file: {exc}") from None
        self.inst = self._load_instruments(p)
        self.codec = RosbagsCodec()
        self._status_text = None
        self.session = DaqSession(self.params, self.inst, self.codec, self._options(p), seed=p["seed"],
                                  log=self._log, on_recording_change=self._publish_status,
                                  graph_qos=self._graph_qos)
        integers_as_doubles(self)          # `ros2 param set ... 3` for a double means 3.0
        self.add_on_set_parameters_callback(self._on_set)
        self.pubs = {t: self.create_publisher(MSG_CLASSES[ty], t, _qos_from_dict(q))
                     for t, (ty, q) in OUTPUT_TOPICS.items()}
        self.status_pub = self.create_publisher(
            String, "/daq/recording", QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                                                 durability=DurabilityPolicy.TRANSIENT_LOCAL))
        self.diag_pub = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self.subs = {}
        for topic, (msgtype, _group, q) in subscribed_inputs(p["record_loop_topics"]).items():
            self.subs[topic] = self.create_subscription(
                MSG_CLASSES[msgtype], topic, self._make_callback(topic), _qos_from_dict(q), raw=True)
        self.create_service(Trigger, "/daq/start_recording", self._srv_start)
        self.create_service(Trigger, "/daq/stop_recording", self._srv_stop)
        wall = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(1.0, self._housekeeping, clock=wall)
        self._publish_status(self.session.status())
        base, what = bag_base()
        where = "" if str(p["bag_dir"]).startswith(("/", "~")) else f" ({p['bag_dir']!r} relative to {what})"
        self.get_logger().info(
            f"daq_node ready: NI-9215 x3 at {self.inst.ni9215.sample_rate:g} S/s/ch, /daq/speed "
            f"{'signed (quadrature)' if self.inst.stripe_sensors.quadrature else 'magnitudes (single-track)'} "
            f"of {', '.join(self.session.front.speed_names)}, bags into "
            f"{self.session.opt.bag_root}{where}, auto_trigger={p['auto_trigger']}, "
            f"pre-trigger {p['pre_trigger_s']:g} s")

    # ------------------------------------------------------------------ parameters
    def _declare_all(self):
        for name, (default, kind, desc, rng, ro) in NODE_PARAMETERS.items():
            d = ParameterDescriptor(name=name, description=desc, read_only=ro)
            d.type = {"string": ParameterType.PARAMETER_STRING, "bool": ParameterType.PARAMETER_BOOL,
                      "double": ParameterType.PARAMETER_DOUBLE, "int": ParameterType.PARAMETER_INTEGER}[kind]
            if rng and kind == "double":
                d.floating_point_range = [FloatingPointRange(from_value=float(rng[0]), to_value=float(rng[1]))]
            if rng and kind == "int":
                d.integer_range = [IntegerRange(from_value=int(rng[0]), to_value=int(rng[1]), step=1)]
            self._declare(name, default, d, rng)
        # the instrument file's values as read-only parameters, overridable at start-up
        try:
            base = load_instruments(self.get_parameter("instruments_file").value or None
                                    if self.has_parameter("instruments_file") else None)
        except InstrumentParameterError as exc:
            raise ParameterSetupError(str(exc)) from None
        values = base.yaml_values()
        for s in SPECS:
            d = ParameterDescriptor(name=s.full_key, read_only=True,
                                    description=f"{s.description} ({s.unit or 'dimensionless'}); "
                                                f"accepted {s.range_text()}")
            default = values[s.key]
            if s.kind == "int":
                d.type = ParameterType.PARAMETER_INTEGER
                default = int(default)
            elif s.kind == "bool":
                d.type = ParameterType.PARAMETER_BOOL
                default = bool(default)
            else:
                d.type = ParameterType.PARAMETER_DOUBLE
                default = float(default)
            self._declare(s.full_key, default, d, None, spec=s)

    def _declare(self, name, default, descriptor, rng, spec=None):
        try:
            self.declare_parameter(name, default, descriptor)
        except Exception as exc:  # noqa: BLE001 - rclpy raises several types; all end start-up
            given = self._override_value(name)
            if spec is not None:
                what = f"accepted {spec.range_text()}"
            elif rng:
                what = f"accepted [{rng[0]:g}, {rng[1]:g}]"
            else:
                what = f"accepted a {type(default).__name__}"
            raise ParameterSetupError(f"parameter {name} = {given!r} is refused: {what} "
                                      f"({exc.__class__.__name__})") from None
        value = self.get_parameter(name).value
        if spec is not None:
            try:
                spec.check(value)
            except InstrumentParameterError as exc:
                raise ParameterSetupError(f"parameter {exc}") from None
        if name in CHOICES and value not in CHOICES[name]:
            raise ParameterSetupError(f"parameter {name} = {value!r} is refused: accepted "
                                      f"{' | '.join(CHOICES[name])}")
        if name == "run_label" and check_run_label(value):
            raise ParameterSetupError(check_run_label(value))

    def _override_value(self, name):
        ov = self._parameter_overrides.get(name) if hasattr(self, "_parameter_overrides") else None
        return ov.value if ov is not None else "?"

    def _values(self) -> dict:
        return {n: self.get_parameter(n).value for n in NODE_PARAMETERS}

    def _load_instruments(self, p):
        overrides = {s.full_key: self.get_parameter(s.full_key).value for s in SPECS}
        try:
            return load_instruments(p["instruments_file"] or None, overrides)
        except InstrumentParameterError as exc:
            raise ParameterSetupError(str(exc)) from None

    @staticmethod
    def _options(p) -> SessionOptions:
        return SessionOptions(bag_root=str(resolve_bag_dir(p["bag_dir"])), catcher=p["catcher"], run_label=p["run_label"],
                              auto_trigger=p["auto_trigger"], pre_trigger=p["pre_trigger_s"],
                              post_trigger=p["post_trigger_s"], record_truth=p["record_truth"],
                              record_controller=p["record_controller"],
                              record_loop_topics=p["record_loop_topics"], record_plant=p["record_plant"],
                              chunk_duration=p["chunk_duration_s"], compression=p["compression"],
                              queue_size=p["queue_size"], arrival_slack=p["arrival_slack_s"])

    def _on_set(self, params):
        new = self._values()
        for prm in params:
            if prm.name in CHOICES and prm.value not in CHOICES[prm.name]:
                return SetParametersResult(successful=False, reason=(
                    f"{prm.name} = {prm.value!r} is refused: accepted {' | '.join(CHOICES[prm.name])}"))
            if prm.name == "run_label" and check_run_label(prm.value):
                return SetParametersResult(successful=False, reason=check_run_label(prm.value))
            if prm.name in NODE_PARAMETERS:
                new[prm.name] = prm.value
        opt = self._options(new)
        self.session.opt = opt
        return SetParametersResult(successful=True)

    # ------------------------------------------------------------------ data
    def _make_callback(self, topic):
        session = self.session
        pubs = self.pubs
        clock = self.get_clock()

        def cb(data: bytes):
            try:
                outputs = session.on_input(topic, data, now_ns=clock.now().nanoseconds)
            except Exception as exc:  # noqa: BLE001 - a malformed message must not stop the DAQ
                self.get_logger().warning(f"{topic}: message skipped ({exc.__class__.__name__}: {exc})",
                                          throttle_duration_sec=5.0)
                return
            for out_topic, _stamp, raw in outputs:
                pubs[out_topic].publish(raw)
        return cb

    def _log(self, level, text):
        # one call site per severity: rclpy refuses a call site whose severity changes
        if level == "error":
            self.get_logger().error(text)
        elif level == "warn":
            self.get_logger().warning(text)
        else:
            self.get_logger().info(text)

    def _publish_status(self, status):
        text = json.dumps(status)
        if text != self._status_text:
            self._status_text = text
            self.status_pub.publish(String(data=text))

    def _graph_qos(self, topic):
        """The offered QoS of the topic's publishers as the graph reports them (history and depth
        are 'unknown'/0 there: DDS discovery does not carry them)."""
        infos = self.get_publishers_info_by_topic(topic)
        return [_qos_to_dict(i.qos_profile) for i in infos] or None

    def _housekeeping(self):
        st = self.session.status()
        # the recorder state as it moves on (written count, ring span): at most once a second
        self._publish_status(st)
        msg = DiagnosticArray()
        msg.header.stamp = self.get_clock().now().to_msg()
        ds = DiagnosticStatus(name="daq_node: recorder", hardware_id="ni9215x3")
        if st["state"] == "failed":
            ds.level, ds.message = DiagnosticStatus.ERROR, st["error"]
        elif st["recording"]:
            ds.level, ds.message = DiagnosticStatus.OK, "recording"
        else:
            ds.level, ds.message = DiagnosticStatus.OK, "idle (armed)" if self.session.opt.auto_trigger else "idle"
        if st["lost"] or st["missing_samples"]:
            ds.level = max(ds.level, DiagnosticStatus.WARN)
        ds.values = [KeyValue(key=k, value=str(v)) for k, v in st.items()]
        msg.status = [ds]
        self.diag_pub.publish(msg)

    # ------------------------------------------------------------------ services
    def _srv_start(self, _req, resp):
        resp.success, resp.message = self.session.start_recording(trigger="service")
        return resp

    def _srv_stop(self, _req, resp):
        resp.success, resp.message = self.session.stop_recording(reason="service")
        return resp


def _spin(node, executor, stop):
    while not stop.set:
        executor.spin_once(timeout_sec=0.1)


def main(args=None) -> int:
    return run("daq_node", DaqNode, _spin, lambda node: node.session.close()[1], args)


if __name__ == "__main__":
    sys.exit(main())

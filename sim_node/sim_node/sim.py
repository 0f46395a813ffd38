"""sim_node: the plant on the ROS graph, the bench's only clock.

Lockstep (default, the PX4-SITL pattern), for every control sample k at t_k = k Ts:

1. publish the probe voltages of sample k on ``sensor_voltage`` ([k, t, v_x1, v_y1, v_x2, v_y2]);
2. wait for the reply of sample k on ``control_current`` until the controller has been silent
   for ``controller_timeout_s`` (wall clock; the plant's own stalls while it waits - a busy
   machine, a stopped process - are not counted, :class:`amb_ros.lockstep.SilenceTimer`); the
   timeout starts only after the controller has answered sample 0 (the start-up handshake,
   ``startup_timeout_s``); stale replies (older k) are dropped, malformed ones refused (the last
   good command is held) and reported on /diagnostics;
3. hold that command (zero-order hold, optionally ``command_delay_samples`` late) and integrate
   the plant to t_{k+1}.

``/clock`` moves every ``clock_period_s`` of sim time. Free run (``mode: free_run``) paces sim
time to ``real_time_factor`` x wall time and holds the latest command, whatever its k. With
``controller_placement: embedded`` the same controller code runs in this process (no loop
topics; ``fail``/``restore`` are served here). Besides the loop it publishes the truth: batches
of :data:`amb_plant.truth.TRUTH_COLUMNS` rows (one per sample), the loop as the plant saw it in
batches of the same samples (``truth/loop``, :data:`LOOP_COLUMNS`: what a recorder takes instead of
one message per sample), joint states of the rotor and races, contact wrenches and journal
positions per catcher bearing, and events.
"""
from __future__ import annotations

import array
import json
import math
import sys
import time
from collections import deque

import numpy as np
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped, TransformStamped, WrenchStamped
from rclpy.clock import Clock as RosClock, ClockType
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension, String

try:
    from tf2_msgs.msg import TFMessage      # a ROS install has it; the PyPI wheels do not
except ImportError:
    TFMessage = None

from amb_plant import Plant
from amb_plant.elements.amb import CoilAmplifier, MagneticBearing
from amb_plant.frames import CB_FRAMES, ROTOR_FRAME, static_frames
from amb_plant.integrate import stepper
from amb_plant.model import layout
from amb_plant.sensors import EddyCurrentProbes
from amb_plant.truth import COLUMN, TRUTH_COLUMNS, truth_rows
from amb_ros import diagnostics, lockstep
from amb_ros.rosparams import Spec, StartupError, declare, install_set_callback, load_physics, physics_specs
from amb_ros.runner import EXIT_OK, run_node
from controller_node.controller_ros import ControllerServices

from .injection import ExcitationPort

ROTOR_RADIUS_NOTE = "torque.z = -R_r F_t on the rotor (N m)"

_ONES = [1.0, 1.0, 1.0, 1.0]

#: ``truth/loop`` (resolved /amb/truth/loop): the control loop as the plant saw it, one row per
#: control sample, published with the ``truth/signals`` batch of the same samples. t = k Ts (s,
#: the t of sensor_voltage), k the sample index (integer as float), the probe volts published for
#: sample k (V), the currents (A) and amplifier switches (1 on, 0 off) the plant held from t_k on
#: (after command_delay_samples; the last good command when one was refused; zero after a
#: controller timeout). Float64MultiArray, dim[0] label ``samples``, dim[1] label the columns
#: joined by ','.
LOOP_TOPIC = "truth/loop"
LOOP_COLUMNS = ("t", "k", "v_x1", "v_y1", "v_x2", "v_y2", "i_x1", "i_y1", "i_x2", "i_y2",
                "zeta_x1", "zeta_y1", "zeta_x2", "zeta_y2")


def sim_specs(params):
    c = params.controller
    return physics_specs() + [
        Spec("catcher", str, "ddcb", "", "catcher bearing design: double-decker or single-decker",
             choices=("ddcb", "sdcb"), read_only=True),
        Spec("seed", int, 0, "", "seed of the unknowns (initial cage angles, rotor angle at start)",
             0, 2 ** 31 - 1, read_only=True),
        Spec("mode", str, "lockstep", "", "lockstep: wait for the command of every sample; free_run: pace "
             "to the wall clock, hold the latest command", choices=("lockstep", "free_run"), read_only=True),
        Spec("controller_placement", str, "external", "", "external: a controller node on the loop topics; "
             "embedded: the same controller code in this process", choices=("external", "embedded"),
             read_only=True),
        Spec("sample_rate_hz", float, c.sample_rate, "Hz", "control sample rate: one sensor sample and one "
             "command per period", 1e3, 1e6, read_only=True),
        Spec("command_delay_samples", int, 0, "samples", "extra transport delay: command k acts from "
             "t_(k+d)", 0, 100, read_only=True),
        Spec("controller_timeout_s", float, 1.0, "s, wall clock", "lockstep: longest wait for the command "
             "of one sample", 1e-3, 600.0),
        Spec("startup_timeout_s", float, 120.0, "s, wall clock", "longest wait for the first command",
             0.1, 3600.0, read_only=True),
        Spec("timeout_action", str, "power_loss", "", "controller silent for controller_timeout_s: "
             "power_loss = amplifier power lost (the rotor drops, the run goes on paced by "
             "real_time_factor until the controller answers again); wait = keep waiting; shutdown = exit",
             choices=("power_loss", "wait", "shutdown")),
        Spec("real_time_factor", float, 0.02, "1", "free run and power-loss: sim seconds per wall second",
             1e-5, 1.0),
        Spec("clock_period_s", float, 1e-3, "s, sim time", "period of /clock", 1e-6, 1.0, read_only=True),
        Spec("truth_period_s", float, 1e-3, "s, sim time", "period of the truth/signals batches (one row per "
             "sample)", 1e-6, 1.0, read_only=True),
        Spec("state_period_s", float, 1e-3, "s, sim time", "period of truth/joint_states, contact and "
             "journal topics", 1e-6, 1.0, read_only=True),
        Spec("duration_s", float, 0.0, "s, sim time", "stop after this sim time (0 = run until stopped)",
             0.0, 1e6, read_only=True),
        # bounded by the physics file's limit (I0 by default): at run time the guard of the HIL contract
        # (refuse |i_c| > I0, where eq. 2's linear law ends) can be tightened, never switched off
        Spec("command_current_limit_A", float, params.command_current_limit, "A", "commands with a larger "
             "|current| are refused (the last good one is held); default and upper bound paper.yaml "
             "amb.command_current_limit_per_bias x bias_current_A = I0, where eq. 2's linear law ends",
             1e-3, params.command_current_limit),
        Spec("startup_subscribers", int, 0, "readers", "lockstep: before sample 0, wait (startup_timeout_s) "
             "until sensor_voltage has this many readers, e.g. controller + recorder, so none misses the "
             "start (0 = the controller's answer is enough)", 0, 100, read_only=True),
        Spec("startup_recorders", int, 0, "readers", "every mode: before sample 0, wait (startup_timeout_s) "
             "until truth/loop has this many readers (daq_node records it), so a recorder's pre-trigger "
             "ring starts at sample 0 (0 = do not wait; amb-bench sets 1 when it starts daq_node)",
             0, 100, read_only=True),
    ]


class PlantState:
    """The plant's state as ``plant_state`` carries it (JSON), rebuilt at every state change.

    ``{"t", "kind", "cb", "detail"}`` of the change (as on ``events``), ``power`` ("on"/"off"
    after it), ``session`` (the ``start`` event of this plant session), ``last`` (kind -> the
    latest event of each state kind so far) and ``count`` (kind -> how many).
    """

    def __init__(self):
        self.session = None
        self.last: dict[str, dict] = {}
        self.count: dict[str, int] = {}

    def change(self, event: dict, powered: bool) -> dict:
        kind = event["kind"]
        if kind == "start":
            self.session, self.last, self.count = event, {}, {}
        self.last[kind] = event
        self.count[kind] = self.count.get(kind, 0) + 1
        return {**event, "power": "on" if powered else "off", "session": self.session,
                "last": dict(self.last), "count": dict(self.count)}


class _Stop(Exception):
    pass


class _Batch:
    """Plant states of consecutive samples, with their outputs evaluated later (off the loop)."""

    def __init__(self, size):
        self.size = size
        self.t = np.zeros(size)
        self.k = np.zeros(size)
        self.v = np.zeros((size, 4))        # probe volts published for the sample
        self.y = np.zeros((size, layout.N_STATE))
        self.u = np.zeros((size, layout.N_INPUT))
        self.e = np.zeros((size, 4))        # volts an excitation added to the probe signals (V)
        self.m = np.zeros((size, layout.N_CB), dtype=np.int64)
        self.aux = np.zeros((size, layout.N_AUX))
        self.n = 0
        self.evaluated = 0

    def add(self, plant, k, volts):
        i = self.n
        self.k[i] = k
        self.v[i] = volts
        self.t[i] = plant.t
        self.y[i] = plant.y
        self.u[i] = plant.u
        self.m[i] = plant.mode
        self.n = i + 1


class SimNode:
    """The node and its lockstep loop (run in the main thread by :meth:`run`)."""

    def __init__(self, node):
        self.node = node
        self.log = node.get_logger()
        # sim_node *is* the clock: its stamps come from the plant's time, so its own ROS clock does
        # not follow /clock (listening to its own /clock costs the loop ~10 % CPU in the executor)
        if node.has_parameter("use_sim_time") and node.get_parameter("use_sim_time").value:
            node.set_parameters([Parameter("use_sim_time", Parameter.Type.BOOL, False)])
        pre = declare(node, physics_specs())
        self.params = load_physics(pre)
        specs = sim_specs(self.params)[2:]
        self.values = {**pre, **declare(node, specs)}
        install_set_callback(node, specs, self.values.update)
        v = self.values

        self.rate = float(v["sample_rate_hz"])
        self.ts = 1.0 / self.rate
        self.catcher = v["catcher"]
        self.mode = v["mode"]
        self.embedded = v["controller_placement"] == "embedded"
        self.delay = int(v["command_delay_samples"])
        params = self.params
        try:
            self.plant = Plant(params, self.catcher, seed=int(v["seed"]))
        except ValueError as exc:
            raise StartupError(f"plant: {exc}") from None
        self.plant.set_spin_speed(params.rotor.spin_speed)
        # the same start as amb_plant.scenario.prepare_levitated: centred, spinning, random phase
        rng = np.random.default_rng(int(v["seed"]) + 1_000_003)
        self.plant.y[layout.SPIN_ANGLE] = rng.uniform(0.0, 2 * math.pi)
        self.probes = EddyCurrentProbes.from_params(params, self.ts, np.random.default_rng(int(v["seed"])))
        self.rotor_radius = params.rotor.journal_radius

        def every(period):
            return max(1, int(round(period * self.rate)))
        self.clock_every = every(v["clock_period_s"])
        self.batch = every(v["truth_period_s"])
        self.state_every = every(v["state_period_s"])
        self.duration_k = int(round(v["duration_s"] * self.rate)) if v["duration_s"] > 0 else None

        # ---- publishers ----------------------------------------------------------------------
        self.clock_pub = node.create_publisher(Clock, "/clock", QoSProfile(depth=10))
        self.truth_pub = node.create_publisher(Float64MultiArray, lockstep.TRUTH_SIGNALS_TOPIC, lockstep.TRUTH_QOS)
        self.loop_pub = node.create_publisher(Float64MultiArray, LOOP_TOPIC, lockstep.TRUTH_QOS)
        self.joint_pub = node.create_publisher(JointState, lockstep.JOINT_STATES_TOPIC, lockstep.TRUTH_QOS)
        self.contact_pubs = [node.create_publisher(WrenchStamped, t, lockstep.TRUTH_QOS)
                             for t in lockstep.CONTACT_TOPICS]
        self.journal_pubs = [node.create_publisher(PointStamped, t, lockstep.TRUTH_QOS)
                             for t in lockstep.JOURNAL_TOPICS]
        self.event_pub = node.create_publisher(String, lockstep.EVENTS_TOPIC, lockstep.EVENTS_QOS)
        self.state_pub = node.create_publisher(String, lockstep.PLANT_STATE_TOPIC, lockstep.PLANT_STATE_QOS)
        self.plant_state = PlantState()
        self.diag_pub = node.create_publisher(DiagnosticArray, "/diagnostics", QoSProfile(depth=10))
        self._publish_static_frames()
        self.sensor_pub = self.inbox = None
        self.controller = None
        # excitation (parameter ``excitation``, topic truth/excitation) and the coil amplifier model
        self._recent_radius = deque(maxlen=20)      # probe-plane orbit radius of the last truth batches
        self.excitation = ExcitationPort(node, params, self.ts, every(v["truth_period_s"]), lockstep.TRUTH_QOS,
                                         self.event, lambda: max(self._recent_radius, default=0.0))
        self.amplifier = CoilAmplifier(MagneticBearing.from_params(params), self.ts)
        if self.embedded:
            self.controller = ControllerServices(node, params, sample_rate=self.rate)
        else:
            self.sensor_pub = node.create_publisher(Float64MultiArray, lockstep.SENSOR_TOPIC, lockstep.LOOP_QOS)
            self._sensor_msg = Float64MultiArray()
            self.inbox = lockstep.Inbox(node, Float64MultiArray, lockstep.COMMAND_TOPIC, lockstep.LOOP_QOS)

        # topics this plant must be the only writer of (or share with exactly one controller):
        # a second writer is a second bench on the domain (docs/bench.md, "One bench per domain")
        self._single_writer_topics = [self.clock_pub.topic_name]
        if not self.embedded:
            self._single_writer_topics += [self.sensor_pub.topic_name, self.inbox.sub.topic_name]

        # ---- truth batch layout (fixed) --------------------------------------------------------
        self.truth_msg = Float64MultiArray()
        self.truth_msg.layout.dim = [
            MultiArrayDimension(label="samples", size=self.batch, stride=self.batch * len(TRUTH_COLUMNS)),
            MultiArrayDimension(label=",".join(TRUTH_COLUMNS), size=len(TRUTH_COLUMNS), stride=len(TRUTH_COLUMNS)),
        ]
        self.loop_msg = Float64MultiArray()
        self.loop_msg.layout.dim = [
            MultiArrayDimension(label="samples", size=self.batch, stride=self.batch * len(LOOP_COLUMNS)),
            MultiArrayDimension(label=",".join(LOOP_COLUMNS), size=len(LOOP_COLUMNS), stride=len(LOOP_COLUMNS)),
        ]
        self.current_batch = _Batch(self.batch)
        self.pending_batches: list[_Batch] = []
        self._dydt = np.zeros(layout.N_STATE)
        self._clock_due = None
        self._state_due = None

        # ---- loop state ------------------------------------------------------------------------
        self.stop_requested = False
        self.k = 0
        self.current = [math.nan] * 4          # nothing held yet
        self.zeta = [1.0] * 4
        self._fast_input = hasattr(self.plant, "_fsal") and getattr(self.plant.u, "shape", None) == (layout.N_INPUT,)
        pr = self.probes
        self._ideal_probes = pr.alpha == 1.0 and pr.noise_rms == 0.0 and layout.X == 0 and layout.Y == 1 \
            and layout.TILT_X == 2 and layout.TILT_Y == 3
        ls = params.rotor.sensor_offset
        self._planes = (-ls, ls)
        self._probe_offset, self._probe_gain = pr.offset, pr.sensitivity
        self.pending: list[tuple[np.ndarray, np.ndarray]] = []
        self.powered = True
        self.cut_time: float | None = None
        self.cut_wall: tuple | None = None
        self._marks: list[tuple[int, float]] = []      # (sample, wall time) every 1000 samples
        self.first_contact = [False, False]
        self.n_events = 0
        self.stats = dict(samples=0, timeouts=0, refused=0, stale=0, last_refusal="", integrator_failures=0,
                          degraded=False, waiting_since=None, rate=0.0, started=None, own_stalls_s=0.0, resent=0)
        self._rate_mark = (time.monotonic(), 0)
        self.diag_timer = node.create_timer(1.0, self.publish_diagnostics,
                                            clock=RosClock(clock_type=ClockType.STEADY_TIME))

    # ---- helpers -------------------------------------------------------------------------------
    def _stamp(self, t):
        ns = int(round(t * 1e9))
        return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)

    def event(self, kind: str, t: float, cb=None, detail: str = "") -> None:
        e = {"t": t, "kind": kind, "cb": cb, "detail": detail}
        msg = String()
        msg.data = json.dumps(e)
        self.event_pub.publish(msg)
        if kind in lockstep.PLANT_STATE_KINDS:
            state = String()
            state.data = json.dumps(self.plant_state.change(e, self.powered))
            self.state_pub.publish(state)

    def _publish_static_frames(self):
        """The frames the headers name (amb_plant.frames), latched: geometry_msgs/TransformStamped
        on ``frames``, and tf2_msgs/TFMessage on /tf_static where tf2_msgs is installed."""
        frames = []
        for parent, child, (x, y, z) in static_frames(self.params):
            tf = TransformStamped()
            tf.header.stamp = self._stamp(0.0)
            tf.header.frame_id = parent
            tf.child_frame_id = child
            tf.transform.translation.x, tf.transform.translation.y, tf.transform.translation.z = x, y, z
            tf.transform.rotation.w = 1.0
            frames.append(tf)
        self.frames_pub = self.node.create_publisher(TransformStamped, lockstep.FRAMES_TOPIC,
                                                     lockstep.static_frames_qos(len(frames)))
        for tf in frames:
            self.frames_pub.publish(tf)
        self.tf_static_pub = None
        if TFMessage is not None:
            # a ROS install has tf2_msgs (the PyPI wheels do not): then the standard /tf_static too
            self.tf_static_pub = self.node.create_publisher(TFMessage, lockstep.TF_STATIC_TOPIC,
                                                            lockstep.static_frames_qos(1))
            self.tf_static_pub.publish(TFMessage(transforms=frames))

    def _plant_events(self):
        events = self.plant.events
        while self.n_events < len(events):
            e = events[self.n_events]
            self.n_events += 1
            cb = None if e.cb < 0 else ("left", "right")[e.cb]
            detail = e.detail
            if e.kind == "contact" and cb is not None and self.cut_time is not None and not self.first_contact[e.cb]:
                self.first_contact[e.cb] = True
                detail = f"first contact after the power cut at t={self.cut_time:.6f} s; {detail}".rstrip("; ")
            self.event(e.kind, e.t, cb, detail)

    def _apply(self, current, zeta, t, k):
        """Hold command (current A, zeta) -- lists of 4 floats -- from sample k on."""
        if self.delay:
            self.pending.append((current, zeta))
            if len(self.pending) > self.delay:
                current, zeta = self.pending.pop(0)
            else:
                current, zeta = [0.0] * 4, [1.0] * 4
        powered = zeta == _ONES
        if powered != self.powered:
            self.powered = powered
            if not powered:
                self.cut_time = t
                if self.cut_wall is None:
                    self.cut_wall = (k, time.monotonic())
                self.first_contact = [False, False]
                off = ",".join(a for a, z in zip(lockstep.AXES, zeta) if z == 0.0)
                self.event("power_cut", t, None, f"amplifier power off on {off} from sample {k}")
                self.log.info(f"power cut at t={t:.6f} s (sample {k})")
            else:
                self.event("restore", t, None, f"amplifier power on from sample {k}")
                self.log.info(f"power restored at t={t:.6f} s (sample {k})")
        if current == self.current and zeta == self.zeta:
            return                      # as Plant.set_input: an unchanged input keeps the FSAL stage
        self.current = current
        self.zeta = zeta
        plant = self.plant
        if self._fast_input:
            # Plant.set_input without its checks (check_command did them) and array compares:
            # ~20 us less per sample. Same effect: the held input, the FSAL stage invalidated.
            u = plant.u
            u[0:4] = current
            u[4:8] = zeta
            plant._fsal = False
        else:
            plant.set_input(np.array(current), np.array(zeta))

    def _sense(self):
        """Probe volts (list of 4) of the current state; the ideal probes in plain floats."""
        if not self._ideal_probes:
            return self.probes.sample(self.plant.sensor_displacements()).tolist()
        x, y, tx, ty = self.plant.y[:4].tolist()
        z1, z2 = self._planes
        off, gain = self._probe_offset, self._probe_gain
        # = EddyCurrentProbes.ideal_voltage(Plant.sensor_displacements()), operation for operation
        return [(off + (x + z1 * ty)) * gain, (off + (y - z1 * tx)) * gain,
                (off + (x + z2 * ty)) * gain, (off + (y - z2 * tx)) * gain]

    def _record(self, k, volts):
        """Keep the plant state at sample k (with the command just applied) and the probe volts
        published for it, for the truth and loop batches."""
        b = self.current_batch
        b.add(self.plant, k, volts)
        if b.n == b.size:
            self.pending_batches.append(b)
            self.current_batch = _Batch(self.batch)
        return b, b.n - 1

    def _aux(self, b, i):
        aux = b.aux[i]
        stepper.evaluate(b.t[i], b.y[i], self.plant.p, b.u[i], b.m[i], self._dydt, aux)
        return aux

    def chores(self, budget=3, big=1):
        """Deferred publishing, run while the controller computes (after the sensor sample went out).

        ``budget`` rows of outputs evaluated, at most ``big`` expensive publications (truth batch
        or the ~1 kHz topics). Nothing here changes the simulation.
        """
        if self._clock_due is not None:
            self.publish_clock(self._clock_due)
            self._clock_due = None
        if self._state_due is not None and big > 0:
            b, i = self._state_due
            self._state_due = None
            self.publish_state(b, i)
            big -= 1
        for b in self.pending_batches:
            while b.evaluated < b.n and budget > 0:
                self._aux(b, b.evaluated)
                b.evaluated += 1
                budget -= 1
            if budget == 0:
                break
        if self.pending_batches and big > 0 and self.pending_batches[0].evaluated == self.pending_batches[0].n:
            self._publish_batch(self.pending_batches.pop(0))

    def flush_truth(self):
        """Publish everything recorded so far (at the end of a run)."""
        self.excitation.flush()
        if self.current_batch.n:
            self.pending_batches.append(self.current_batch)
            self.current_batch = _Batch(self.batch)
        while self.pending_batches:
            self.chores(budget=1 << 30, big=1)

    def _publish_batch(self, b):
        n = b.n
        rows = truth_rows(self.params, b.t[:n], b.y[:n], b.aux[:n], b.m[:n])
        if not self._ideal_probes:
            # the volts the controller saw (probe noise and bandwidth of the `probe:` section), which
            # the DAQ samples too - one probe signal on the rig - instead of truth_rows' ideal ones;
            # the probe's own output: before the excitation's injection point
            for j, axis in enumerate(("x1", "y1", "x2", "y2")):
                rows[:, COLUMN[f"probe_{axis}_voltage"]] = b.v[:n, j] - b.e[:n, j]
        d = (b.v[:n] - b.e[:n]) / self._probe_gain - self._probe_offset
        self._recent_radius.append(float(np.max(np.maximum(np.hypot(d[:, 0], d[:, 1]), np.hypot(d[:, 2], d[:, 3])))))
        msg = self.truth_msg
        msg.layout.dim[0].size = n
        msg.layout.dim[0].stride = n * len(TRUTH_COLUMNS)
        msg.data = rows.ravel().tolist()
        self.truth_pub.publish(msg)
        self._publish_loop(b)

    def _publish_loop(self, b):
        """The batch's samples as the loop saw them (LOOP_COLUMNS): t = k Ts as on sensor_voltage."""
        n = b.n
        k = b.k[:n]
        rows = np.empty((n, len(LOOP_COLUMNS)))
        rows[:, 0] = k * self.ts
        rows[:, 1] = k
        rows[:, 2:6] = b.v[:n]
        rows[:, 6:10] = b.u[:n, layout.U_CURRENT:layout.U_CURRENT + 4]
        rows[:, 10:14] = b.u[:n, layout.U_ZETA:layout.U_ZETA + 4]
        msg = self.loop_msg
        msg.layout.dim[0].size = n
        msg.layout.dim[0].stride = n * len(LOOP_COLUMNS)
        msg.data = array.array("d", rows.tobytes())
        self.loop_pub.publish(msg)

    def publish_state(self, b, i):
        aux = self._aux(b, i) if i >= b.evaluated else b.aux[i]
        row = truth_rows(self.params, b.t[i:i + 1], b.y[i:i + 1], aux[None, :], b.m[i:i + 1])[0]
        stamp = self._stamp(row[COLUMN["t"]])
        js = JointState()
        js.header.stamp = stamp
        js.header.frame_id = ROTOR_FRAME
        js.name = list(lockstep.JOINT_NAMES)
        js.position = [row[COLUMN["rotor_angle"]]] + [row[COLUMN[f"{cb}_{r}_race_angle"]] for cb in ("left", "right")
                                                 for r in ("inner", "intermediate")]
        js.velocity = [row[COLUMN["rotor_speed"]]] + [row[COLUMN[f"{cb}_{r}_race_speed"]] for cb in ("left", "right")
                                                 for r in ("inner", "intermediate")]
        self.joint_pub.publish(js)
        for j, cb in enumerate(("left", "right")):
            w = WrenchStamped()
            w.header.stamp = stamp
            w.header.frame_id = CB_FRAMES[j]
            w.wrench.force.x = row[COLUMN[f"{cb}_contact_force_x"]]
            w.wrench.force.y = row[COLUMN[f"{cb}_contact_force_y"]]
            w.wrench.torque.z = -self.rotor_radius * row[COLUMN[f"{cb}_friction_force"]]
            self.contact_pubs[j].publish(w)
            pt = PointStamped()
            pt.header.stamp = stamp
            pt.header.frame_id = CB_FRAMES[j]
            pt.point.x = row[COLUMN[f"{cb}_journal_x"]]
            pt.point.y = row[COLUMN[f"{cb}_journal_y"]]
            self.journal_pubs[j].publish(pt)

    def publish_clock(self, t):
        msg = Clock()
        msg.clock = self._stamp(t)
        self.clock_pub.publish(msg)

    def publish_diagnostics(self):
        st = self.stats
        now = time.monotonic()
        t0, n0 = self._rate_mark
        if now > t0:
            st["rate"] = (st["samples"] - n0) / (now - t0)
        self._rate_mark = (now, st["samples"])
        counts, clash = diagnostics.publisher_clash(self.node, self._single_writer_topics)
        if st["integrator_failures"]:
            level, message = diagnostics.ERROR, "integrator failure: the plant stopped"
        elif clash:
            level, message = diagnostics.ERROR, clash
        elif st["degraded"]:
            level, message = diagnostics.ERROR, "controller timed out: amplifier power lost, running paced"
        elif st["waiting_since"] is not None:
            level, message = diagnostics.WARN, f"waiting for the controller since {now - st['waiting_since']:.1f} s"
        elif st["refused"]:
            level, message = diagnostics.WARN, f"{st['refused']} commands refused: {st['last_refusal']}"
        else:
            level, message = diagnostics.OK, f"{self.mode} running"
        t = self.k * self.ts
        values = dict(mode=self.mode, placement="embedded" if self.embedded else "external", catcher=self.catcher,
                      sample=self.k, sim_time_s=t, sample_rate_hz=self.rate, samples_per_wall_s=st["rate"],
                      controller_timeouts=st["timeouts"], refused_commands=st["refused"],
                      own_stalls_s=round(st["own_stalls_s"], 3), resent_samples=st["resent"],
                      last_refusal=st["last_refusal"], stale_commands=st["stale"],
                      integrator_failures=st["integrator_failures"], power="on" if self.powered else "off",
                      **{f"publishers_{t.rsplit('/', 1)[-1]}": n for t, n in counts.items()})
        msg = diagnostics.array(self._stamp(t), [diagnostics.status("amb/sim_node: lockstep", level, message, values)])
        self.diag_pub.publish(msg)

    # ---- the loop ------------------------------------------------------------------------------
    def _receive(self, k, timeout, resend=None):
        """The command for sample k: (current, zeta), 'refused' (hold) or None once the controller has
        been silent for ``timeout`` wall s. The plant's own stalls while it waits (a busy machine, a
        stopped process, another thread holding the GIL) are not the controller's silence and do not
        count (:class:`amb_ros.lockstep.SilenceTimer`).

        ``resend()`` publishes sample k again: after every RESEND_S of silence and after a stall of
        the plant's own. A sample or reply that DDS dropped while a process did not run (a shared
        memory port that was not read in time) is otherwise only repaired by the reliable writer's
        next heartbeat, seconds later; the controller answers a repeated k with the same reply."""
        silence = lockstep.SilenceTimer(timeout)
        limit = self.values["command_current_limit_A"]
        next_resend = self.RESEND_S
        try:
            while True:
                asked = silence.next_wait()
                stalled = silence.stalled
                msg = self.inbox.take(asked)
                silence.waited(asked)
                if self.stop_requested:
                    raise _Stop()
                if msg is None:
                    if silence.expired:
                        return None
                    if resend is not None and (silence.silent >= next_resend or silence.stalled > stalled):
                        resend()
                        self.stats["resent"] += 1
                        next_resend = silence.silent + self.RESEND_S
                    continue
                got = self._command_for(k, msg.data, limit)
                if got is not None:
                    return got
        finally:
            if silence.stalled > 0.0:
                self.stats["own_stalls_s"] += silence.stalled
                if silence.stalled >= self.STALL_LOG_S:
                    self.log.warn(f"the plant itself did not run for {silence.stalled:.2f} s (wall) while it waited "
                                  f"for the command of sample {k}: not counted as controller silence")

    #: a stall of the plant's own (wall s) that is logged
    STALL_LOG_S = 0.2
    #: silence (wall s) after which the plant publishes the awaited sample again (the handshake's period)
    RESEND_S = 0.2

    def _command_for(self, k, data, limit):
        """(current, zeta) if ``data`` is the good command of sample k, 'refused' if it is sample k's
        but malformed, None for a stale or foreign one (keep waiting)."""
        try:
            kk, _t, cur, zeta = lockstep.check_command(data, limit)
        except lockstep.BadMessage as exc:
            kk = lockstep.sample_index_of(data)
            self.stats["refused"] += 1
            self.stats["last_refusal"] = str(exc)
            if self.stats["refused"] <= 5 or self.stats["refused"] % 1000 == 0:
                self.log.warn(f"refused command ({self.stats['refused']} so far): {exc}; holding the last "
                              f"good command")
            if kk == k:
                return "refused"
            return None
        if kk == k:
            return cur, zeta
        self.stats["stale"] += 1
        return None

    def _publish_sensor(self, k, t, volts):
        msg = self._sensor_msg
        msg.data = [float(k), t, volts[0], volts[1], volts[2], volts[3]]
        self.sensor_pub.publish(msg)

    def _handshake(self):
        """Publish sample 0 until a controller answers it (discovery takes a moment)."""
        t0 = time.monotonic()
        timeout = self.values["startup_timeout_s"]
        volts = self._sense()
        self._wait_for_readers(self.sensor_pub, "sensor_voltage", "startup_subscribers")
        self.log.info("waiting for a controller on control_current (sample 0 repeated)")
        self.publish_clock(0.0)
        while time.monotonic() - t0 < timeout:
            if self.stop_requested:
                raise _Stop()
            self._publish_sensor(0, 0.0, volts)
            got = self._receive(0, 0.2)
            if got is not None:
                self.log.info(f"controller answered after {time.monotonic() - t0:.2f} s; lockstep at "
                              f"{self.rate:g} Hz")
                return volts, got
        raise TimeoutError(f"no controller answered on control_current within startup_timeout_s = "
                           f"{timeout:g} s")

    def close(self) -> None:
        """Before the node goes (amb_ros.runner): stop serving fail/restore (embedded placement)."""
        if self.controller is not None:
            self.controller.close()

    def warm_up(self):
        """Compile the model (numba, cached on disk) before the loop starts."""
        p = Plant(self.params, self.catcher, seed=0)
        p.set_spin_speed(self.params.rotor.spin_speed)
        p.advance(self.ts)
        p.outputs()

    def run(self) -> int:
        self.warm_up()
        self.stats["started"] = time.monotonic()
        self.event("start", 0.0, None, f"catcher={self.catcher} seed={self.values['seed']} mode={self.mode} "
                                       f"placement={self.values['controller_placement']} "
                                       f"sample_rate_hz={self.rate:g}")
        try:
            return self._loop()
        except _Stop:
            self.flush_truth()
            self.publish_diagnostics()
            return EXIT_OK

    def _wait_for_readers(self, pub, topic: str, parameter: str):
        """Before sample 0: wait (startup_timeout_s) until ``pub`` has as many readers as the
        parameter asks (0: do not wait)."""
        want = int(self.values[parameter])
        if not want:
            return
        t0 = time.monotonic()
        timeout = self.values["startup_timeout_s"]
        self.log.info(f"waiting for {want} readers of {topic} ({parameter})")
        while pub.get_subscription_count() < want:
            if self.stop_requested:
                raise _Stop()
            if time.monotonic() - t0 > timeout:
                raise TimeoutError(f"{topic} has {pub.get_subscription_count()} readers after "
                                   f"startup_timeout_s = {timeout:g} s: {parameter} = {want}")
            time.sleep(0.05)
        time.sleep(0.3)        # let the readers' side of the match complete too

    def _loop(self) -> int:
        plant, ts = self.plant, self.ts
        first = None
        self._wait_for_readers(self.loop_pub, "truth/loop", "startup_recorders")
        if not self.embedded and self.mode == "lockstep":
            first = self._handshake()
        wall0 = time.monotonic()
        k = 0
        degraded_at = None
        while True:
            if self.stop_requested:
                raise _Stop()
            self.k = k
            t = k * ts
            if self.duration_k is not None and k >= self.duration_k:
                self.flush_truth()
                self.publish_diagnostics()          # the final state, whatever the 1 Hz timer saw
                self.log.info(f"duration reached at t={t:.6f} s; {self.loop_summary(k, wall0)}")
                return EXIT_OK
            if first is not None:
                volts, got = first
                first = None
            else:
                volts = self._sense()
                got = None
            if k % self.clock_every == 0:
                self._clock_due = t
            injected = self.excitation.at(k) if self.excitation.busy else None
            if injected is not None:
                volts = [v + e for v, e in zip(volts, injected[0])]
                plant.set_disturbance_force(injected[1])
            if self.embedded:
                core = self.controller.core
                with core.lock:
                    cur, zeta = core.step(k, t, volts)
                got = (cur.tolist(), zeta.tolist())
                self.chores()
                if self.mode == "free_run":
                    self._pace(wall0, t)
            elif self.mode == "lockstep" and degraded_at is None:
                if got is None:
                    self._publish_sensor(k, t, volts)
                    self.chores()           # while the controller computes
                    got = self._receive(k, self.values["controller_timeout_s"],
                                        resend=lambda: self._publish_sensor(k, t, volts))
                while got is None:
                    self.stats["timeouts"] += 1
                    action = self.values["timeout_action"]
                    msg = (f"controller silent for controller_timeout_s = {self.values['controller_timeout_s']:g} s "
                           f"at sample {k} (t={t:.6f} s)")
                    if action == "shutdown":
                        self.event("controller_timeout", t, None, msg + "; shutting down")
                        self.publish_diagnostics()
                        raise TimeoutError(msg + "; timeout_action = shutdown")
                    if action == "wait":
                        if self.stats["waiting_since"] is None:
                            self.stats["waiting_since"] = time.monotonic()
                            self.event("controller_timeout", t, None, msg + "; waiting")
                            self.log.warn(msg + "; waiting (timeout_action = wait)")
                        self._publish_sensor(k, t, volts)
                        got = self._receive(k, self.values["controller_timeout_s"],
                                        resend=lambda: self._publish_sensor(k, t, volts))
                        continue
                    # power_loss: what a real rig sees when its controller dies
                    self.event("controller_timeout", t, None, msg + "; amplifier power lost")
                    self.log.error(msg + "; treating it as amplifier power loss (timeout_action = power_loss)")
                    degraded_at = k
                    self.stats["degraded"] = True
                    self.publish_diagnostics()
                    got = ([0.0] * 4, [0.0] * 4)
                    wall0 = time.monotonic() - t / self.values["real_time_factor"]
                self.stats["waiting_since"] = None
            else:
                # free run, or lockstep after a controller timeout: publish, take what has arrived
                self._publish_sensor(k, t, volts)
                self.chores()
                got = self._drain(k, degraded_at)
                if degraded_at is not None and got is not None and got != "refused":
                    self.log.info(f"controller answers again at sample {k}: back to lockstep")
                    self.event("controller_recovered", t, None, f"command received at sample {k}")
                    degraded_at = None
                    self.stats["degraded"] = False
                elif degraded_at is not None:
                    got = ([0.0] * 4, [0.0] * 4)
                self._pace(wall0, t)
            if got is not None and got != "refused":
                self._apply(got[0], got[1], t, k)
            if k % 1000 == 0:
                self._marks.append((k, time.monotonic()))
            if self.amplifier.active and all(math.isfinite(c) for c in self.current):
                # the coils follow the held command at the rate the supply voltage allows (and
                # decay, L di/dt = -R i, while the power is off: the restore ramps from there)
                plant.set_input(self.amplifier.drive(self.current, plant.amb_displacements(), self.zeta),
                                self.zeta)
            where = self._record(k, volts)
            if injected is not None:
                where[0].e[where[1]] = injected[0]
            if k % self.state_every == 0:
                self._state_due = where
            try:
                plant.advance((k + 1) * ts)
            except Exception as exc:        # PlantError, or a bad state from a bad input
                self.stats["integrator_failures"] += 1
                self.flush_truth()
                self._plant_events()
                self.event("integrator_failure", plant.t, None, str(exc))
                self.publish_diagnostics()
                raise
            if len(plant.events) != self.n_events:
                self._plant_events()
            k += 1
            self.stats["samples"] = k

    def loop_summary(self, k, wall0) -> str:
        """'loop: N samples in W s wall = R samples/s (...)' (bench/bench_lockstep.py parses it)."""
        wall = time.monotonic() - wall0
        text = f"loop: {k} samples in {wall:.3f} s wall = {k / max(wall, 1e-9):.1f} samples/s"

        if self.cut_wall is not None:
            k1, w1 = self.cut_wall
            text += (f" (before the cut: {k1} samples in {w1 - wall0:.3f} s = {k1 / max(w1 - wall0, 1e-9):.1f}/s;"
                     f" after: {k - k1} samples in {wall0 + wall - w1:.3f} s = "
                     f"{(k - k1) / max(wall0 + wall - w1, 1e-9):.1f}/s)")
        # the second half of the levitated phase: past start-up (discovery traffic, first calls)
        end = self.cut_wall[0] if self.cut_wall is not None else k
        steady = [(kk, w) for kk, w in self._marks if end // 2 <= kk <= end]
        if len(steady) >= 2:
            (ka, wa), (kb, wb) = steady[0], steady[-1]
            text += f"; steady levitated: {(kb - ka) / max(wb - wa, 1e-9):.1f} samples/s"
        return text

    def _drain(self, k, degraded_at):
        """Latest valid command queued (free run / degraded); None if none arrived."""
        latest = None
        limit = self.values["command_current_limit_A"]
        while True:
            msg = self.inbox.poll()
            if msg is None:
                return latest
            try:
                kk, _t, cur, zeta = lockstep.check_command(msg.data, limit)
            except lockstep.BadMessage as exc:
                self.stats["refused"] += 1
                self.stats["last_refusal"] = str(exc)
                continue
            if degraded_at is not None and kk < degraded_at:
                continue
            latest = (cur, zeta)

    def _pace(self, wall0, t):
        target = wall0 + t / self.values["real_time_factor"]
        delay = target - time.monotonic()
        if delay > 0:
            time.sleep(delay)


def main(argv=None) -> int:
    sys.exit(run_node("sim_node", SimNode, argv))


if __name__ == "__main__":
    main()

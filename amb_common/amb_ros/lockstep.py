"""The hardware-in-the-loop boundary: topic names, message layouts, QoS and the fast inbox.

Both sides of the loop (sim_node and any controller, controller_node included) speak two
Float64MultiArray topics, relative to the namespace (``amb``)::

    sensor_voltage   [k, t, v_x1, v_y1, v_x2, v_y2]                       plant -> controller
    control_current  [k, t, i_x1, i_y1, i_x2, i_y2, z_x1, z_y1, z_x2, z_y2]  controller -> plant

k is the sample index (an integer carried as a float), t the sim time of the sample (s), v the
probe voltages (V), i the control currents (A) and z the amplifier power switches (1 on, 0 off).
The reply for sample k carries the same k; the plant holds it from t_k to t_{k+1}.

The hot path never goes through an rclpy executor (one executor pass costs more than the
whole DDS round trip): :class:`Inbox` owns a subscription in a callback group that no executor
serves (:class:`NotExecuted`) and waits on its own wait set, on a wall-clock timeout, so it works
under use_sim_time too (blocking in a callback would deadlock).
"""
from __future__ import annotations

import math
import os
import time

from rclpy.callback_groups import CallbackGroup
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

SENSOR_TOPIC = "sensor_voltage"
COMMAND_TOPIC = "control_current"
TRUTH_SIGNALS_TOPIC = "truth/signals"
JOINT_STATES_TOPIC = "truth/joint_states"
CONTACT_TOPICS = ("truth/contact_left", "truth/contact_right")
JOURNAL_TOPICS = ("truth/journal_left", "truth/journal_right")
EVENTS_TOPIC = "events"
#: The plant's state, latched: one message per state change (PLANT_STATE_KINDS), each complete
#: (session start, power, the latest event of every state kind), so a late joiner's one message
#: holds what the ~1,000 events of a drop push out of ``events``' history
PLANT_STATE_TOPIC = "plant_state"
PLANT_STATE_KINDS = ("start", "power_cut", "restore", "controller_timeout", "controller_recovered",
                     "integrator_failure")
#: geometry_msgs/TransformStamped, one per static frame, latched (tf2_msgs, where /tf_static
#: lives, is not among the PyPI wheels; with a ROS install /tf_static is published as well)
FRAMES_TOPIC = "frames"
TF_STATIC_TOPIC = "/tf_static"
FAIL_SERVICE = "fail"
RESTORE_SERVICE = "restore"
NAMESPACE = "amb"

AXES = ("x1", "y1", "x2", "y2")
SENSOR_LENGTH = 2 + 4           # k, t, 4 volts
COMMAND_LENGTH = 2 + 4 + 4      # k, t, 4 currents, 4 switches
JOINT_NAMES = ("rotor", "cb_left_inner_race", "cb_left_intermediate_race",
               "cb_right_inner_race", "cb_right_intermediate_race")

#: The two loop topics: reliable, volatile. The loop has one sample in flight; the depth is for the
#: other readers (a recorder, a test) that may fall behind by a few milliseconds of wall time.
LOOP_QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST,
                      durability=DurabilityPolicy.VOLATILE)
#: Truth batches and the ~1 kHz truth topics: reliable, so a recorder sees every sample.
TRUTH_QOS = QoSProfile(depth=200, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST,
                       durability=DurabilityPolicy.VOLATILE)
#: Events: reliable + transient local, so a late joiner (a recorder, a test) gets the last 100 (a
#: drop emits ~1,000 contact/slip/stick events: the state changes are on PLANT_STATE_TOPIC).
EVENTS_QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST,
                        durability=DurabilityPolicy.TRANSIENT_LOCAL)
#: The plant state: reliable, transient local, keep last 1 (each message is the whole state).
PLANT_STATE_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)


def static_frames_qos(n: int) -> QoSProfile:
    """Latched static frames: reliable, transient local, ``n`` kept (one message per frame on
    FRAMES_TOPIC; tf2's static broadcaster keeps 1 TFMessage holding them all on /tf_static)."""
    return QoSProfile(depth=n, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)


class NotExecuted(CallbackGroup):
    """A callback group no executor ever runs: its entities are served by their owner's thread."""

    def can_execute(self, entity) -> bool:
        return False

    def beginning_execution(self, entity) -> bool:
        return False

    def ending_execution(self, entity) -> None:
        pass


class Inbox:
    """A subscription read by the calling thread: :meth:`take` waits on a wall-clock timeout."""

    def __init__(self, node, msg_type, topic: str, qos: QoSProfile = LOOP_QOS):
        self.node = node
        self.sub = node.create_subscription(msg_type, topic, _ignore, qos, callback_group=NotExecuted())
        self._wait_set = _rclpy.WaitSet(1, 0, 0, 0, 0, 0, node.context.handle)
        self.stopped = False

    def poll(self):
        """The next queued message, or None (never blocks)."""
        taken = self.sub.handle.take_message(self.sub.msg_type, False)
        return None if taken is None else taken[0]

    #: Busy-poll this long (wall s) before blocking in the wait set. A blocked process on a VM
    #: (or in a deep idle state) wakes up late; the loop's other side usually answers within a few
    #: hundred microseconds. Worth it only when each end of the loop has a CPU of its own (it burns
    #: the CPU while polling), so off by default: AMB_LOCKSTEP_SPIN_US=300 turns it on.
    spin_s = float(os.environ.get("AMB_LOCKSTEP_SPIN_US", "0")) * 1e-6

    def take(self, timeout: float, slice_s: float = 0.05):
        """The next message, waiting at most ``timeout`` wall seconds; None on timeout or stop."""
        if self.spin_s > 0.0:
            handle, msg_type = self.sub.handle, self.sub.msg_type
            end = time.monotonic() + min(self.spin_s, timeout)
            while True:
                taken = handle.take_message(msg_type, False)
                if taken is not None:
                    return taken[0]
                if time.monotonic() >= end:
                    break
        # no poll first: on the loop the answer is never there yet, and a wait on a ready
        # subscription returns at once
        deadline = time.monotonic() + timeout
        ws = self._wait_set
        handle = self.sub.handle
        while not self.stopped and ws is not None:
            remaining = deadline - time.monotonic()
            if remaining <= 0.0:
                return self.poll()
            ws.clear_entities()
            ws.add_subscription(handle)
            ws.wait(int(min(remaining, slice_s) * 1e9))
            msg = self.poll()
            if msg is not None:
                return msg
        return None

    def close(self) -> None:
        """Release the wait set (before the node and the context go)."""
        self.stopped = True
        if self._wait_set is not None:
            self._wait_set.destroy_when_not_in_use()
            self._wait_set = None

    def publisher_count(self) -> int:
        return self.sub.handle.get_publisher_count()


def _ignore(_msg) -> None:
    pass


class SilenceTimer:
    """How long the other end of the loop has been silent (wall s), not counting this process's own stalls.

    The waiting thread waits in slices of at most :attr:`SLICE_S` and calls :meth:`waited` after each
    with the time it asked for. A wake that comes more than :attr:`LATE_S` later than asked means this
    process did not run meanwhile (descheduled on a busy machine, stopped, its GIL held by another
    thread, its DDS threads not yet through what arrived): that excess is the waiter's own stall, not
    the other end's silence, and is not counted. The silence of a controller that really stopped
    answering is counted in full while the plant runs, so it is still found after ``timeout`` s.
    ``clock`` (monotonic wall seconds) is injectable for tests.
    """

    #: longest single wait (wall s): how soon a stall of the waiter is seen
    SLICE_S = 0.05
    #: lateness of a wake (wall s) still counted as waiting: ordinary scheduling delay
    LATE_S = 0.01

    def __init__(self, timeout: float, clock=time.monotonic):
        self.timeout = float(timeout)
        self.clock = clock
        self.silent = 0.0          # counted silence (s)
        self.stalled = 0.0         # own stalls left out (s)
        self._mark = clock()

    def next_wait(self) -> float:
        """The next slice to wait (s): at most SLICE_S, at most what is left of the timeout."""
        return max(0.0, min(self.SLICE_S, self.timeout - self.silent))

    def waited(self, asked: float) -> None:
        """A wait that asked ``asked`` s has returned: count the silence, leave out the stall."""
        now = self.clock()
        elapsed, self._mark = now - self._mark, now
        own = max(0.0, elapsed - asked - self.LATE_S)
        self.stalled += own
        self.silent += elapsed - own

    @property
    def expired(self) -> bool:
        # 1 ns of slack: a timeout of n slices is reached after n, whatever the float sum's rounding
        return self.silent >= self.timeout - 1e-9


class BadMessage(ValueError):
    """A loop message with the wrong length or non-finite entries."""


def check_sensor(data) -> tuple[int, float, list]:
    """(k, t, volts) from a sensor_voltage array; raises :class:`BadMessage` with the reason."""
    if len(data) != SENSOR_LENGTH:
        raise BadMessage(f"sensor_voltage has {len(data)} entries: expected {SENSOR_LENGTH} "
                         f"[k, t, v_x1, v_y1, v_x2, v_y2]")
    values = list(data)
    for name, v in zip(("k", "t") + tuple("v_" + a for a in AXES), values):
        if not math.isfinite(v):
            raise BadMessage(f"sensor_voltage {name} = {v!r} is not finite")
    k = values[0]
    if k < 0 or k != int(k):
        raise BadMessage(f"sensor_voltage k = {k!r} is not a sample index (integer >= 0)")
    return int(k), values[1], values[2:]


def check_command(data, current_limit: float) -> tuple[int, float, list, list]:
    """(k, t, currents, switches) from a control_current array; raises :class:`BadMessage`.

    Accepted: 10 finite entries, k an integer >= 0, |i| <= ``current_limit`` (A), switches 0 or 1.
    """
    if len(data) != COMMAND_LENGTH:
        raise BadMessage(f"control_current has {len(data)} entries: expected {COMMAND_LENGTH} "
                         f"[k, t, i_x1, i_y1, i_x2, i_y2, zeta_x1, zeta_y1, zeta_x2, zeta_y2]")
    values = list(data)
    names = ("k", "t") + tuple("i_" + a for a in AXES) + tuple("zeta_" + a for a in AXES)
    for name, v in zip(names, values):
        if not math.isfinite(v):
            raise BadMessage(f"control_current {name} = {v!r} is not finite")
    k = values[0]
    if k < 0 or k != int(k):
        raise BadMessage(f"control_current k = {k!r} is not a sample index (integer >= 0)")
    currents = values[2:6]
    switches = values[6:10]
    for a, v in zip(AXES, currents):
        if abs(v) > current_limit:
            raise BadMessage(f"control_current i_{a} = {v!r} A is out of range: accepted "
                             f"[{-current_limit:g}, {current_limit:g}] A")
    for a, v in zip(AXES, switches):
        if v not in (0.0, 1.0):
            raise BadMessage(f"control_current zeta_{a} = {v!r} is not a power switch: accepted 0 or 1")
    return int(k), values[1], currents, switches


def sample_index_of(data) -> int | None:
    """The sample index of a (possibly malformed) loop message, or None if unreadable."""
    if len(data) == 0:
        return None
    k = data[0]
    if not math.isfinite(k) or k < 0 or k != int(k):
        return None
    return int(k)

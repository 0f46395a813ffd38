"""controller_node: the AMB controller as a separate process on the hardware-in-the-loop topics.

For every sample on ``sensor_voltage`` ([k, t, v_x1, v_y1, v_x2, v_y2]) it runs the paper's
discrete PID (amb_control, the code the embedded placement runs too), the amplifier with its
saturation and the power relay, and answers on ``control_current``
([k, t, i_x1, i_y1, i_x2, i_y2, zeta_x1, zeta_y1, zeta_x2, zeta_y2]).

* A repeated k (the plant re-sending a sample during the start-up handshake) gets the same
  answer again without running the PID twice, so the loop stays deterministic.
* A k lower than the last one means a new plant session (sim_node restarted): the controller
  resets (PID pre-loaded with the static current, power on).
* Malformed samples are refused (no PID update), answered with the last command when their k is
  readable, and counted on /diagnostics.
* After a cut the controller keeps answering, with zeta = 0, until ``restore``.

The hot loop runs in the main thread on its own wait set (never in an executor callback);
parameters and diagnostics run in the executor thread, fail/restore in a thread of their own
(trigger_server.TriggerServer: their answers wait for the cut or for levitation).
"""
from __future__ import annotations

import math
import sys
import time

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.clock import Clock, ClockType
from rclpy.qos import QoSProfile
from std_msgs.msg import Float64MultiArray

from amb_ros import diagnostics, lockstep
from amb_ros.rosparams import declare, load_physics, physics_specs
from amb_ros.runner import run_node

from .controller_ros import ControllerServices


class ControllerNode:
    def __init__(self, node):
        self.node = node
        self.log = node.get_logger()
        values = declare(node, physics_specs())
        self.params = load_physics(values)
        self.services = ControllerServices(node, self.params)
        self.core = self.services.core
        self.rate = float(self.services.values["sample_rate_hz"])
        self.inbox = lockstep.Inbox(node, Float64MultiArray, lockstep.SENSOR_TOPIC, lockstep.LOOP_QOS)
        self.pub = node.create_publisher(Float64MultiArray, lockstep.COMMAND_TOPIC, lockstep.LOOP_QOS)
        self.diag_pub = node.create_publisher(DiagnosticArray, "/diagnostics", QoSProfile(depth=10))
        self.stop_requested = False
        self.last_reply: list | None = None
        self._last_t: float | None = None     # sim time of the last sample (rate check)
        self.stats = dict(samples=0, duplicates=0, refused=0, last_refusal="", sessions=0, rate_mismatch="",
                          last_sample_wall=None, rate=0.0)
        self._mark = (time.monotonic(), 0)
        self.diag_timer = node.create_timer(1.0, self.publish_diagnostics,
                                            clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.log.info(f"controller ready: {self.rate:g} Hz, {self.core.describe()}")

    def publish_diagnostics(self):
        st = self.stats
        now = time.monotonic()
        t0, n0 = self._mark
        st["rate"] = (st["samples"] - n0) / max(now - t0, 1e-9)
        self._mark = (now, st["samples"])
        core = self.core
        with core.lock:
            state, lev, radius, t = core.state, core.monitor.levitated, core.monitor.last_radius, core.last_t
        silent = None if st["last_sample_wall"] is None else now - st["last_sample_wall"]
        counts, clash = diagnostics.publisher_clash(self.node, (self.inbox.sub.topic_name, self.pub.topic_name))
        if clash:
            level, message = diagnostics.ERROR, clash
        elif st["rate_mismatch"]:
            level, message = diagnostics.WARN, st["rate_mismatch"]
        elif st["refused"]:
            level, message = diagnostics.WARN, f"{st['refused']} sensor samples refused: {st['last_refusal']}"
        elif silent is None:
            level, message = diagnostics.WARN, "no sensor samples yet"
        elif silent > 2.0:
            level, message = diagnostics.WARN, f"no sensor samples for {silent:.1f} s"
        else:
            level, message = diagnostics.OK, f"power {state}, {'levitated' if lev else 'not levitated'}"
        values = dict(power=state, levitated=lev, orbit_radius_um=radius * 1e6 if not math.isnan(radius) else "n/a",
                      sim_time_s=t, samples=st["samples"], samples_per_wall_s=st["rate"],
                      duplicate_samples=st["duplicates"], refused_samples=st["refused"],
                      last_refusal=st["last_refusal"], sessions=st["sessions"], controller=core.describe(),
                      seconds_since_last_sample="n/a" if silent is None else silent,
                      **{f"publishers_{t.rsplit('/', 1)[-1]}": n for t, n in counts.items()})
        ns = 0 if math.isnan(t) else int(round(t * 1e9))
        stamp = Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)
        status = diagnostics.status("amb/controller_node: loop", level, message, values)
        self.diag_pub.publish(diagnostics.array(stamp, [status]))

    def close(self) -> None:
        """Before the node goes (amb_ros.runner): stop serving fail/restore."""
        self.services.close()

    def handle(self, data) -> list | None:
        """One message taken from ``sensor_voltage``: the reply to publish, or None (a refused
        sample whose k is unreadable, or nothing to repeat yet). A repeated k gets the same reply;
        a k lower than the last one starts a new plant session (the controller resets)."""
        core = self.core
        st = self.stats
        st["last_sample_wall"] = time.monotonic()
        try:
            k, t, volts = lockstep.check_sensor(data)
        except lockstep.BadMessage as exc:
            st["refused"] += 1
            st["last_refusal"] = str(exc)
            if st["refused"] <= 5:
                self.log.warn(f"refused sensor sample: {exc}")
            kk = lockstep.sample_index_of(data)
            if kk is not None and self.last_reply is not None:
                reply = list(self.last_reply)
                reply[0] = float(kk)
                return reply
            return None
        with core.lock:
            if self.last_reply is not None and k == int(self.last_reply[0]) and core.last_k == k:
                st["duplicates"] += 1
                reply = self.last_reply
            else:
                if core.last_k is not None and k < core.last_k:
                    st["sessions"] += 1
                    self.log.info(f"sample index went back ({core.last_k} -> {k}): new plant session, "
                                  f"controller reset")
                    core.new_session()
                    self._last_t = None
                current, zeta = core.step(k, t, volts)
                reply = [float(k), t, *current.tolist(), *zeta.tolist()]
                self.last_reply = reply
                st["samples"] += 1
        last_t = self._last_t
        if last_t is not None and not st["rate_mismatch"]:
            ts = 1.0 / self.rate
            dt = t - last_t
            if dt > 0 and abs(dt - ts) > 1e-3 * ts and k > 0:
                st["rate_mismatch"] = (f"plant samples every {dt * 1e6:.3f} us, controller configured for "
                                       f"{ts * 1e6:.3f} us (sample_rate_hz = {self.rate:g})")
                self.log.warn(st["rate_mismatch"])
        self._last_t = t
        return reply

    def run(self) -> int:
        inbox = self.inbox
        pub = self.pub
        msg_out = Float64MultiArray()
        while not self.stop_requested:
            msg = inbox.take(0.2)
            if msg is None:
                continue
            reply = self.handle(msg.data)
            if reply is not None:
                msg_out.data = reply
                pub.publish(msg_out)
        return 0


def main(argv=None) -> int:
    sys.exit(run_node("controller_node", ControllerNode, argv))


if __name__ == "__main__":
    main()

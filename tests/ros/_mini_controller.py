"""A minimal third-party controller for the hardware-in-the-loop contract, written from the
contract alone (docs/bench.md, "The hardware-in-the-loop contract"): it does not use controller_node, amb_control or sim_node code.

Per axis: e = 2.5 V - v, a PID in plain floats (backward-Euler integral, filtered derivative),
amplifier 0.4 A/V, saturation 1 A. Replies [k, t, i_x1, i_y1, i_x2, i_y2, 1, 1, 1, 1] for each
sample k, once (a repeated k gets the same reply). ``misbehave(k)`` may return a replacement
payload (a list) or the string 'silent' to drop the reply, for the fault tests.
"""
from __future__ import annotations

import math


class MiniController:
    def __init__(self, node, sample_time, kp=2.3, ki=10.0, kd=1.4e-3, tau=7e-5, gain=0.4, limit=1.0,
                 misbehave=None):
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from std_msgs.msg import Float64MultiArray

        qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        self.Msg = Float64MultiArray
        self.pub = node.create_publisher(Float64MultiArray, "control_current", qos)
        self.sub = node.create_subscription(Float64MultiArray, "sensor_voltage", self.on_sample, qos)
        self.ts, self.kp, self.ki, self.kd, self.tau, self.gain, self.limit = (sample_time, kp, ki, kd, tau,
                                                                               gain, limit)
        self.integral = [0.0] * 4
        self.deriv = [0.0] * 4
        self.prev = None
        self.last = None
        self.misbehave = misbehave
        self.answered = 0

    def on_sample(self, msg):
        k, t = msg.data[0], msg.data[1]
        volts = list(msg.data[2:6])
        if self.last is not None and self.last[0] == k:
            self._send(self.last, k)
            return
        e = [2.5 - v for v in volts]
        prev = self.prev or e
        out = []
        for j in range(4):
            self.integral[j] += self.ki * self.ts * e[j]
            self.deriv[j] = (self.tau * self.deriv[j] + self.kd * (e[j] - prev[j])) / (self.tau + self.ts)
            u = self.kp * e[j] + self.integral[j] + self.deriv[j]
            out.append(max(-self.limit, min(self.limit, self.gain * u)))
        self.prev = e
        self.last = [k, t] + out + [1.0, 1.0, 1.0, 1.0]
        self._send(self.last, k)

    def _send(self, payload, k):
        if self.misbehave is not None:
            replaced = self.misbehave(int(k))
            if replaced == "silent":
                return
            if replaced is not None:
                payload = replaced
        m = self.Msg()
        m.data = [float(x) if not isinstance(x, float) else x for x in payload]
        self.pub.publish(m)
        self.answered += 1


NAN = math.nan

"""sim_node's excitation port: the loop's injection points driven over standard ROS interfaces.

* **Command**: the string parameter ``excitation`` of sim_node (rcl_interfaces SetParameters, i.e.
  ``ros2 param set /amb/sim_node excitation "{signal: multisine, channel: x1, amplitude: 0.05,
  f_min_hz: 10, f_max_hz: 5000, resolution_hz: 10, periods: 3}"``): a YAML/JSON mapping as
  :func:`amb_plant.excitation.parse_request` takes it. A bad request, or one whose amplitude could
  move the rotor onto the catcher bearings (:func:`amb_plant.excitation.check_amplitude`), is
  refused with the one-line reason (the parameter keeps its old value, the plant keeps running);
  an accepted one starts at the next control sample; ``""`` stops a running one.
* **Events** on ``/amb/events``: ``excitation_start`` (detail: ``k0=<sample> <description>``) and
  ``excitation_end`` (``k=<first sample without it>``).
* **Data**: ``truth/excitation`` (std_msgs/Float64MultiArray, reliable, keep last 200): batches of
  the excited samples, columns :data:`EXCITATION_COLUMNS` -- t = k Ts (s), k, the volts added to
  each probe channel (V) and the disturbance force at each AMB plane (N). The volts after the
  injection point are those published on ``sensor_voltage`` and in ``truth/loop``.
"""
from __future__ import annotations

import numpy as np
import yaml
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from amb_plant.excitation import ExcitationError, Injection, check_amplitude, parse_request
from amb_ros.rosparams import Spec, StartupError, install_set_callback

EXCITATION_TOPIC = "truth/excitation"
EXCITATION_COLUMNS = ("t", "k", "e_x1", "e_y1", "e_x2", "e_y2", "f_x1", "f_y1", "f_x2", "f_y2")


def excitation_spec() -> Spec:
    return Spec("excitation", str, "", "", "excitation request (YAML/JSON mapping: signal sine | stepped_sine | "
                "multisine | chirp, point probe | force, channel x1 | y1 | x2 | y2, amplitude V or N, ...); "
                "'' = none / stop")


class ExcitationPort:
    """Declares ``excitation`` on ``node``, checks requests, runs them sample by sample, publishes them."""

    def __init__(self, node, params, sample_time, batch, qos, event, orbit_radius):
        self.params = params
        self.ts = sample_time
        self.event = event
        self.orbit_radius = orbit_radius           # callable: recent probe-plane orbit radius (m)
        self.log = node.get_logger()
        self.injection = Injection()
        self.pending = None                        # ("start", Excitation) | ("stop", None)
        self.busy = False                          # an excitation runs or waits (checked every sample)
        self._zero = False                         # the end's sample: reset the force once
        self.rows = np.zeros((batch, len(EXCITATION_COLUMNS)))
        self.n = 0
        self.msg = Float64MultiArray()
        self.msg.layout.dim = [MultiArrayDimension(label="samples", size=batch, stride=batch * len(EXCITATION_COLUMNS)),
                               MultiArrayDimension(label=",".join(EXCITATION_COLUMNS), size=len(EXCITATION_COLUMNS),
                                                   stride=len(EXCITATION_COLUMNS))]
        self.pub = node.create_publisher(Float64MultiArray, EXCITATION_TOPIC, qos)
        spec = excitation_spec()
        text = node.declare_parameter(spec.name, spec.default, spec.descriptor()).value or ""
        self._checked = {}
        if text.strip():            # a request in the parameters file: checked like one set at run time
            try:
                self.pending = ("start", self.parse(text))
            except ExcitationError as exc:
                raise StartupError(f"parameter 'excitation': {exc}") from None
            self.busy = True
        install_set_callback(node, [spec], self._apply, self._check)

    # ---- parameter ------------------------------------------------------------------------------
    def parse(self, text: str):
        """The Excitation of a request text, or None for ''; raises ExcitationError."""
        if not text.strip():
            return None
        try:
            tree = yaml.safe_load(text)
        except yaml.YAMLError as exc:
            raise ExcitationError(f"excitation: request is not valid YAML/JSON: {str(exc).splitlines()[0]}") from None
        ex = parse_request(tree, self.ts)
        _, note = check_amplitude(ex.point, ex.amplitude, self.params, self.orbit_radius(), reduce=False)
        if note:
            self.log.warn(note)
        return ex

    def _check(self, proposed: dict):
        text = proposed.get("excitation")
        if text is None:
            return None
        try:
            self._checked[text] = self.parse(text)
        except ExcitationError as exc:
            return f"parameter 'excitation': {exc}"
        return None

    def _apply(self, changes: dict) -> None:
        text = changes.get("excitation")
        if text is None:
            return
        ex = self._checked.pop(text, None) if text.strip() else None
        self.pending = ("start", ex) if ex is not None else ("stop", None)
        self.busy = True

    # ---- the loop (main thread) -----------------------------------------------------------------
    def at(self, k: int):
        """(probe volts, forces) to add at sample k, or None (checked only while :attr:`busy`)."""
        if self.pending is not None:
            what, ex = self.pending
            self.pending = None
            if self.injection.active:
                self._end(k)
            if what == "start":
                self.injection.start(ex, k)
                self.event("excitation_start", k * self.ts, None, f"k0={k} {ex.describe()}")
                self.log.info(f"excitation from sample {k}: {ex.describe()}")
        got = self.injection.at(k) if self.injection.active else None
        if got is None:
            if self.injection.ended_at == k and self.injection.excitation is None and not self._zero:
                self._end(k)
            if self._zero:
                self._zero = False
                self.busy = self.pending is not None
                return [0.0] * 4, [0.0] * 4
            self.busy = self.pending is not None
            return None
        self.record(k, got)
        return got

    def _end(self, k):
        self.injection.stop(k)
        self.flush()
        self._zero = True
        self.event("excitation_end", k * self.ts, None, f"k={k}")

    def record(self, k, got):
        row = self.rows[self.n]
        row[0] = k * self.ts
        row[1] = k
        row[2:6] = got[0]
        row[6:10] = got[1]
        self.n += 1
        if self.n == len(self.rows):
            self.flush()

    def flush(self):
        if not self.n:
            return
        n = self.n
        self.msg.layout.dim[0].size = n
        self.msg.layout.dim[0].stride = n * len(EXCITATION_COLUMNS)
        self.msg.data = self.rows[:n].ravel().tolist()
        self.pub.publish(self.msg)
        self.n = 0

"""ROS face of :class:`~controller_node.controller_core.ControllerCore`, shared by both placements.

Declares the controller's parameters (gains changeable at run time, structural ones read-only)
and serves ``fail`` and ``restore`` (std_srvs/srv/Trigger, relative to the node's namespace).
``controller_node`` uses it around the hardware-in-the-loop path, ``sim_node`` around its
embedded placement: same parameters, same services, same answers.
"""
from __future__ import annotations

import math
from dataclasses import replace

from std_srvs.srv import Trigger

from amb_control import PidGains
from amb_control.lti import ControllerFileError, load_controller_file
from amb_ros.lockstep import FAIL_SERVICE, RESTORE_SERVICE
from amb_ros.rosparams import Spec, StartupError, declare, install_set_callback

from .controller_core import ControllerCore, LevitationCriteria
from .trigger_server import TriggerServer, Wait

#: ROS parameter -> PidGains field
GAIN_FIELDS = {
    "kp": "kp",
    "ki_per_s": "ki",
    "kd_s": "kd",
    "tau_d_s": "tau_d",
    "amplifier_gain_A_per_V": "amplifier_gain",
    "setpoint_V": "setpoint",
    "current_limit_A": "current_limit",
}
CRITERIA_FIELDS = {"levitated_fraction": "fraction", "levitated_window_s": "window", "levitated_settle": "settle"}
CONTROLLER_TYPES = ("pid", "transfer_function", "state_space")
#: gains of the built-in PID; a controller from a file refuses changes of these
PID_ONLY = ("kp", "ki_per_s", "kd_s", "tau_d_s", "amplifier_gain_A_per_V")


def controller_specs(params, with_rate: bool = True) -> list[Spec]:
    """Parameters of the controller, defaults from the physics file (the paper's values)."""
    c = params.controller
    specs = [
        Spec("controller_type", str, "pid", "", "control law: the paper's PID (kp ... below), or a "
             "transfer_function / state_space from controller_file (docs/qualification.md)",
             choices=CONTROLLER_TYPES, read_only=True),
        Spec("controller_file", str, "", "", "controller file (YAML: type, domain, discretisation, num/den or "
             "A/B/C/D, channels) for controller_type transfer_function or state_space", read_only=True),
        Spec("kp", float, c.kp, "V/V", "proportional gain Kp of G_c (eq. 3)", 0.0, 1e3),
        Spec("ki_per_s", float, c.ki, "1/s", "integral gain Ki of G_c (eq. 3)", 0.0, 1e6),
        Spec("kd_s", float, c.kd, "s", "derivative gain Kd of G_c (eq. 3)", 0.0, 1.0),
        Spec("tau_d_s", float, c.tau_d, "s", "derivative filter time constant tau_d (eq. 3)", 1e-9, 1.0),
        Spec("amplifier_gain_A_per_V", float, c.amplifier_gain, "A/V", "power amplifier gain G_a (eq. 1)",
             1e-9, 1e3),
        Spec("setpoint_V", float, c.setpoint, "V", "probe voltage of the centred rotor (eq. 1: 2.5 V)", -10.0, 10.0),
        Spec("current_limit_A", float, c.current_limit, "A", "amplifier saturation |i_c| <= limit; "
             "at most bias_current_A", 1e-9, 100.0),
        Spec("bias_current_A", float, params.amb.bias_current, "A", "bias current I0 of the differential "
             "coils (a control current beyond it would reverse a coil current)", 0.0, 50.0, read_only=True),
        Spec("immediate_cut", bool, False, "", "fail cuts the power at the next sample instead of at the next "
             "pass of the lowest orbit point (the paper's trigger)"),
        Spec("fail_timeout_s", float, 10.0, "s, wall clock", "how long fail waits for the cut before "
             "answering", 1e-3, 600.0),
        Spec("restore_timeout_s", float, 60.0, "s, wall clock", "how long restore waits for levitation "
             "before answering failure", 1e-3, 3600.0),
        Spec("levitated_fraction", float, 0.3, "1, of the catcher clearance", "levitated: orbit radius "
             "at both probe planes below this share of the radial clearance", 0.01, 1.0),
        Spec("levitated_window_s", float, 0.02, "s, sim time", "levitated: window over which the orbit is "
             "judged (two halves compared for settling)", 1e-4, 1.0),
        Spec("levitated_settle", float, 0.05, "1, of the catcher clearance", "levitated: peak radii of the "
             "two half windows differ by less than this share of the clearance", 1e-3, 1.0),
        Spec("auto_fail_at_s", float, 0.0, "s, sim time", "scripted fail: request the cut when sim time "
             "reaches this (0 = only by the fail service); for sweeps and benchmarks", 0.0, 1e6),
        Spec("integral_preload", bool, True, "", "pre-load the PID integrator with the current that carries "
             "the rotor's weight (at start and at restore)", read_only=True),
    ]
    if with_rate:
        specs.append(Spec("sample_rate_hz", float, c.sample_rate, "Hz", "controller sample rate (the plant's "
                          "sample rate must match); paper.yaml: 100 kHz = tau_d/7", 1e3, 1e6, read_only=True))
    return specs


def load_design(values: dict, sample_rate: float):
    """The file controller named by ``controller_type``/``controller_file`` (None for the PID).

    Raises StartupError with one line naming the file and the entry.
    """
    kind, path = values["controller_type"], values["controller_file"]
    if kind == "pid":
        if path:
            raise StartupError(f"parameter 'controller_file' = {path!r} is not accepted with controller_type "
                               f"'pid': set controller_type to transfer_function or state_space")
        return None
    if not path:
        raise StartupError(f"parameter 'controller_file' = '' is not accepted: controller_type {kind!r} needs "
                           f"a controller file")
    try:
        return load_controller_file(path, 1.0 / sample_rate, expected_type=kind)
    except ControllerFileError as exc:
        raise StartupError(str(exc)) from None


def _limit_check(values: dict, current: dict) -> str | None:
    limit = values.get("current_limit_A", current.get("current_limit_A"))
    bias = values.get("bias_current_A", current.get("bias_current_A"))
    if limit is not None and bias is not None and limit > bias:
        return (f"parameter 'current_limit_A' = {limit!r} is out of range: accepted (0, {bias:g}] A "
                f"(bias_current_A = {bias:g} A; a larger control current would reverse a coil current)")
    return None


class ControllerServices:
    """Declares the controller parameters on ``node``, builds the core, serves fail/restore."""

    def __init__(self, node, params, sample_rate: float | None = None):
        self.node = node
        specs = controller_specs(params, with_rate=sample_rate is None)
        self.values = declare(node, specs)
        reason = _limit_check(self.values, self.values)
        if reason:
            raise StartupError(reason)
        rate = self.values.get("sample_rate_hz", sample_rate)
        gains = replace(PidGains.from_params(params, rate), **{f: self.values[n] for n, f in GAIN_FIELDS.items()})
        try:
            gains = gains.validated()
        except ValueError as exc:
            raise StartupError(f"controller gains: {exc}") from None
        criteria = LevitationCriteria(params.radial_clearance,
                                      **{f: self.values[n] for n, f in CRITERIA_FIELDS.items()})
        design = load_design(self.values, rate)
        self.core = ControllerCore(params, immediate_cut=self.values["immediate_cut"], criteria=criteria,
                                   preload=self.values["integral_preload"], gains=gains, design=design)
        self.core.auto_fail_at = self.values["auto_fail_at_s"] or None
        log = node.get_logger()
        log.info(f"control law: {self.core.describe()}")
        if design is not None and design.unstable:
            log.warn(f"controller file {design.source}: {design.stability} (allowed; the loop may still be stable)")
        install_set_callback(node, specs, self._apply, self._check_change)
        # fail and restore wait seconds for the cut / levitation: served by a thread of their own
        # (TriggerServer), so pending calls never hold the executor that runs parameters and diagnostics
        self.server = TriggerServer(node, {FAIL_SERVICE: self._on_fail, RESTORE_SERVICE: self._on_restore})

    # ---- parameters -------------------------------------------------------------------
    def _check_change(self, proposed: dict) -> str | None:
        if self.core.design is not None:
            bad = [n for n in proposed if n in PID_ONLY]
            if bad:
                return (f"parameter '{bad[0]}' does not apply: controller_type is {self.core.design.kind} "
                        f"(file {self.core.design.source}); only setpoint_V and current_limit_A change")
        return _limit_check(proposed, self.values)

    def _apply(self, changes: dict) -> None:
        self.values.update(changes)
        core = self.core
        with core.lock:
            gains = {GAIN_FIELDS[n]: v for n, v in changes.items() if n in GAIN_FIELDS}
            if gains:
                core.set_gains(**gains)
            crit = {CRITERIA_FIELDS[n]: v for n, v in changes.items() if n in CRITERIA_FIELDS}
            if crit:
                core.set_criteria(**crit)
            if "auto_fail_at_s" in changes:
                core.auto_fail_at = changes["auto_fail_at_s"] or None
            if "immediate_cut" in changes:
                core.relay.immediate = bool(changes["immediate_cut"])
        self.node.get_logger().info("parameters changed: " + ", ".join(f"{k}={v!r}" for k, v in changes.items()))

    # ---- services (answered by TriggerServer's thread, never in the executor) ---------------
    def close(self) -> None:
        """Stop serving fail/restore (before the node is destroyed)."""
        self.server.close()

    def _locked(self, predicate):
        def check():
            with self.core.lock:
                return predicate()
        return check

    def _on_fail(self, request):
        core = self.core
        immediate = bool(self.values["immediate_cut"])
        with core.lock:
            answer = core.request_cut(immediate)
            state = core.state
            t_req = core.last_t
        how = "immediately (next sample)" if immediate else "at the next pass of the lowest orbit point"
        if answer == "already":
            if state == "cut":
                return Trigger.Response(success=False, message=(
                    f"already failed: power cut at t={core.relay.cut_time:.6f} s (sample {core.cut_k}); "
                    f"call restore to re-levitate"))
            return Trigger.Response(success=False,
                                    message="already failed: the cut is armed and waits for the lowest orbit point")
        self.node.get_logger().info(f"fail requested at t={t_req:.6f} s: cutting the power {how}")
        timeout = float(self.values["fail_timeout_s"])

        def finish(cut: bool) -> Trigger.Response:
            if not cut:
                return Trigger.Response(success=False, message=(
                    f"cut armed {how}, but it did not happen within {timeout:g} s (wall clock): no sensor "
                    f"samples arriving? It stays armed"))
            where = "immediate cut" if immediate else "lowest orbit point"
            with core.lock:
                message = (f"power cut at t={core.relay.cut_time:.6f} s (sample {core.cut_k}, {where}; "
                           f"requested at t={t_req:.6f} s)")
            self.node.get_logger().info(message)
            return Trigger.Response(success=True, message=message)
        return Wait(self._locked(lambda: core.state == "cut"), timeout, finish)

    def _on_restore(self, request):
        core = self.core
        with core.lock:
            # power on now if it is off; the answer waits for a sample after the call (a plant that
            # was killed, or one started again since, is not levitated by the samples of before)
            req = core.request_restore()
        if req.powered_on:
            self.node.get_logger().info(f"restore: power on at t={req.t:.6f} s, waiting for levitation")
        timeout = float(self.values["restore_timeout_s"])

        def finish(ok: bool) -> Trigger.Response:
            with core.lock:
                crit = core.monitor.criteria
                radius = core.monitor.last_radius
                since = core.monitor.since
                new_session = core.sessions != req.session
                seen = core.samples - req.samples
                last_k, last_t = core.last_k, core.last_t
            r = "n/a" if math.isnan(radius) else f"{radius * 1e6:.1f} um"
            if new_session:
                how = "power on from the start of a new plant session"
            elif req.powered_on:
                how = f"power restored at t={req.t:.6f} s"
            else:
                how = "power was on, orbit settling"
            if ok and req.was_levitated and not new_session:
                response = Trigger.Response(success=True, message=(
                    f"already levitated (power on; levitated since t={since:.6f} s, orbit radius {r})"))
            elif ok:
                response = Trigger.Response(success=True, message=(
                    f"levitated at t={since:.6f} s ({how}; orbit radius {r} <= {crit.fraction:g} x clearance "
                    f"{crit.clearance * 1e6:.0f} um, settled)"))
            else:
                if seen == 0:
                    loop = "no sensor sample since the request (no plant running?)"
                else:
                    loop = (f"{seen} sensor samples since the request, the last one sample {last_k} at "
                            f"t={last_t:.6f} s" + (" of a new plant session" if new_session else ""))
                if how.startswith("power was on"):
                    how = "power on"
                response = Trigger.Response(success=False, message=(
                    f"{how}, but the rotor was not levitated within {timeout:g} s (wall clock); orbit radius "
                    f"{r}; {loop}"))
            self.node.get_logger().info("restore: " + response.message)
            return response
        return Wait(self._locked(lambda: core.restore_done(req)), timeout, finish)

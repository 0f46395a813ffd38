"""amb-bench qualify: the qualification over the running bench, whatever controller answers on the loop.

The client never sees the controller: it drives sim_node's excitation port (the ``excitation``
parameter, rcl_interfaces/SetParameters) and reads what the plant published -- ``truth/loop``
(the volts after the injection point, V' = V + E, as sent on sensor_voltage; the held currents)
and ``truth/excitation`` (E) -- so controller_node, a controller of the user's on the HIL
topics, or sim_node's embedded placement are measured alike. Per axis, as amb-qualify does: a
multisine from the next sample on, G_s = V'/E on its lines (:func:`amb_plant.qualify.line_response`),
the running speed's harmonics included (the unbalance response, fitted before the first
excitation, is subtracted: :class:`UnbalanceResponse`), the amplitude halved while a coil's command
reaches the current limit, then a zoomed multisine around the peak between lines. The orbit is
graded from truth/loop before any excitation.

What the sweep depends on comes from the running bench, not from local files: the physics
(sim_node's ``physics_file``/``physics_overrides``: clearance, probe sensitivity, air gap), the
sample rate (``sample_rate_hz``) and the running speed (``truth/joint_states``, the rotor joint's
velocity, averaged over the orbit window): after a drop the rotor turns slower than paper.yaml's
200 Hz, and lines placed around the nominal speed would take the unbalance response as sensitivity.
The rotor must be levitated (``plant_state`` says the power is on; a bench whose power is cut is
refused: ``amb-bench restore`` first) and settled before the sweep: at least ``levitate_s`` of sim
time after its last power-on, as the embedded run levitates before measuring, and the centre of
the orbit (the per-revolution mean at each probe axis) steady within :data:`SETTLED_DRIFT_FRACTION`
of the clearance over :data:`SETTLED_REVOLUTIONS` revolutions and within
:data:`SETTLED_CENTRE_FRACTION` of the centre (the integrator has taken the weight again).
The restore test uses ``/amb/fail``
and ``/amb/restore``: power cut (at the lowest orbit point, controller_node's rule: one cut phase),
restored once the rotor has rubbed ``rub_s`` from its first catcher-bearing contact (as amb-qualify
does), its state at power-on reported from the plant's contact events.
A lift-off from rest needs a rotor that does not spin, which the graph cannot make: not done here.
"""
from __future__ import annotations

import json
import math
import os
import sys
import threading
import time
from pathlib import Path

import numpy as np
import rclpy
import yaml
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import GetParameters, SetParameters
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import parameter_value_to_python
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, String
from std_srvs.srv import Trigger

from amb_params import ParameterError, load_parameters
from amb_ros.rosparams import StartupError, load_physics
from amb_plant.excitation import AXES, ExcitationError, check_amplitude, parse_request
from amb_plant.qualify import (GUARD_FRACTION, MAX_FALL_S, NO_CONTACT_NOTE, SATURATION_RETRIES, ChannelResult,
                               QualifyOptions, QualifyResult, analyse_transient, grid_resolution, join_notes,
                               line_response, orbit_zone, repeatability_note, saturation_note, zoom_plan)
from amb_ros import lockstep

from .graph_client import hold_domain_lock
from .injection import EXCITATION_TOPIC


#: settled: the per-revolution orbit centre moves less than this share of the clearance from one
#: revolution to the next (the slow integrator mode after a restore: ~0.03 um per revolution)
SETTLED_DRIFT_FRACTION = 2e-5
#: ... and lies within this share of the clearance from the centre (the weight carried again)
SETTLED_CENTRE_FRACTION = 0.002
#: consecutive revolutions the centre must stay steady
SETTLED_REVOLUTIONS = 4


class HilError(RuntimeError):
    """The bench does not answer as the qualification needs (the message says what)."""


class BenchClient:
    """An rclpy node that records truth/loop, truth/excitation and events, and sets sim_node parameters."""

    def __init__(self, name="amb_qualify", domain_id=None):
        self.ctx = Context()
        rclpy.init(context=self.ctx, **({} if domain_id is None else {"domain_id": int(domain_id)}))
        self.node = Node(name, namespace=lockstep.NAMESPACE, context=self.ctx)
        self.executor = SingleThreadedExecutor(context=self.ctx)
        self.executor.add_node(self.node)
        self.lock = threading.Lock()
        self.loop: list[np.ndarray] = []
        self.excitation: list[np.ndarray] = []
        self.events: list[dict] = []
        self.node.create_subscription(Float64MultiArray, "truth/loop", lambda m: self._rows(m, self.loop),
                                      lockstep.TRUTH_QOS)
        self.node.create_subscription(Float64MultiArray, EXCITATION_TOPIC, lambda m: self._rows(m, self.excitation),
                                      lockstep.TRUTH_QOS)
        self.node.create_subscription(String, lockstep.EVENTS_TOPIC, self._event, lockstep.EVENTS_QOS)
        self.speeds: list[tuple[float, float]] = []       # (sim time s, rotor speed rad/s)
        self.plant_state: dict | None = None
        self.node.create_subscription(JointState, lockstep.JOINT_STATES_TOPIC, self._joints, lockstep.TRUTH_QOS)
        self.node.create_subscription(String, lockstep.PLANT_STATE_TOPIC, self._state, lockstep.PLANT_STATE_QOS)
        self._stop = False
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self):
        while not self._stop:
            try:
                self.executor.spin_once(timeout_sec=0.05)
            except Exception:          # shutting down
                if self._stop:
                    return
                raise

    def _rows(self, msg, into):
        d = msg.layout.dim
        rows = np.array(msg.data).reshape(int(d[0].size), int(d[1].size))
        with self.lock:
            into.append(rows)

    def _event(self, msg):
        try:
            e = json.loads(msg.data)
        except ValueError:
            return
        with self.lock:
            self.events.append(e)

    def _joints(self, msg):
        t = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
        with self.lock:
            self.speeds.append((t, float(msg.velocity[0])))

    def _state(self, msg):
        try:
            state = json.loads(msg.data)
        except ValueError:
            return
        with self.lock:
            self.plant_state = state

    # ---- queries ----------------------------------------------------------------------------
    def speed(self, t_from, t_to):
        """Rotor speeds (rad/s) the plant published for sim times in [t_from, t_to]."""
        with self.lock:
            return np.array([w for t, w in self.speeds if t_from <= t <= t_to])

    def loop_rows(self, k_from=0) -> np.ndarray:
        with self.lock:
            rows = np.concatenate(self.loop) if self.loop else np.zeros((0, 14))
        return rows[rows[:, 1] >= k_from]

    def excitation_rows(self, k_from=0) -> np.ndarray:
        with self.lock:
            rows = np.concatenate(self.excitation) if self.excitation else np.zeros((0, 10))
        return rows[rows[:, 1] >= k_from]

    def last_k(self) -> int:
        with self.lock:
            return int(self.loop[-1][-1, 1]) if self.loop else -1

    def find_event(self, kind, after_t=-math.inf):
        with self.lock:
            for e in self.events:
                if e.get("kind") == kind and e.get("t", -math.inf) >= after_t:
                    return e
        return None

    def wait(self, predicate, timeout, what):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            got = predicate()
            if got is not None and got is not False:
                return got
            time.sleep(0.02)
        raise HilError(f"timed out after {timeout:g} s (wall) waiting for {what}")

    # ---- services and parameters --------------------------------------------------------------
    def _call(self, srv_type, name, request, timeout):
        cli = self.node.create_client(srv_type, name)
        try:
            if not cli.wait_for_service(timeout_sec=timeout):
                raise HilError(f"service {name} not available within {timeout:g} s: is the bench up "
                               f"(same ROS_DOMAIN_ID)?")
            future = cli.call_async(request)
            deadline = time.monotonic() + timeout
            while not future.done():
                if time.monotonic() > deadline:
                    raise HilError(f"service {name} did not answer within {timeout:g} s")
                time.sleep(0.01)
            return future.result()
        finally:
            self.node.destroy_client(cli)

    def trigger(self, service, timeout=120.0):
        r = self._call(Trigger, service, Trigger.Request(), timeout)
        return r.success, r.message

    def set_excitation(self, text: str, timeout=30.0):
        """(successful, reason) of setting sim_node's ``excitation`` parameter."""
        req = SetParameters.Request(parameters=[Parameter(name="excitation", value=ParameterValue(
            type=ParameterType.PARAMETER_STRING, string_value=text))])
        r = self._call(SetParameters, "sim_node/set_parameters", req, timeout).results[0]
        return r.successful, r.reason

    def get_parameter(self, name, timeout=30.0):
        r = self._call(GetParameters, "sim_node/get_parameters", GetParameters.Request(names=[name]), timeout)
        return parameter_value_to_python(r.values[0])

    def close(self):
        self._stop = True
        self._thread.join(timeout=2.0)
        self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        rclpy.shutdown(context=self.ctx)


def _radius(v, params):
    d = v / params.probe.sensitivity - 0.5 * params.amb.air_gap
    return np.maximum(np.hypot(d[:, 0], d[:, 1]), np.hypot(d[:, 2], d[:, 3])), d


class UnbalanceResponse:
    """V'_u(t_k), the loop's response without excitation, fitted to the settled samples before the
    first excitation: a constant (the bias point) and the running speed's harmonics up to Nyquist,
    by least squares on each probe axis.

    The embedded qualification runs a reference from the same state (:class:`amb_plant.qualify.Reference`);
    the bench cannot be run twice from one state, but a levitated linear loop at constant speed
    answers the unbalance with a response periodic at the running speed, so its harmonics, fitted
    before and predicted at the excitation's samples, are subtracted from V' there: the running
    speed's harmonics are measured lines as in the embedded run, whatever the speed's ratio to the
    sample rate. ``residual_V``: the fit's RMS residual (what the model does not explain).
    """

    def __init__(self, rows: np.ndarray, speed_hz: float, sample_time: float):
        self.speed_hz = float(speed_hz)
        self.sample_time = float(sample_time)
        self.orders = np.arange(1, int(0.5 / (self.sample_time * self.speed_hz) - 1e-9) + 1) \
            if self.speed_hz > 1.0 else np.zeros(0, int)
        design = self._design(rows[:, 1])
        if design.shape[0] < design.shape[1]:
            raise HilError(f"{rows.shape[0]} settled samples cannot fit the unbalance response "
                           f"({design.shape[1]} terms)")
        self.coefficients, *_ = np.linalg.lstsq(design, rows[:, 2:6], rcond=None)
        self.residual_V = float(np.sqrt(np.mean((rows[:, 2:6] - design @ self.coefficients) ** 2)))

    def _design(self, k):
        phase = 2 * math.pi * self.speed_hz * self.sample_time * np.outer(np.asarray(k, float), self.orders)
        return np.hstack([np.ones((len(k), 1)), np.cos(phase), np.sin(phase)])

    def __call__(self, k) -> np.ndarray:
        """V'_u (len(k) x 4, V) at sample indices k."""
        return self._design(k) @ self.coefficients


class _Caught(Exception):
    """The rotor left the guard or touched a catcher bearing during an excitation."""


def run_excitation(client: BenchClient, params, request: dict, ts: float, timeout: float, log):
    """Send one multisine request and collect its samples: (excitation, k0, truth/loop rows, E rows)."""
    ex = parse_request(request, ts)
    n = ex.length
    axis = request["channel"]
    t_req = client.last_k() * ts
    ok, reason = client.set_excitation(json.dumps(request))
    if not ok:
        raise ExcitationError(reason)
    start = client.wait(lambda: client.find_event("excitation_start", t_req), timeout, "excitation_start")
    k0 = int(start["detail"].split()[0].removeprefix("k0="))
    guard = GUARD_FRACTION * params.radial_clearance
    deadline = time.monotonic() + timeout
    last_print = time.monotonic()
    while True:
        other = client.find_event("excitation_start", k0 * ts + 0.5 * ts)
        if other is not None and other is not start:
            raise HilError(f"{axis}: another excitation request replaced this one at t={other['t']:.6f} s (a second "
                           f"amb-bench qualify, or a client setting sim_node's excitation parameter): measure "
                           f"one at a time")
        rows = client.loop_rows(k0)
        if rows.shape[0]:
            r, _ = _radius(rows[:, 2:6], params)
            caught = client.find_event("contact", k0 * ts)
            if caught or np.max(r) > guard:
                client.set_excitation("")
                raise _Caught("a journal touched a catcher bearing (rotor caught)" if caught else
                              f"orbit radius passed {GUARD_FRACTION:g} x clearance ({guard * 1e6:.0f} um)")
        if rows.shape[0] >= n and client.excitation_rows(k0).shape[0] >= n:
            break
        if time.monotonic() > deadline:
            raise HilError(f"{axis}: the excitation of {n} samples did not complete within {timeout:g} s (wall)")
        if time.monotonic() - last_print > 5.0:
            last_print = time.monotonic()
            log(f"{axis}: {rows.shape[0]} of {n} samples")
        time.sleep(0.05)
    loop = rows[:n]
    exc = client.excitation_rows(k0)[:n]
    if not (np.array_equal(loop[:, 1], k0 + np.arange(n)) and np.array_equal(exc[:, 1], loop[:, 1])):
        raise HilError(f"{axis}: samples missing from truth/loop or truth/excitation between k = {k0} and {k0 + n}")
    return ex, k0, loop, exc


def excite_linear_hil(client, params, request, ts, timeout, log):
    """:func:`run_excitation`, the amplitude halved and the request sent again while a coil's command
    reaches the law's current limit (as :func:`amb_plant.qualify.excite_linear`: the clip makes the
    loop nonlinear). Returns (excitation, k0, loop rows, E rows, amplitude, samples, note)."""
    limit = params.controller.current_limit
    first = amplitude = float(request["amplitude"])
    samples = 0
    for attempt in range(SATURATION_RETRIES + 1):
        ex, k0, loop, exc = run_excitation(client, params, {**request, "amplitude": amplitude}, ts, timeout, log)
        samples += ex.length
        if float(np.max(np.abs(loop[:, 6:10]))) < limit * (1.0 - 1e-9):
            return ex, k0, loop, exc, amplitude, samples, saturation_note(first, amplitude, limit, False)
        if attempt < SATURATION_RETRIES:
            log(f"{request['channel']}: a coil's command reached the {limit:g} A limit at {amplitude:.4g} V: halving")
            amplitude *= 0.5
    return ex, k0, loop, exc, amplitude, samples, saturation_note(first, amplitude, limit, True)


def measure_channel_hil(client: BenchClient, params, axis, options, amplitude, unbalance: UnbalanceResponse, ts,
                        timeout, log) -> ChannelResult:
    """G_s of one axis over the bench: the grid multisine, then the zoom around its peak, as the
    embedded :func:`amb_plant.qualify.measure_channel` does, with V'_u subtracted from V'."""
    speed = unbalance.speed_hz
    resolution = grid_resolution(options.resolution_hz, speed if speed > 1.0 else 0.0)
    request = {"signal": "multisine", "point": "probe", "channel": axis, "amplitude": amplitude,
               "f_min_hz": options.f_min_hz, "f_max_hz": options.f_max_hz, "resolution_hz": resolution,
               "periods": options.settle_periods + options.periods}
    j = AXES.index(axis)

    def lines(ex, loop, exc, settle, periods, bins, lines_hz):
        seen = loop[:, 2 + j] - unbalance(loop[:, 1])[:, j]
        return line_response(ex.period, bins, lines_hz, exc[:, 2 + j], seen, settle, periods)

    try:
        ex, _, loop, exc, used, samples, note = excite_linear_hil(client, params, request, ts, timeout, log)
    except _Caught as why:
        return ChannelResult(axis, np.zeros(0), np.zeros(0, complex), np.zeros(0, complex), amplitude,
                             stable=False, reason=f"unstable during the {axis} measurement: {why}")
    f, gs, go, rep, _ = lines(ex, loop, exc, options.settle_periods, options.periods, ex.line_bins, ex.lines_hz)
    r, _ = _radius(loop[:, 2:6] - exc[:, 2:6], params)
    res = ChannelResult(axis, f, gs, go, used, max_radius_m=float(np.max(r)), repeatability=rep,
                        resolution_hz=1.0 / (ex.period * ts), speed_hz=speed, samples=samples, note=note)
    res.note = join_notes(res.note, repeatability_note(rep))
    if options.zoom and f.size >= 3:
        res.zoom_center_hz, n, bins = zoom_plan(f, gs, res.resolution_hz, ts)
        df = 1.0 / (n * ts)
        zoom = {**request, "amplitude": used, "f_min_hz": (bins[0] - 0.5) * df, "f_max_hz": (bins[-1] + 0.5) * df,
                "resolution_hz": df, "periods": max(1, options.settle_periods) + 1}
        try:
            zx, _, zloop, zexc, _, zsamples, znote = excite_linear_hil(client, params, zoom, ts, timeout, log)
        except _Caught as why:
            res.stable = False
            res.reason = f"unstable during the {axis} zoom around {res.zoom_center_hz:g} Hz: {why}"
            return res
        res.zoom_f_hz, res.zoom_g_s, res.zoom_g_o, _, _ = lines(zx, zloop, zexc, max(1, options.settle_periods),
                                                               1, zx.line_bins, zx.lines_hz)
        res.samples += zsamples
        res.note = join_notes(res.note, f"zoom: {znote}" if znote else "")
    return res


def bench_parameters(client: BenchClient):
    """The physics the bench's sim_node runs (its ``physics_file`` and ``physics_overrides``)."""
    values = {"physics_file": client.get_parameter("physics_file"),
              "physics_overrides": list(client.get_parameter("physics_overrides") or [])}
    try:
        return load_physics(values), values
    except StartupError as exc:
        raise HilError(f"the bench's physics ({values}) cannot be loaded here: {exc}") from None


def require_power_on(client: BenchClient, timeout: float) -> dict:
    """The plant's latched state; HilError when the amplifier power is off (a rotor not levitated)."""
    state = client.wait(lambda: client.plant_state, timeout, "the plant's state (plant_state)")
    if state.get("power") != "on":
        cut = state.get("last", {}).get(state.get("kind"), {})
        raise HilError(f"the rotor is not levitated: the amplifier power is off since t={cut.get('t', math.nan):.6f} s "
                       f"({state.get('kind')}); run amb-bench restore first")
    return state


def running_speed(client: BenchClient, t_from: float, t_to: float, timeout: float) -> float:
    """Mean rotor speed (Hz) the plant published over sim times [t_from, t_to]."""
    def got():
        w = client.speed(t_from, math.inf)
        return w if w.size and client.speed(t_to, math.inf).size else None
    client.wait(got, timeout, f"the rotor speed (truth/joint_states) up to t = {t_to:.4f} s")
    return float(np.mean(client.speed(t_from, t_to))) / (2 * math.pi)


def wait_settled(client: BenchClient, params, k_from: int, rev: int, ts: float, timeout: float):
    """First sample k after which the orbit centre is steady and centred (module docstring), from k_from on.

    Returns (k, drift m, offset m)."""
    c = params.radial_clearance
    need = (SETTLED_REVOLUTIONS + 1) * rev
    deadline = time.monotonic() + timeout
    k = k_from
    drift = offset = math.nan
    while True:
        rows = client.loop_rows(k)
        while rows.shape[0] >= need:
            _, d = _radius(rows[:need, 2:6], params)
            centres = d.reshape(SETTLED_REVOLUTIONS + 1, rev, 4).mean(axis=1)
            drift = float(np.max(np.abs(np.diff(centres, axis=0))))
            offset = float(np.max(np.abs(centres)))
            if drift <= SETTLED_DRIFT_FRACTION * c and offset <= SETTLED_CENTRE_FRACTION * c:
                return int(rows[need - 1, 1]) + 1, drift, offset
            rows = rows[rev:]
            k += rev
        if time.monotonic() > deadline:
            raise HilError(f"the levitated rotor did not settle within {timeout:g} s (wall): its orbit centre moves "
                           f"or sits off centre (last: drift {drift * 1e6:.2f} um per revolution, offset "
                           f"{offset * 1e6:.2f} um; settled: <= {SETTLED_DRIFT_FRACTION * c * 1e6:.2f} um and "
                           f"<= {SETTLED_CENTRE_FRACTION * c * 1e6:.2f} um)")
        time.sleep(0.1)


def hil_qualify(params=None, options: QualifyOptions | None = None, client: BenchClient | None = None,
                timeout=600.0, log=print) -> QualifyResult:
    """Qualify whatever controller closes the running bench's loop (see module docstring).

    ``params``: what the caller believes the bench runs; the bench's own physics are used (a
    difference is logged)."""
    options = options or QualifyOptions(liftoff=False)
    own = client is None
    client = client or BenchClient()
    t_wall = time.perf_counter()
    try:
        rate = float(client.get_parameter("sample_rate_hz"))
        placement = client.get_parameter("controller_placement")
        ts = 1.0 / rate
        options.validated(ts)
        bench, source = bench_parameters(client)
        if params is not None and params.raw != bench.raw:
            log(f"the bench runs its own physics (physics_file {source['physics_file'] or 'paper.yaml'!r}, "
                f"overrides {source['physics_overrides']}): the local --params/--set are not used")
        params = bench
        if options.amplitude_V is not None:
            check_amplitude("probe", options.amplitude_V, params, 0.0)
        require_power_on(client, timeout)
        ok, message = client.trigger("restore", timeout)
        if not ok:
            raise HilError(f"the rotor is not levitated: {message}")
        state = require_power_on(client, timeout)
        log(f"bench levitated ({message}); placement {placement}, {rate:g} Hz")
        powered = state.get("last", {}).get("restore") or state.get("session") or {"t": 0.0}
        k_on = int(math.ceil(float(powered.get("t", 0.0)) / ts - 1e-9))
        k_min = max(client.last_k() + 1, k_on + int(round(options.levitate_s / ts)))
        t_probe = (max(client.last_k(), k_on) + 1) * ts
        speed_hz = running_speed(client, t_probe, t_probe + 0.005, timeout)
        rev = max(1, int(round(rate / speed_hz))) if speed_hz > 1.0 else max(1, int(round(0.005 * rate)))
        k_settled, drift, offset = wait_settled(client, params, k_min, rev, ts, timeout)
        log(f"settled from t = {k_settled * ts:.4f} s ({(k_settled - k_on) * ts * 1e3:.0f} ms after power-on): "
            f"orbit centre within {offset * 1e6:.2f} um, drift {drift * 1e6:.3f} um per revolution")
        c = params.radial_clearance
        result = QualifyResult(f"the controller on the bench's loop (sim_node placement: {placement})", params, options,
                               clearance_m=c, stability="unknown (measured over the loop)")
        k_start = max(k_settled, client.last_k() + 1)
        n_orb = max(1, int(round(options.orbit_s / ts)))
        rows = client.wait(lambda: (lambda r: r if r.shape[0] >= n_orb else None)(client.loop_rows(k_start)),
                           timeout, "the levitated orbit's samples")[:n_orb]
        speed_hz = running_speed(client, k_start * ts, (k_start + n_orb - 1) * ts, timeout)
        r, d = _radius(rows[:, 2:6], params)
        radius = float(np.max(r))
        result.orbit_xy = d
        result.orbit = {"radius_m": radius, "fraction_of_clearance": radius / c, "zone": orbit_zone(radius, c),
                        "speed_hz": speed_hz, "window_s": options.orbit_s}
        log(f"levitated orbit at {speed_hz:.4f} Hz (measured): {radius * 1e6:.1f} um = {radius / c:.3f} x clearance, "
            f"zone {result.orbit['zone']}")
        amplitude, note = check_amplitude("probe", options.amplitude_V, params, radius)
        if note:
            result.notes.append(note)
            log(note)
        settled_rows = client.loop_rows(k_settled)
        unbalance = UnbalanceResponse(settled_rows, speed_hz, ts)
        log(f"unbalance response fitted on {settled_rows.shape[0]} settled samples ({unbalance.orders.size} "
            f"harmonics of {speed_hz:.4f} Hz): residual {unbalance.residual_V * 1e6:.3g} uV RMS")
        for axis in options.channels:
            w0 = time.perf_counter()
            res = measure_channel_hil(client, params, axis, options, amplitude, unbalance, ts, timeout, log)
            res.wall_s = time.perf_counter() - w0
            result.sensitivity[axis] = res
            result.samples += res.samples
            if res.note:
                log(f"{axis}: {res.note}")
            if res.stable and 0 < res.amplitude_V < amplitude:
                amplitude = res.amplitude_V         # the next axes start where this one stopped saturating
            log(f"{axis}: {res.describe_peak()}" if res.stable else f"{axis}: zone D: {res.reason}")
            if not res.stable:
                ok, message = client.trigger("restore", timeout)
                if not ok:
                    log(f"the rotor did not levitate again: {message}; stopping")
                    break
        if options.restore:
            result.transients.append(_restore_hil(client, params, options, ts, timeout, log))
        result.wall_s = time.perf_counter() - t_wall
        return result
    except KeyboardInterrupt:
        client.set_excitation("")          # stop the multisine at once (it would run its periods out)
        raise
    finally:
        if own:
            client.close()


def _restore_hil(client, params, options, ts, timeout, log):
    ok, message = client.trigger("fail", timeout)
    if not ok:
        raise HilError(f"fail refused: {message}")
    t_cut = float(message.split("t=")[1].split()[0])
    touched = _wait_for_contact(client, t_cut, ts, timeout)
    t_contact = t_cut + MAX_FALL_S if touched is None else float(touched["t"])
    k_on = int(math.ceil((t_contact + (0.0 if touched is None else options.rub_s)) / ts))
    client.wait(lambda: client.last_k() >= k_on, timeout, "the restore instant")
    if touched is not None:      # then the next impact (a bouncing rotor is in flight between them)
        k_give_up = k_on + int(math.ceil(MAX_FALL_S / ts))
        client.wait(lambda: client.find_event("contact", k_on * ts) or client.last_k() >= k_give_up, timeout,
                    "the next catcher-bearing contact")
    ok, message = client.trigger("restore", timeout)
    log(f"restore: {message}")
    powered = client.wait(lambda: client.find_event("restore", t_cut), timeout, "the restore event")
    t_on = float(powered["t"])
    n = int(round(options.restore_s / ts))
    k_first = int(round(t_on / ts))
    rows = client.wait(lambda: (lambda r: r if r.shape[0] >= n else None)(client.loop_rows(k_first)), timeout,
                       "the samples after power-on")[:n]
    t = rows[:, 0] - t_on
    radius, _ = _radius(rows[:, 2:6], params)
    current = np.max(np.abs(rows[:, 6:10]), axis=1)
    with client.lock:
        events = [e for e in client.events if e.get("kind") in ("contact", "separation") and e.get("t", 0) >= t_cut]
    contact = np.zeros(n)
    state = {"left": False, "right": False}
    for e in events:
        if e["t"] < t_on:
            state[e["cb"]] = e["kind"] == "contact"
    ev = [e for e in events if e["t"] >= t_on]
    i = 0
    for j in range(n):
        while i < len(ev) and ev[i]["t"] <= rows[j, 0]:
            state[ev[i]["cb"]] = ev[i]["kind"] == "contact"
            i += 1
        contact[j] = state["left"] + state["right"]
    tr = analyse_transient("restore", params.amb.force_model, t, radius, current, contact, params.radial_clearance,
                           params.controller.current_limit, ts)
    tr.at_power_on = _state_at_power_on(events, t_cut, None if touched is None else t_contact, t_on,
                                        client.speed(t_on - 0.005, t_on))
    if touched is None:
        tr.note = join_notes(tr.note, NO_CONTACT_NOTE)
    return tr


def _wait_for_contact(client, t_cut, ts, timeout):
    """The first contact event after the cut, or None when the rotor has not touched within MAX_FALL_S."""
    k_give_up = int(math.ceil((t_cut + MAX_FALL_S) / ts))

    def seen():
        e = client.find_event("contact", t_cut)
        if e is not None:
            return e
        return False if client.last_k() < k_give_up else "none"
    got = client.wait(seen, timeout, "the falling rotor's first catcher-bearing contact")
    return None if got == "none" else got


def _state_at_power_on(events, t_cut, t_contact, t_on, speeds) -> dict:
    """The rotor's state when the power came back, from the plant's contact events (as the
    embedded restore reports it, :func:`amb_plant.qualify.restore_test`)."""
    state = {"left": False, "right": False}
    touching_s, last = 0.0, t_contact
    for e in events:
        if e["t"] > t_on:
            break
        if t_contact is not None and e["t"] >= t_contact and last is not None:
            if state["left"] or state["right"]:
                touching_s += e["t"] - last
            last = e["t"]
        state[e["cb"]] = e["kind"] == "contact"
    if t_contact is not None and (state["left"] or state["right"]):
        touching_s += t_on - last
    rub = 0.0 if t_contact is None else t_on - t_contact
    return {"power_off_s": t_on - t_cut, "first_contact_s": None if t_contact is None else t_contact - t_cut,
            "rub_s": rub, "contact_share_while_rubbing": touching_s / rub if rub > 0 else 0.0,
            "touching_at_power_on": dict(state),
            "rotor_speed_hz": float(np.mean(speeds)) / (2 * math.pi) if speeds.size else None}


# ---- amb-bench qualify ----------------------------------------------------------------------------
def cmd_qualify(args) -> int:
    try:
        overrides = {}
        for item in args.set or []:
            key, sep, value = item.partition("=")
            if not sep:
                raise ParameterError(f"--set {item!r} is not accepted: expected KEY=VALUE (paper.yaml keys)")
            overrides[key.strip()] = yaml.safe_load(value)
        params = load_parameters(args.params, overrides)
        options = QualifyOptions(channels=tuple(c.strip() for c in args.channels.split(",") if c.strip()),
                                 f_min_hz=args.f_min_hz, f_max_hz=args.f_max_hz, resolution_hz=args.resolution_hz,
                                 amplitude_V=args.amplitude, periods=args.periods, settle_periods=args.settle_periods,
                                 liftoff=False, restore=not args.no_restore, compare_magnet=False)
        options.validated(1.0 / params.controller.sample_rate)
    except (ParameterError, ExcitationError) as exc:
        print(f"amb-bench qualify: {exc}", file=sys.stderr)
        return 2

    def log(text):
        print(f"amb-bench qualify: {text}", file=sys.stderr, flush=True)
    domain = os.environ.get("ROS_DOMAIN_ID") or "0"
    if not hold_domain_lock(domain, "qualify"):
        print(f"amb-bench qualify: refused: another amb-bench qualify is measuring the bench on ROS_DOMAIN_ID={domain} "
              f"(their excitations would replace each other); wait for it to finish", file=sys.stderr)
        return 3
    try:
        result = hil_qualify(params, options, timeout=args.timeout, log=log)
    except KeyboardInterrupt:
        print("amb-bench qualify: interrupted: the excitation was stopped, the bench keeps running; nothing written",
              file=sys.stderr)
        return 130
    except ExcitationError as exc:
        print(f"amb-bench qualify: {exc}", file=sys.stderr)
        return 2
    except HilError as exc:
        print(f"amb-bench qualify: {exc}", file=sys.stderr)
        return 3
    print("HIL: zone " + result.zone + " (" + ", ".join(
        f"{a} {c.summary}" for a, c in result.sensitivity.items())
        + f"); orbit zone {result.orbit.get('zone')}; {result.wall_s:.1f} s wall")
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(result.as_json(), indent=1))
    if args.report:
        from amb_plant.qualify_report import write_report   # matplotlib only when a report is asked for
        print(f"report: {write_report([result], ['HIL'], args.report)}")
    return 0

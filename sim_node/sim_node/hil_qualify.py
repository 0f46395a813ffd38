"""amb-bench qualify: the qualification over the running bench, whatever controller answers on the loop.

The client never sees the controller: it drives sim_node's excitation port (the ``excitation``
parameter, rcl_interfaces/SetParameters) and reads what the plant published -- ``truth/loop``
(the volts after the injection point, V' = V + E, as sent on sensor_voltage; the held currents)
and ``truth/excitation`` (E) -- so controller_node, a controller of the user's on the HIL
topics, or sim_node's embedded placement are measured alike. Per axis: a multisine (as
amb-qualify's) from the next sample on, G_s = V'/E on its lines (:func:`amb_plant.qualify.estimate_lines`).
The orbit is graded from truth/loop before any excitation. The restore test uses ``/amb/fail``
and ``/amb/restore``: power cut at the lowest orbit point, restored ``restore_after_s`` later.
A lift-off from rest needs a rotor that does not spin, which the graph cannot make: not done here.
"""
from __future__ import annotations

import json
import math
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
from std_msgs.msg import Float64MultiArray, String
from std_srvs.srv import Trigger

from amb_params import ParameterError, load_parameters
from amb_plant.excitation import ExcitationError, check_amplitude, parse_request
from amb_plant.qualify import (GUARD_FRACTION, ChannelResult, QualifyOptions, QualifyResult, analyse_transient,
                               estimate_lines, orbit_zone)
from amb_ros import lockstep

from .injection import EXCITATION_TOPIC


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

    # ---- queries ----------------------------------------------------------------------------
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


def measure_channel_hil(client: BenchClient, params, axis, options, amplitude, avoid_hz, ts, timeout, log):
    resolution = options.resolution_hz
    if avoid_hz > 0:
        resolution = avoid_hz / max(1, round(avoid_hz / resolution))
    request = {"signal": "multisine", "point": "probe", "channel": axis, "amplitude": amplitude,
               "f_min_hz": options.f_min_hz, "f_max_hz": options.f_max_hz, "resolution_hz": resolution,
               "avoid_hz": avoid_hz, "periods": options.settle_periods + options.periods}
    ex = parse_request(request, ts)
    n = ex.length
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
        rows = client.loop_rows(k0)
        if rows.shape[0]:
            r, _ = _radius(rows[:, 2:6], params)
            caught = client.find_event("contact", k0 * ts)
            if caught or np.max(r) > guard:
                client.set_excitation("")
                why = ("a journal touched a catcher bearing (rotor caught)" if caught else
                       f"orbit radius passed {GUARD_FRACTION:g} x clearance ({guard * 1e6:.0f} um)")
                return ChannelResult(axis, np.zeros(0), np.zeros(0, complex), np.zeros(0, complex), amplitude,
                                     stable=False, reason=f"unstable during the {axis} measurement: {why}")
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
    j = ex.axis
    e = exc[:, 2 + j]
    seen = loop[:, 2 + j]
    f, gs, go, rep = estimate_lines(ex, e, seen, options.settle_periods, options.periods)
    r, _ = _radius(loop[:, 2:6] - exc[:, 2:6], params)
    return ChannelResult(axis, f, gs, go, amplitude, max_radius_m=float(np.max(r)), repeatability=rep)


def hil_qualify(params, options: QualifyOptions | None = None, client: BenchClient | None = None, timeout=600.0,
                log=print) -> QualifyResult:
    """Qualify whatever controller closes the running bench's loop (see module docstring)."""
    options = options or QualifyOptions(liftoff=False)
    own = client is None
    client = client or BenchClient()
    t_wall = time.perf_counter()
    try:
        rate = float(client.get_parameter("sample_rate_hz"))
        placement = client.get_parameter("controller_placement")
        ts = 1.0 / rate
        options.validated(ts)
        if options.amplitude_V is not None:
            check_amplitude("probe", options.amplitude_V, params, 0.0)
        ok, message = client.trigger("restore", timeout)
        if not ok:
            raise HilError(f"the rotor is not levitated: {message}")
        log(f"bench levitated ({message}); placement {placement}, {rate:g} Hz")
        c = params.radial_clearance
        result = QualifyResult(f"the controller on the bench's loop (sim_node placement: {placement})", params, options,
                               clearance_m=c, stability="unknown (measured over the loop)")
        k_start = client.last_k() + 1
        n_orb = max(1, int(round(options.orbit_s / ts)))
        rows = client.wait(lambda: (lambda r: r if r.shape[0] >= n_orb else None)(client.loop_rows(k_start)),
                           timeout, "the levitated orbit's samples")[:n_orb]
        r, d = _radius(rows[:, 2:6], params)
        radius = float(np.max(r))
        result.orbit_xy = d
        result.orbit = {"radius_m": radius, "fraction_of_clearance": radius / c, "zone": orbit_zone(radius, c),
                        "speed_hz": params.rotor.spin_speed / (2 * math.pi), "window_s": options.orbit_s}
        log(f"levitated orbit: {radius * 1e6:.1f} um = {radius / c:.3f} x clearance, zone {result.orbit['zone']}")
        amplitude, note = check_amplitude("probe", options.amplitude_V, params, radius)
        if note:
            result.notes.append(note)
            log(note)
        avoid = params.rotor.spin_speed / (2 * math.pi)
        for axis in options.channels:
            w0 = time.perf_counter()
            res = measure_channel_hil(client, params, axis, options, amplitude, avoid, ts, timeout, log)
            res.wall_s = time.perf_counter() - w0
            result.sensitivity[axis] = res
            result.samples += int(round((options.settle_periods + options.periods) / options.resolution_hz / ts))
            log(f"{axis}: zone {res.zone}" + (f", peak |G_s| = {res.peak:.3f} at {res.peak_hz:g} Hz" if res.stable
                                               else f": {res.reason}"))
            if not res.stable:
                ok, message = client.trigger("restore", timeout)
                if not ok:
                    log(f"the rotor did not levitate again: {message}; stopping")
                    break
        if options.restore:
            result.transients.append(_restore_hil(client, params, options, ts, timeout, log))
        result.wall_s = time.perf_counter() - t_wall
        return result
    finally:
        if own:
            client.close()


def _restore_hil(client, params, options, ts, timeout, log):
    ok, message = client.trigger("fail", timeout)
    if not ok:
        raise HilError(f"fail refused: {message}")
    t_cut = float(message.split("t=")[1].split()[0])
    k_on = int(round((t_cut + options.restore_after_s) / ts))
    client.wait(lambda: client.last_k() >= k_on, timeout, "the restore instant")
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
    return analyse_transient("restore", params.amb.force_model, t, radius, current, contact, params.radial_clearance,
                             params.controller.current_limit, ts)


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
    try:
        result = hil_qualify(params, options, timeout=args.timeout, log=log)
    except ExcitationError as exc:
        print(f"amb-bench qualify: {exc}", file=sys.stderr)
        return 2
    except HilError as exc:
        print(f"amb-bench qualify: {exc}", file=sys.stderr)
        return 3
    print("HIL: zone " + result.zone + " (" + ", ".join(
        f"{a} {'unstable' if not c.stable else format(c.peak, '.3f')}" for a, c in result.sensitivity.items())
        + f"); orbit zone {result.orbit.get('zone')}; {result.wall_s:.1f} s wall")
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(result.as_json(), indent=1))
    if args.report:
        from amb_plant.qualify_report import write_report   # matplotlib only when a report is asked for
        print(f"report: {write_report([result], ['HIL'], args.report)}")
    return 0

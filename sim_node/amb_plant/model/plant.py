"""The plant: state, inputs and contact modes around the compiled model and stepper.

:class:`Plant` is what a script, a notebook, ``amb-drop`` and the ROS ``sim_node`` drive::

    plant = Plant(load_parameters(), catcher="ddcb", seed=3)
    plant.set_input(control_currents, energised)      # zero-order hold
    plant.advance(plant.t + 20e-6)                    # integrate, handling contact events
    volts = plant.probe_voltages()

It owns the discrete part of the model: the contact mode of each catcher bearing (free, slip+,
slip-, stick), switched at the events the stepper locates (eqs. 14-16: onset, separation, slip
reversal, stick breakaway), and the log of those events.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..elements.amb import MagneticBearing
from ..elements.hertz import bearing_layer
from ..elements.laws import contact_potential
from ..integrate import stepper as S
from ..integrate.levitated import levitate_loop
from ..integrate.rosenbrock import integrate_rosw, race_block_indices
from ..integrate.tableaus import (EXPLICIT, METHOD_DOPRI5, METHOD_HYBRID, METHOD_ROS34PW2, explicit_pair, method_id,
                                  rosenbrock_w)
from . import layout as L
from .rhs import event_values

CATCHERS = ("ddcb", "sdcb")

#: Accepted steps a Rosenbrock-W matrix (the races' block Jacobian) is kept (also refreshed after a
#: rejection and at every advance call).
JACOBIAN_AGE_LIMIT = 10

#: Relaxation time of the stick constraint (s): a drift of the slip velocity in stick decays
#: with this time constant. Far below the contact times (~0.1 ms) it changes no physics.
STICK_RELAXATION_TIME = 2e-5


class PlantError(RuntimeError):
    """The integrator cannot proceed (step size underflow, non-finite state)."""

    def __init__(self, message, t):
        super().__init__(message)
        self.t = t


@dataclass(frozen=True)
class Event:
    """A located discrete event: time (s), kind, catcher bearing (0 left, 1 right, -1 none)."""

    t: float
    kind: str
    cb: int
    detail: str = ""


def pack_parameters(params, catcher: str) -> np.ndarray:
    """The compiled model's parameter vector (SI) for ``catcher`` 'ddcb' or 'sdcb'."""
    if catcher not in CATCHERS:
        raise ValueError(f"catcher = {catcher!r} is not accepted: choose ddcb or sdcb")
    r, c, cb, th = params.rotor, params.contact, params.cb, params.thermal
    magnet = MagneticBearing.from_params(params)
    v = np.zeros(L.N_PARAM)

    def put(name, value):
        v[getattr(L, "P_" + name.upper())] = value

    put("rotor_mass", r.mass)
    put("rotor_transverse_moi", r.transverse_moi)
    put("rotor_polar_moi", r.polar_moi)
    put("unbalance_eccentricity", r.unbalance_eccentricity)
    put("journal_radius", r.journal_radius)
    put("amb_offset", r.amb_offset)
    put("cb_offset", r.cb_offset)
    put("gravity_x", params.gravity.gx)
    put("gravity_y", params.gravity.gy)
    put("amb_k_x", magnet.k_x)
    put("amb_k_i", magnet.k_i)
    put("amb_nonlinear", 1.0 if magnet.force_model == "nonlinear" else 0.0)
    put("amb_pair_constant", magnet.pair_constant)
    put("amb_bias_current", magnet.bias_current)
    put("amb_air_gap", magnet.air_gap)
    put("amb_saturation_flux", magnet.saturation_flux_density)
    put("amb_flux_per_ampere_turn", magnet.flux_per_ampere_turn)
    put("amb_saturation_knee_exponent", magnet.saturation_knee_exponent)
    put("contact_stiffness", c.stiffness)
    put("contact_damping_factor", c.damping_factor)
    put("bore_radius", c.bore_radius)
    put("radial_clearance", params.radial_clearance)
    put("mu_dynamic", c.mu_dynamic)
    put("mu_static", c.mu_static)
    put("stick_relaxation_time", STICK_RELAXATION_TIME)
    put("inner_race_mass", cb.inner_race_mass)
    put("inner_race_moi", cb.inner_race_polar_moi)
    put("mid_race_mass", cb.intermediate_race_mass)
    put("mid_race_moi", cb.intermediate_race_polar_moi)
    for prefix, layer in (("ib", "inner_bearing"), ("ob", "outer_bearing")):
        b = cb[layer]
        hz = bearing_layer(params, layer)
        put(prefix + "_count", b.count)
        put(prefix + "_balls", b.balls)
        start = L.P_IB_DIRECTIONS if prefix == "ib" else L.P_OB_DIRECTIONS
        pitch = 2.0 * np.pi * np.arange(b.balls) / b.balls
        v[start:start + b.balls] = np.cos(pitch)
        v[start + L.MAX_BALLS:start + L.MAX_BALLS + b.balls] = np.sin(pitch)
        put(prefix + "_ball_diameter", b.ball_diameter)
        put(prefix + "_pitch_diameter", b.pitch_diameter)
        put(prefix + "_ball_mass", b.ball_mass)
        put(prefix + "_clearance", params.bearing_radial_clearance(layer))
        put(prefix + "_damping", b.damping)
        put(prefix + "_static_load_rating", b.static_load_rating)
        put(prefix + "_k_inner", hz.k_inner)
        put(prefix + "_k_outer", hz.k_outer)
        put(prefix + "_k_series", hz.k_series)
        put(prefix + "_compliance_inner", hz.k_inner ** (-2.0 / 3.0))
        put(prefix + "_compliance_outer", hz.k_outer ** (-2.0 / 3.0))
        put(prefix + "_f1", b.palmgren_f1)
        put(prefix + "_f0", b.palmgren_f0)
        put(prefix + "_viscosity_cst", b.viscosity * 1e6)   # Palmgren's unit, see laws.py
    put("drag_regularisation_speed", cb.drag_regularisation_speed)
    put("palmgren_load_is_ball_load", 1.0 if cb.palmgren_load == "ball_load" else 0.0)
    cp = th.specific_heat
    sdcb = catcher == "sdcb"
    put("heat_capacity_inner", cp * cb.inner_race_mass)
    put("heat_capacity_mid", cp * cb.intermediate_race_mass)
    # SDCB: the intermediate race is part of the housing
    put("heat_capacity_housing", cp * (th.housing_mass + (cb.intermediate_race_mass if sdcb else 0.0)))
    put("conductance_inner", th.inner_bearing_conductance)
    put("conductance_outer", th.outer_bearing_conductance)
    put("conductance_ambient", th.housing_to_ambient)
    put("rub_share", th.rub_heat_share_to_bearing)
    put("drag_share_inner", th.drag_heat_share_to_inner_race)
    put("single_decker", 1.0 if sdcb else 0.0)
    for name in ("rotor_mass", "rotor_transverse_moi", "rotor_polar_moi", "inner_race_mass", "inner_race_moi",
                 "mid_race_mass", "mid_race_moi", "drag_regularisation_speed", "heat_capacity_inner",
                 "heat_capacity_mid", "heat_capacity_housing"):
        put("inv_" + name, 1.0 / v[getattr(L, "P_" + name.upper())])
    return v


def state_scales(params) -> np.ndarray:
    """Per-component scales of the state; absolute tolerance = rtol * scale."""
    s = np.empty(L.N_STATE)
    clearance = params.radial_clearance
    speed = max(params.rotor.spin_speed, 1.0)
    s[[L.X, L.Y]] = clearance
    s[[L.TILT_X, L.TILT_Y]] = clearance / params.rotor.cb_offset
    s[[L.VX, L.VY]] = 1e-2
    s[[L.TILT_RATE_X, L.TILT_RATE_Y]] = 1e-2 / params.rotor.cb_offset
    s[L.SPIN_ANGLE] = 1.0
    s[L.SPIN_SPEED] = speed
    for k in range(L.N_CB):
        def i(off):
            return L.cb_index(k, off)
        for off in (L.CB_INNER_X, L.CB_INNER_Y, L.CB_MID_X, L.CB_MID_Y):
            s[i(off)] = clearance
        for off in (L.CB_INNER_VX, L.CB_INNER_VY, L.CB_MID_VX, L.CB_MID_VY):
            s[i(off)] = 1e-2
        for off in (L.CB_INNER_ANGLE, L.CB_MID_ANGLE, L.CB_CAGE_INNER, L.CB_CAGE_OUTER):
            s[i(off)] = 1.0
        s[i(L.CB_INNER_SPEED)] = speed
        s[i(L.CB_MID_SPEED)] = speed
        s[i(L.CB_RUB_HEAT)] = 1.0
        s[i(L.CB_BEARING_HEAT)] = 1.0
        for off in (L.CB_TEMP_INNER, L.CB_TEMP_MID, L.CB_TEMP_HOUSING):
            s[i(off)] = 1.0
    return s


#: State entries that are angles (rad): they grow by ~2 pi per turn (700 rad in a 0.5 s drop), so
#: their error is measured against the absolute scale alone (no part relative to max|y|).
ANGLE_STATES = (L.SPIN_ANGLE,) + tuple(
    L.cb_index(k, off) for k in range(L.N_CB)
    for off in (L.CB_INNER_ANGLE, L.CB_MID_ANGLE, L.CB_CAGE_INNER, L.CB_CAGE_OUTER))


def relative_tolerances(rtol: float) -> np.ndarray:
    """Per-component relative tolerance: ``rtol``, 0 for the angles (:data:`ANGLE_STATES`)."""
    r = np.full(L.N_STATE, float(rtol))
    r[list(ANGLE_STATES)] = 0.0
    return r


class Plant:
    """Rotor on two AMBs and two catcher bearings (see module docstring).

    Parameters
    ----------
    params : :class:`amb_params.Parameters`
    catcher : 'ddcb' (double-decker) or 'sdcb' (single-decker)
    seed : seeds the unknowns of the paper, the initial cage angles (uniform in a ball pitch)
    rtol : relative tolerance (default ``params.simulation.rtol``); atol = rtol * state scale,
        angles absolute only (:func:`relative_tolerances`)
    method : a name of :data:`amb_plant.integrate.tableaus.METHODS` (default
        ``params.simulation.method``)
    """

    def __init__(self, params, catcher: str = "ddcb", seed: int | None = 0, rtol: float | None = None,
                 method: str | None = None):
        self.params = params
        self.catcher = catcher
        self.p = pack_parameters(params, catcher)
        self.rtol = float(params.simulation.rtol if rtol is None else rtol)
        if not (1e-13 <= self.rtol <= 1e-2):
            raise ValueError(f"rtol = {self.rtol!r} is out of range: accepted [1e-13, 1e-2]")
        self.atol = self.rtol * state_scales(params)
        self.rtol_vector = relative_tolerances(self.rtol)
        self.method = (method or params.simulation.method).upper()
        mid = method_id(self.method)
        # the explicit pair (DOPRI5 in the hybrid) and the Rosenbrock-W method, as each applies
        self._pair = explicit_pair(mid if mid in EXPLICIT else METHOD_DOPRI5)
        self._rosw = rosenbrock_w(METHOD_ROS34PW2) if mid in (METHOD_ROS34PW2, METHOD_HYBRID) else None
        self._method_id = mid
        self._block = race_block_indices()
        self._delta = 1e-7 * state_scales(params)
        self._h_other = None         # hybrid: the step size of the method not in use
        self._using_rosw = False
        self.y = np.zeros(L.N_STATE)
        self.t = 0.0
        self.h = 1e-6
        self.h_max = 1e-3
        self.mode = np.zeros(L.N_CB, dtype=np.int64)
        self.u = np.zeros(L.N_INPUT)
        self._f0 = np.zeros(L.N_STATE)
        self._aux0 = np.zeros(L.N_AUX)
        self._fsal = False
        self.stats = np.zeros(S.N_STATS, dtype=np.int64)
        self.events: list[Event] = []
        #: step trace (diagnostics): rows of ``stepper.TRACE_WIDTH``, filled while there is room
        self.trace = np.zeros((0, S.TRACE_WIDTH))
        self.max_steps_per_call = 50_000_000
        rng = np.random.default_rng(seed)
        self.seed = seed
        for k in range(L.N_CB):
            self.y[L.cb_index(k, L.CB_CAGE_INNER)] = rng.uniform(0, 2 * math.pi / params.cb.inner_bearing.balls)
            self.y[L.cb_index(k, L.CB_CAGE_OUTER)] = rng.uniform(0, 2 * math.pi / params.cb.outer_bearing.balls)
        self._rng = rng

    # ---- inputs ------------------------------------------------------------------------
    def set_input(self, control_current, energised) -> None:
        """Hold AMB control currents i_c (A, x1 y1 x2 y2) and power switches zeta (0/1)."""
        cur = np.asarray(control_current, dtype=float)
        zeta = np.asarray(energised, dtype=float)
        if cur.shape != (4,) or zeta.shape != (4,):
            raise ValueError("control_current and energised must have 4 entries (x1, y1, x2, y2)")
        if not (np.all(np.isfinite(cur)) and np.all(np.isfinite(zeta))):
            raise ValueError("control_current and energised must be finite")
        held_i = self.u[L.U_CURRENT:L.U_CURRENT + 4]
        held_zeta = self.u[L.U_ZETA:L.U_ZETA + 4]
        if np.array_equal(cur, held_i) and np.array_equal(zeta, held_zeta):
            return
        held_i[:] = cur
        held_zeta[:] = zeta
        self._fsal = False

    def set_disturbance_force(self, force) -> None:
        """Hold disturbance forces F_d (N, x1 y1 x2 y2) at the AMB planes (an excitation's input)."""
        f = np.asarray(force, dtype=float)
        if f.shape != (4,) or not np.all(np.isfinite(f)):
            raise ValueError("disturbance force must have 4 finite entries (x1, y1, x2, y2)")
        held = self.u[L.U_FORCE:L.U_FORCE + 4]
        if not np.array_equal(f, held):
            held[:] = f
            self._fsal = False

    def set_spin_speed(self, omega: float) -> None:
        self.y[L.SPIN_SPEED] = omega
        self._fsal = False

    def set_state(self, y) -> None:
        self.y[:] = y
        self._fsal = False

    # ---- integration -------------------------------------------------------------------
    def advance(self, t_end: float, recorder=None) -> None:
        """Integrate to ``t_end`` holding the inputs, switching contact modes at events.

        ``recorder`` (optional :class:`Recorder`) receives states on its output grid.
        Raises :class:`PlantError` when the integrator cannot proceed; the state then is the
        last good one, at ``self.t``.
        """
        if recorder is not None:
            out_dt, out_t, out_y = recorder.dt, recorder.buf_t, recorder.buf_y
        else:
            out_dt, out_next, out_n = 0.0, 0.0, 0
            out_t, out_y = _NO_T, _NO_Y
        while self.t < t_end:
            if recorder is not None:
                out_n, out_next = recorder.n, recorder.next_time
            status, t, h, ev, out_n, out_next = self._integrate(t_end, out_dt, out_next, out_t, out_y, out_n)
            self.t = t
            self.h = h
            self._fsal = status == S.STATUS_REACHED
            if recorder is not None:
                recorder.n = out_n
                recorder.next_time = out_next
            if status == S.STATUS_REACHED:
                break
            if status == S.STATUS_EVENT:
                if recorder is not None:
                    recorder.flush(self)     # rows so far belong to the old contact modes
                self._handle_event(ev)
            elif status == S.STATUS_OUTPUT_FULL:
                recorder.flush(self)
            else:
                raise PlantError(f"integration stopped at t = {self.t:.9f} s: {S.STATUS_TEXT[status]}"
                                 f" (h = {h:.3e} s)", self.t)
        if recorder is not None:
            recorder.flush(self)

    def _uses_rosw(self) -> bool:
        if self._method_id == METHOD_HYBRID:
            return bool(np.all(self.mode == L.MODE_FREE))
        return self._method_id == METHOD_ROS34PW2

    def _integrate(self, t_end, out_dt, out_next, out_t, out_y, out_n):
        """One call of the stepper that applies (the hybrid switches at contact-mode changes,
        each method keeping its own step size)."""
        rosw = self._uses_rosw()
        if rosw != self._using_rosw:
            if self._h_other is not None:
                self.h, self._h_other = self._h_other, self.h
            else:
                self._h_other = self.h
            self._using_rosw = rosw
        if rosw:
            m = self._rosw
            return integrate_rosw(
                self.t, t_end, self.y, self.h, self.p, self.u, self.mode, self.rtol_vector, self.atol, m.gamma,
                m.alpha, m.gammas, m.b, m.b_hat, m.order, self._block, self._delta, JACOBIAN_AGE_LIMIT, self._f0,
                self._aux0, self._fsal, self.h_max, out_dt, out_next, out_t, out_y, out_n, self.stats,
                self.max_steps_per_call, self.trace)
        m = self._pair
        return S.integrate(
            self.t, t_end, self.y, self.h, self.p, self.u, self.mode, self.rtol_vector, self.atol, m.c, m.a, m.e,
            m.e2, m.dense_kind, m.dense, m.extra_a, m.extra_c, m.extra_d, m.n_stages, m.order, self._f0,
            self._aux0, self._fsal, self.h_max, out_dt, out_next, out_t, out_y, out_n, self.stats,
            self.max_steps_per_call, self.trace)

    @property
    def compiled_loop_supported(self) -> bool:
        """The compiled embedded loop (:meth:`run_embedded_samples`) drives explicit pairs only."""
        return self._method_id in EXPLICIT

    def run_embedded_samples(self, k0, n_samples, sample_time, pid_coef, pid_state, probe_gain, probe_offset,
                             sensor_offset, zeta) -> None:
        """Control samples k0 .. k0 + n - 1 of the embedded loop compiled (integrate/levitated.py):
        ideal probes at z = -+``sensor_offset`` (gain V/m, offset m), the PID of
        ``amb_control.pid_compiled`` (``pid_state`` updated in place), power switches ``zeta``
        held. Events and stepper failures are handled as in :meth:`advance`. No recorder (a
        recorder's rows take the inputs at their flush, so the Python loop flushes every sample)."""
        if not self.compiled_loop_supported:
            raise ValueError(f"method = {self.method!r}: the compiled embedded loop runs the explicit pairs only")
        zeta = np.asarray(zeta, dtype=float)
        zs = slice(L.U_ZETA, L.U_ZETA + 4)
        if not np.array_equal(zeta, self.u[zs]):
            self.u[zs] = zeta
            self._fsal = False
        m = self._pair
        volts = np.empty(4)
        current = np.empty(4)
        k, end = int(k0), int(k0) + int(n_samples)
        while k < end:
            status, kk, t, h, ev, _, _, fsal = levitate_loop(
                k, end - k, sample_time, self.t, self.y, self.h, self.p, self.u, self.mode, self.rtol_vector,
                self.atol, m.c, m.a, m.e, m.e2, m.dense_kind, m.dense, m.extra_a, m.extra_c, m.extra_d, m.n_stages,
                m.order, self._f0, self._aux0, self._fsal, self.h_max, 0.0, 0.0, _NO_T, _NO_Y, 0, self.stats,
                self.max_steps_per_call, self.trace, pid_coef, pid_state, probe_gain, probe_offset, sensor_offset,
                volts, current)
            self.t, self.h, self._fsal = t, h, fsal
            if status == S.STATUS_REACHED:
                return
            if status == S.STATUS_EVENT:
                self._handle_event(ev)
            else:
                raise PlantError(f"integration stopped at t = {self.t:.9f} s: {S.STATUS_TEXT[status]}"
                                 f" (h = {h:.3e} s)", self.t)
            self.advance((kk + 1) * sample_time)      # the rest of sample kk, its command held
            k = kk + 1

    # ---- discrete part: contact modes ---------------------------------------------------
    def outputs(self) -> np.ndarray:
        """Auxiliary outputs (forces, powers, ...) at the current state, layout ``AUX_*``."""
        dydt = np.empty(L.N_STATE)
        aux = np.empty(L.N_AUX)
        S.evaluate(self.t, self.y, self.p, self.u, self.mode, dydt, aux)
        return aux

    def _stick_feasible(self, k: int) -> tuple[bool, float]:
        trial = self.mode.copy()
        trial[k] = L.MODE_STICK
        dydt = np.empty(L.N_STATE)
        aux = np.empty(L.N_AUX)
        S.evaluate(self.t, self.y, self.p, self.u, trial, dydt, aux)
        a = k * L.AUX_CB_SIZE
        lam = aux[a + L.AUX_STICK_FORCE]
        return abs(lam) <= self.p[L.P_MU_STATIC] * aux[a + L.AUX_NORMAL_FORCE], lam

    def _handle_event(self, ev: int) -> None:
        self._handle_event_once(ev)
        self._resolve_simultaneous(ev)

    def _handle_event_once(self, ev: int) -> None:
        k, kind = divmod(ev, 2)
        aux = self.outputs()
        a = k * L.AUX_CB_SIZE
        slip = aux[a + L.AUX_SLIP_VELOCITY]
        mode = self.mode[k]
        if kind == L.EVENT_CONTACT:
            if mode == L.MODE_FREE:
                self.mode[k] = L.MODE_SLIP_POS if slip >= 0.0 else L.MODE_SLIP_NEG
                self._log("contact", k, f"slip velocity {slip:+.4g} m/s")
            else:
                self.mode[k] = L.MODE_FREE
                self._log("separation", k)
        else:
            if mode in (L.MODE_SLIP_POS, L.MODE_SLIP_NEG):
                ok, lam = self._stick_feasible(k)
                if ok:
                    self.mode[k] = L.MODE_STICK
                    self._log("stick", k, f"friction {lam:+.4g} N")
                else:
                    self.mode[k] = -mode
                    self._log("slip_reversal", k)
            elif mode == L.MODE_STICK:
                lam = aux[a + L.AUX_STICK_FORCE]
                self.mode[k] = L.MODE_SLIP_POS if lam >= 0.0 else L.MODE_SLIP_NEG
                self._log("slip", k, f"friction needed {lam:+.4g} N > mu_s F_n")
        self._fsal = False

    def _resolve_simultaneous(self, handled: int) -> None:
        """Apply events that fell on the same instant as ``handled`` (e.g. both journals touching
        down together in a symmetric drop): their functions are already < 0, so the stepper,
        which looks for functions turning from >= 0 to < 0, would never report them. A function
        exactly at 0 is left armed: the stepper reports it if it turns negative."""
        g = np.empty(L.N_EVENT)
        done = {handled}
        for _ in range(2 * L.N_EVENT):
            aux = self.outputs()
            event_values(self.y, self.p, self.mode, aux, g)
            pending = [ev for ev in range(L.N_EVENT) if ev not in done and g[ev] < 0.0]
            if not pending:
                return
            ev = pending[0]
            done.add(ev)
            self._handle_event_once(ev)

    def _log(self, kind, cb, detail=""):
        self.events.append(Event(self.t, kind, cb, detail))

    # ---- observations -------------------------------------------------------------------
    def journal_position(self, z: float) -> tuple[float, float]:
        """Geometric centre of the rotor (its axis, m) at axial position z: x + z theta_y,
        y - z theta_x (the barycentre is e_r (cos theta_r, sin theta_r) off the axis, at z = 0)."""
        y = self.y
        return y[L.X] + z * y[L.TILT_Y], y[L.Y] - z * y[L.TILT_X]

    def amb_displacements(self) -> np.ndarray:
        """Rotor displacement at the AMB planes z = -l_a, +l_a: (x1, y1, x2, y2) (m)."""
        la = self.params.rotor.amb_offset
        x1, y1 = self.journal_position(-la)
        x2, y2 = self.journal_position(la)
        return np.array([x1, y1, x2, y2])

    def sensor_displacements(self) -> np.ndarray:
        """Displacement of the rotor's geometric centre at the probe planes z = -l_s, +l_s:
        (x1, y1, x2, y2) (m), what the probes measure (the surface, not the barycentre)."""
        ls = self.params.rotor.sensor_offset
        x1, y1 = self.journal_position(-ls)
        x2, y2 = self.journal_position(ls)
        return np.array([x1, y1, x2, y2])

    def mechanical_energy(self) -> float:
        """Kinetic energy of rotor and races plus the elastic energy of every contact (J).

        Used by the energy-conservation test (friction, damping, AMB and gravity off).
        """
        y, p = self.y, self.p
        m, jt, jz = p[L.P_ROTOR_MASS], p[L.P_ROTOR_TRANSVERSE_MOI], p[L.P_ROTOR_POLAR_MOI]
        e = 0.5 * m * (y[L.VX] ** 2 + y[L.VY] ** 2)
        e += 0.5 * jt * (y[L.TILT_RATE_X] ** 2 + y[L.TILT_RATE_Y] ** 2) + 0.5 * jz * y[L.SPIN_SPEED] ** 2
        sdcb = p[L.P_SINGLE_DECKER] > 0.5
        for k in range(L.N_CB):
            def s(off):
                return y[L.cb_index(k, off)]
            e += 0.5 * p[L.P_INNER_RACE_MASS] * (s(L.CB_INNER_VX) ** 2 + s(L.CB_INNER_VY) ** 2)
            e += 0.5 * p[L.P_INNER_RACE_MOI] * s(L.CB_INNER_SPEED) ** 2
            xo = yo = 0.0
            if not sdcb:
                e += 0.5 * p[L.P_MID_RACE_MASS] * (s(L.CB_MID_VX) ** 2 + s(L.CB_MID_VY) ** 2)
                e += 0.5 * p[L.P_MID_RACE_MOI] * s(L.CB_MID_SPEED) ** 2
                xo, yo = s(L.CB_MID_X), s(L.CB_MID_Y)
            z = -p[L.P_CB_OFFSET] if k == 0 else p[L.P_CB_OFFSET]
            xj, yj = self.journal_position(z)
            pen = math.hypot(xj - s(L.CB_INNER_X), yj - s(L.CB_INNER_Y)) - p[L.P_RADIAL_CLEARANCE]
            e += contact_potential(pen, p[L.P_CONTACT_STIFFNESS])
            e += p[L.P_IB_COUNT] * _layer_potential(s(L.CB_INNER_X) - xo, s(L.CB_INNER_Y) - yo,
                                                    s(L.CB_CAGE_INNER), p, "IB")
            if not sdcb:
                e += p[L.P_OB_COUNT] * _layer_potential(xo, yo, s(L.CB_CAGE_OUTER), p, "OB")
        return e


def _layer_potential(rx, ry, cage, p, prefix):
    """Elastic energy of a ball row without centrifugal load: sum K delta^2.5 / 2.5 (J)."""
    n = int(p[getattr(L, f"P_{prefix}_BALLS")])
    kser = p[getattr(L, f"P_{prefix}_K_SERIES")]
    clr = p[getattr(L, f"P_{prefix}_CLEARANCE")]
    psi = cage + 2 * np.pi * np.arange(n) / n
    d = rx * np.cos(psi) + ry * np.sin(psi) - clr
    d = d[d > 0]
    return float(np.sum(kser * d ** 2.5 / 2.5))


_NO_T = np.zeros(0)
_NO_Y = np.zeros((0, L.N_STATE))


class Recorder:
    """Collects the state on a fixed time grid (dense output) and, per flush, the outputs.

    ``rows`` afterwards: times ``t``, states ``y`` and auxiliary outputs ``aux`` (forces...).
    The contact modes of a row are those in force when it was written (modes change only at
    events, and a flush happens at the end of every advance).
    """

    def __init__(self, dt: float, start: float, capacity: int = 4096):
        self.dt = float(dt)
        self.next_time = float(start)
        self.buf_t = np.zeros(capacity)
        self.buf_y = np.zeros((capacity, L.N_STATE))
        self.n = 0
        self.t_chunks: list[np.ndarray] = []
        self.y_chunks: list[np.ndarray] = []
        self.aux_chunks: list[np.ndarray] = []
        self.mode_chunks: list[np.ndarray] = []

    def flush(self, plant: "Plant") -> None:
        if self.n == 0:
            return
        t = self.buf_t[: self.n].copy()
        y = self.buf_y[: self.n].copy()
        aux = np.empty((self.n, L.N_AUX))
        modes = np.repeat(plant.mode[None, :], self.n, axis=0)
        S.evaluate_batch(t, y, plant.p, plant.u, modes, aux)
        self.t_chunks.append(t)
        self.y_chunks.append(y)
        self.aux_chunks.append(aux)
        self.mode_chunks.append(modes)
        self.n = 0

    def arrays(self):
        """(t, y, aux) concatenated."""
        if not self.t_chunks:
            return np.zeros(0), np.zeros((0, L.N_STATE)), np.zeros((0, L.N_AUX))
        return (np.concatenate(self.t_chunks), np.concatenate(self.y_chunks),
                np.concatenate(self.aux_chunks))

"""Amplifier power relay and the paper's drop trigger (section 4).

"When the barycenter of rotor crosses the vertical axis at the lower point, the AMBs' power is
assumed to be cut off." What the controller has is the probe signal: the rotor centre seen by the
probes, the mean of the two probe planes (eq. 7 for the symmetric layout, l_s on both sides),
projected on the direction of gravity (docs/model.md §2: "lowest point" = furthest along gravity).

The lowest point is found on the synchronous component of that projection, not on raw samples:
:class:`~amb_control.synchronous.SynchronousFit` fits a constant + first harmonic over the last
revolution (running sums, constant work per sample) and measures the running speed from the
signal (starting from the nominal speed ``rotor.spin_speed_hz``). Armed by the fail request, the
relay opens at the first sample at or after the fitted lowest-point phase: latency 0 to one
sample (10 us, 0.72 deg of whirl at 200 Hz and 100 kHz). A 5 mV probe noise (0.18 um on the
projection) moves the fitted phase by ~0.05 deg; a local maximum over raw samples moved it by up
to half a revolution.

Reference point of the cut (``controller.cut_reference``):

* ``probe_centre`` — the lowest point of the centre the probes see, the rotor's geometric centre
  at the mass-centre station. It is the state of eq. 6 in this model and in the paper (the
  unbalance enters as an applied force m_r e_r w^2), so this is where the paper's simulation
  cut, although its text calls the state the barycentre.
* ``mass_centre`` — the lowest point of the barycentre b = g + e_r (cos theta_r, sin theta_r).
  The controller knows no rotor angle; it uses Newton's law on the barycentre instead: the only
  synchronous force on the rotor is the bearings', F = -(k + j w c) x (eq. 4), so
  m_r b'' = 2F gives B = 2 (k + j w c) X / (m_r w^2): the barycentre's orbit leads the probe
  centre's by arg(k + j w c), 41.2 deg (0.57 ms) at 200 Hz. k + j w c is evaluated from the
  controller's own discrete law at the measured running speed (:func:`bearing_dynamic_stiffness`).
  It holds for the levitated rotor (no contact force) in the cylindrical whirl that the static
  unbalance at the mass-centre plane drives (probe, AMB and mass-centre stations move alike);
  the simulated loop matches it to 0.003 deg (tests/physics/test_cut_trigger.py).
"""
from __future__ import annotations

import cmath
import math
from dataclasses import dataclass

import numpy as np
from amb_params.magnet import current_gain, displacement_stiffness

from .synchronous import SynchronousFit

#: Accepted values of ``controller.cut_reference`` (see the module docstring).
CUT_REFERENCES = ("probe_centre", "mass_centre")
#: Armed but the probe signal shows no synchronous whirl (no lock) for this many revolutions:
#: there is no lowest point to wait for, the relay cuts at the next sample and says why.
LOCK_PATIENCE_REVOLUTIONS = 2

# the two values of zeta, shared read-only arrays (one allocation fewer per sample)
_ON = np.ones(4)
_OFF = np.zeros(4)
_ON.flags.writeable = False
_OFF.flags.writeable = False


def lowest_point_projection(sensor_displacement, gravity_xy) -> float:
    """Distance (m) of the probe centre (mean of the two probe planes) along gravity
    ("down" = -(g_x, g_y) / |g|; the x axis without gravity)."""
    x1, y1, x2, y2 = (float(v) for v in sensor_displacement)
    xc = 0.5 * (x1 + x2)
    yc = 0.5 * (y1 + y2)
    gx, gy = gravity_xy
    norm = math.hypot(gx, gy)
    if norm == 0.0:
        return xc
    return -(gx * xc + gy * yc) / norm


@dataclass(frozen=True)
class BearingConstants:
    """What the trigger needs to know of the magnets and probes (SI): k_x (N/m) and k_i (N/A) of
    eq. 2, the probe gain G_s (V/m) of eq. 1."""

    k_x: float
    k_i: float
    probe_gain: float


def discrete_pid_response(gains, omega: float) -> complex:
    """Frequency response at w (rad/s) of the sampled controller, probe volts -> held current per
    volt of error: the Tustin PID of :mod:`amb_control.pid` at z = e^{j w Ts},

        G(z) = Kp + (Ki Ts / 2)(z + 1)/(z - 1) + b (z - 1)/(z - a),

    times the zero-order hold's fundamental e^{-j w Ts/2} sin(w Ts/2)/(w Ts/2). At 200 Hz and
    100 kHz it differs from eq. 3's G_c(jw) by 0.4 deg (the hold's half-sample lag)."""
    ts = gains.sample_time
    z = cmath.exp(1j * omega * ts)
    a = (2.0 * gains.tau_d - ts) / (2.0 * gains.tau_d + ts)
    b = 2.0 * gains.kd / (2.0 * gains.tau_d + ts)
    g = gains.kp + 0.5 * gains.ki * ts * (z + 1.0) / (z - 1.0) + b * (z - 1.0) / (z - a)
    half = 0.5 * omega * ts
    return g * cmath.exp(-1j * half) * (math.sin(half) / half if half else 1.0)


def bearing_dynamic_stiffness(gains, bearing: BearingConstants, omega: float) -> complex:
    """k + j w c (N/m) of one AMB axis at w (eq. 4 with the sampled controller): the force is
    F = k_x x + k_i i_c with i_c = -G_a G_s G(e^{jwTs}) x, i.e. F = -(k + j w c) x."""
    g = discrete_pid_response(gains, omega)
    return bearing.probe_gain * gains.amplifier_gain * bearing.k_i * g - bearing.k_x


def mass_centre_lead(gains, bearing: BearingConstants, omega: float) -> float:
    """Phase (rad) by which the barycentre's synchronous orbit leads the probe centre's:
    arg(k + j w c) (module docstring)."""
    k = bearing_dynamic_stiffness(gains, bearing, omega)
    return math.atan2(k.imag, k.real)


class PowerRelay:
    """Power state of the four AMB axes and the armed-cut logic.

    States: ``energised`` (normal), ``armed`` (cut requested, waiting for the lowest point),
    ``cut`` (power off). ``immediate=True`` cuts at the next sample instead.

    ``gravity_xy`` (m/s^2), ``sample_time`` Ts (s), ``spin_speed`` (rad/s) the nominal running
    speed the fit starts from, ``reference`` one of :data:`CUT_REFERENCES`; ``gains`` (the
    controller's :class:`~amb_control.PidGains`, kept current by the caller) and ``bearing``
    (:class:`BearingConstants`) are needed for ``mass_centre``. With ``spin_speed`` 0 there is no
    whirl: an armed cut fires at the next sample.

    After a cut: ``cut_time`` (s), ``cut_note`` (how it was placed), ``cut_lag`` (s after the
    fitted lowest point, in [0, Ts) when the fit placed it), ``cut_speed`` (rad/s, measured).
    """

    def __init__(self, gravity_xy, sample_time: float, spin_speed: float, reference: str = "probe_centre",
                 gains=None, bearing: BearingConstants | None = None, immediate: bool = False):
        if reference not in CUT_REFERENCES:
            raise ValueError(f"cut_reference = {reference!r} is not accepted: choose one of "
                             f"{', '.join(CUT_REFERENCES)}")
        if reference == "mass_centre" and (gains is None or bearing is None):
            raise ValueError("cut_reference = 'mass_centre' needs the controller gains and bearing constants")
        self.gravity_xy = tuple(float(g) for g in gravity_xy)
        gx, gy = self.gravity_xy
        norm = math.hypot(gx, gy)
        # projection of the probe centre on "down": v = dx (x1 + x2) + dy (y1 + y2)
        self._down = (-0.5 * gx / norm, -0.5 * gy / norm) if norm else (0.5, 0.0)
        self.sample_time = float(sample_time)
        self.reference = reference
        self.gains = gains
        self.bearing = bearing
        self.immediate = immediate
        self.fit = SynchronousFit(sample_time, spin_speed) if spin_speed > 0 else None
        self._lead_cache = None
        self.state = "energised"
        self._clear()

    @classmethod
    def from_params(cls, params, gains, immediate: bool = False) -> "PowerRelay":
        """The relay every placement runs: gravity, nominal running speed ``rotor.spin_speed_hz``,
        reference ``controller.cut_reference``, the magnet constants of eq. 2 and the probe gain
        for the barycentre's lead; ``gains`` the controller's (sample time, PID)."""
        bearing = BearingConstants(displacement_stiffness(params.amb), current_gain(params.amb),
                                   params.probe.sensitivity)
        return cls((params.gravity.gx, params.gravity.gy), gains.sample_time, params.rotor.spin_speed,
                   params.controller.cut_reference, gains=gains, bearing=bearing, immediate=immediate)

    def _clear(self) -> None:
        self.cut_time: float | None = None
        self.cut_note = ""
        self.cut_lag: float | None = None
        self.cut_speed: float | None = None
        self._previous = None           # phase to the lowest point at the previous armed sample
        self._waited = 0                # armed samples without lock

    @property
    def zeta(self):
        """Power switches of eq. 6 (1 energised, 0 cut) for x1, y1, x2, y2 (read-only array)."""
        return _OFF if self.state == "cut" else _ON

    def request_cut(self, immediate: bool | None = None) -> str:
        """Arm the cut. Returns 'armed', or 'already' when armed or cut before."""
        if self.state != "energised":
            return "already"
        self.state = "armed"
        self._previous = None
        self._waited = 0
        if immediate if immediate is not None else self.immediate:
            self.state = "cut_next"
        return "armed"

    def restore(self) -> None:
        """Power on; the fit starts afresh (the orbit of the drop is not the levitated one)."""
        self.state = "energised"
        self._clear()
        if self.fit is not None:
            self.fit.reset()

    def lead(self, omega: float) -> float:
        """Phase (rad) by which the cut reference's orbit leads the probe centre's at w.

        Kept while the gains are the same and w moves by less than 1e-4 of itself (the lead moves
        by ~0.001 deg then): the complex arithmetic of the sampled loop is the costliest part of
        an armed sample."""
        if self.reference != "mass_centre":
            return 0.0
        cached = self._lead_cache
        if cached is not None and cached[0] is self.gains and abs(omega - cached[1]) <= 1e-4 * cached[1]:
            return cached[2]
        value = mass_centre_lead(self.gains, self.bearing, omega)
        self._lead_cache = (self.gains, omega, value)
        return value

    def observe(self, t: float, sensor_displacement) -> bool:
        """Feed one sample (probe displacements x1, y1, x2, y2 in m, as the controller computes them
        from the probe volts); returns True when the power is cut at this sample."""
        state = self.state
        if state == "cut":
            return False
        if state == "cut_next":
            return self._cut(t, "immediate cut (next sample)")
        fit = self.fit
        if fit is None:
            if state == "armed":
                return self._cut(t, "no whirl (running speed 0): cut at the next sample")
            return False
        # plain floats: numpy scalar arithmetic costs more than the arithmetic (100 kHz loop)
        if isinstance(sensor_displacement, np.ndarray):
            sensor_displacement = sensor_displacement.tolist()
        x1, y1, x2, y2 = sensor_displacement
        dx, dy = self._down
        fit.update(float(dx * (x1 + x2) + dy * (y1 + y2)))
        if state != "armed" or not fit.ready:
            return False
        if not fit.locked:
            self._previous = None
            self._waited += 1
            if self._waited > LOCK_PATIENCE_REVOLUTIONS * fit.n:
                return self._cut(t, "no synchronous whirl above the probe noise: cut at the next sample")
            return False
        phase, speed = fit.estimate()
        psi = math.remainder(phase + self.lead(speed), 2.0 * math.pi)
        previous = self._previous if self._previous is not None else psi - speed * self.sample_time
        self._previous = psi
        if previous < 0.0 <= psi and psi - previous < math.pi:
            self.cut_lag = psi / speed
            self.cut_speed = speed
            return self._cut(t, f"lowest point of the {self.reference.replace('_', ' ')} (synchronous fit, "
                                f"{speed / (2 * math.pi):.2f} Hz, {self.cut_lag * 1e6:.1f} us after it)")
        return False

    def _cut(self, t: float, note: str) -> bool:
        self.state = "cut"
        self.cut_time = t
        self.cut_note = note
        return True

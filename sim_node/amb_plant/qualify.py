"""Controller qualification in-process (embedded placement): ISO 14839-3 sensitivity, ISO 14839-2
orbit, lift-off and restore.

    result = qualify(load_parameters(), design=None)        # the paper's PID
    result.sensitivity["x1"].peak, result.zone

**Sensitivity (ISO 14839-3).** Per axis (x1, y1, x2, y2, the other three loops closed) a
multisine E is added to the probe volts before the controller (the ``probe`` injection point of
:mod:`amb_plant.excitation`). With V' the signal after the injection point (what the controller
sees) and V the probe signal before it (V' = V + E):

    G_s = V'/E,    G_o = -V/V' (open loop),    G_c = -V/E = 1 - G_s (closed loop),

estimated per excited line from the DFT of the period-averaged steady response (the multisine is
periodic, so each line is measured at its own bin without leakage; with one deterministic
excitation this is the H1 estimate). Lines: the multiples of the resolution (default 10 Hz) from
``f_min_hz`` (10 Hz) to ``f_max_hz`` (5 kHz), the running speed and its harmonics included: the
resolution is rounded to divide the running speed, and the unbalance response (periodic with the
same period, on the harmonics' bins) is measured once without excitation from the same levitated
state and subtracted sample by sample (:class:`Reference`: the simulation is deterministic and the
levitated loop linear), so V' and V are the excitation's response alone.

**Peak.** The peak usually sits between two lines. A second, zoomed multisine refines it: its
centre f* is the vertex of the parabola through the largest line and its two neighbours, its
period a whole number of cycles of f* (about 1/resolution), its ZOOM_LINES lines f* and every
~resolution beside it. The reported peak is the largest |G_s| over the grid and the zoom, with its
frequency, the distance to the nearest other measured line (``peak_resolution_hz``), and a flag
when it lies within one line of a running-speed harmonic (``peak_next_to_harmonic``: the order).
Zones: A < 3 (9.5 dB), B < 4 (12 dB), C < 5 (14 dB), D above.

**Amplitude rule.** The excitation's peak E is chosen so that the rotor stays in zone A of ISO
14839-2 (orbit radius at the probe planes <= 0.3 c_min): predicted excursion = levitated orbit +
6 E / G_probe (|G_c| <= 1 + |G_s| <= 6 for any loop up to the C/D limit), see
:func:`amb_plant.excitation.check_amplitude`. A larger request is reduced to that with a
message; one that could reach the catcher bearings is refused. While measuring, a channel is
stopped and graded D (unstable) when the orbit passes 0.5 c_min or a journal touches a catcher
bearing: the loop never hangs on an unstable controller.

**Orbit (ISO 14839-2).** The levitated orbit at running speed before any excitation: largest
radius at the probe planes over ``orbit_s``; zones A <= 0.3, B <= 0.4, C <= 0.5 c_min, D above,
c_min the catcher bearings' radial clearance (the smallest clearance of the rotor).

**Lift-off and restore.** Lift-off: the rotor at rest (speed ``liftoff_speed_hz``, default 0)
resting on both catcher bearings, power off; power on with the law pre-loaded (as ``restore``
does): time to lift off (both journals free from then on) and to settle (probe-plane radius within
0.1 c_min of its final value from then on), or "did not lift off" with the reason. Restore: the
levitated rotor at running speed, power cut; it falls onto the catcher bearings and rubs for
``rub_s`` (0.03 s) from its first contact, then the power comes back at the next sample a journal
touches (a rotor in contact, not one caught in mid-air between bounces; its state at power-on is
reported). Repeated from ``restore_phases`` (3) cut
instants spread over one revolution; the reported restore is the worst of them.
"""
from __future__ import annotations

import copy
import math
import time
from dataclasses import dataclass, field

import numpy as np

from .excitation import AXES, MAX_SAMPLES, ExcitationError, check_amplitude, parse_request, schroeder_multisine
from .model import layout as L
from .model.plant import PlantError
from .scenario import EmbeddedController, prepare_levitated

#: ISO 14839-3 zone limits of the peak sensitivity |G_s| (A below 3, B below 4, C below 5, else D)
SENSITIVITY_ZONES = (("A", 3.0), ("B", 4.0), ("C", 5.0))
#: ISO 14839-2 zone limits of the displacement, as a share of the minimum clearance
ORBIT_ZONES = (("A", 0.3), ("B", 0.4), ("C", 0.5))
#: a channel's measurement stops when the probe-plane orbit passes this share of c_min (zone D)
GUARD_FRACTION = 0.5
#: lift-off: settled when the probe-plane radius stays within this share of c_min of its final value
SETTLE_FRACTION = 0.1
#: the magnet model the report compares with the paper's linear one (named assumptions, docs/model.md §9):
#: the differential pair, iron saturating at 1.2 T, a 48 V amplifier on coils of 1 ohm
NONLINEAR_VARIANT = {"amb.force_model": "nonlinear", "amb.saturation_flux_density_T": 1.2,
                     "amb.amplifier_voltage_limit_V": 48.0, "amb.coil_resistance_ohm": 1.0}


#: lines of the zoomed multisine around the peak between the grid's lines (the centre and two each side)
ZOOM_LINES = 5
#: largest accepted change of a line from one measured period to the next (relative; 7e-3 = 0.4 deg):
#: above it the lines are still settling (the slow integrator mode, tau ~ 0.18 s) and a note says so
REPEATABILITY_LIMIT = math.radians(0.4)
#: restore test: the longest wait (s) for the falling rotor's first catcher-bearing contact
MAX_FALL_S = 0.1
#: periods added, one at a time, while a line still changes by more than REPEATABILITY_LIMIT per period
MAX_EXTRA_SETTLE_PERIODS = 8
#: halvings of the excitation's amplitude tried while a coil's command reaches the current limit
SATURATION_RETRIES = 4

#: the levitated orbit counts as growing when its last revolution's peak radius exceeds the first's by this
GROWTH_LIMIT = 1.02
#: revolutions followed to confirm a growing orbit (unstable when it has grown further by then)
CONFIRM_REVOLUTIONS = 20


def orbit_growth(radius, revolution: int) -> float:
    """Peak radius of the last revolution over that of the first (1: steady)."""
    if len(radius) < 2 * revolution:
        return 1.0
    first = float(np.max(radius[:revolution]))
    return float(np.max(radius[-revolution:])) / first if first > 0 else 1.0


def sensitivity_zone(peak: float) -> str:
    """ISO 14839-3 zone of a peak |G_s| (inf / nan: D)."""
    for zone, limit in SENSITIVITY_ZONES:
        if peak < limit:
            return zone
    return "D"


def orbit_zone(radius: float, clearance: float) -> str:
    """ISO 14839-2 zone of a displacement (m) against the minimum clearance (m)."""
    for zone, share in ORBIT_ZONES:
        if radius <= share * clearance:
            return zone
    return "D"


@dataclass
class QualifyOptions:
    """What :func:`qualify` measures (defaults: the full ISO sweep of the issue)."""

    channels: tuple = AXES
    f_min_hz: float = 10.0
    f_max_hz: float = 5100.0                 # lines up to 5.1 kHz: "at least 5 kHz" past the harmonic at 5 kHz
    resolution_hz: float = 10.0
    amplitude_V: float | None = None          # excitation peak; None = the amplitude rule's maximum
    settle_periods: int = 1
    periods: int = 2
    catcher: str = "ddcb"
    seed: int = 0
    levitate_s: float = 0.05                  # settling of the unbalance whirl before measuring
    orbit_s: float = 0.02                     # ISO 14839-2 orbit window (4 revolutions at 200 Hz)
    liftoff: bool = True
    liftoff_speed_hz: float = 0.0
    rest_s: float = 0.01                      # power off on the catcher bearings before lift-off
    liftoff_s: float = 0.08
    restore: bool = True
    rub_s: float = 0.03                       # restore: the rotor rubs this long from its first contact
    restore_phases: int = 3                   # restore: cut instants spread over one revolution
    restore_s: float = 0.08
    compare_magnet: bool = True               # lift-off and restore with NONLINEAR_VARIANT too
    zoom: bool = True                         # refine the peak with a zoomed multisine (module docstring)

    def validated(self, sample_time: float) -> "QualifyOptions":
        """Refuse (:class:`ExcitationError`, one line naming the option, the value and the accepted
        range) what cannot be measured, before anything runs."""
        nyquist = 0.5 / sample_time
        if not self.channels:
            raise ExcitationError(f"qualify: option channels = {','.join(self.channels)!r} is not accepted: choose one "
                                  f"or more of x1, y1, x2, y2")
        if len(set(self.channels)) != len(self.channels):
            raise ExcitationError(f"qualify: option channels = {','.join(self.channels)!r} is not accepted: an axis "
                                  f"is named twice")
        for name, low, high in (("f_min_hz", 0.0, nyquist), ("f_max_hz", 0.0, nyquist),
                                ("resolution_hz", 0.0, nyquist)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (math.isfinite(v) and low < v < high):
                raise ExcitationError(f"qualify: option {name} = {v!r} is out of range: accepted ({low:g}, {high:g}) Hz "
                                      f"(below Nyquist)")
        if self.f_max_hz <= self.f_min_hz:
            raise ExcitationError(f"qualify: option f_max_hz = {self.f_max_hz!r} is out of range: it must exceed "
                                  f"f_min_hz = {self.f_min_hz:g} Hz")
        if self.resolution_hz > self.f_max_hz:
            raise ExcitationError(f"qualify: option resolution_hz = {self.resolution_hz!r} is out of range: accepted "
                                  f"(0, f_max_hz = {self.f_max_hz:g}] Hz")
        if 1.0 / (self.resolution_hz * sample_time) > MAX_SAMPLES:
            raise ExcitationError(f"qualify: option resolution_hz = {self.resolution_hz!r} is out of range: a period "
                                  f"of at most {MAX_SAMPLES} samples: accepted [{1.0 / (MAX_SAMPLES * sample_time):g}, "
                                  f"{self.f_max_hz:g}] Hz")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or not 0 <= self.seed < 2 ** 32:
            raise ExcitationError(f"qualify: option seed = {self.seed!r} is out of range: accepted 0..{2 ** 32 - 1}")
        for axis in self.channels:
            if axis not in AXES:
                raise ExcitationError(f"excitation: entry 'channels' = {axis!r} is not accepted: choose from "
                                      f"x1, y1, x2, y2")
        if not (isinstance(self.restore_phases, int) and 1 <= self.restore_phases <= 12):
            raise ExcitationError(f"qualify: option restore_phases = {self.restore_phases!r} is out of range: "
                                  f"accepted 1..12")
        for name in ("levitate_s", "orbit_s", "rest_s", "liftoff_s", "rub_s", "restore_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and 0.0 <= v <= 10.0):
                raise ExcitationError(f"qualify: option {name} = {v!r} is out of range: accepted [0, 10] s")
        if not (isinstance(self.periods, int) and 1 <= self.periods <= 100):
            raise ExcitationError(f"qualify: option periods = {self.periods!r} is out of range: accepted 1..100")
        if not (isinstance(self.settle_periods, int) and 0 <= self.settle_periods <= 100):
            raise ExcitationError(f"qualify: option settle_periods = {self.settle_periods!r} is out of range: "
                                  f"accepted 0..100")
        return self


@dataclass
class ChannelResult:
    """G_s of one axis on the excited lines, its peak and zone; ``stable`` False: measurement stopped.

    ``f_hz``/``g_s``/``g_o``: the multisine's grid (every ``resolution_hz``); ``zoom_*``: the
    zoomed multisine's lines around the peak between the grid's lines (centre ``zoom_center_hz``).
    The peak is the largest |G_s| of both.
    """

    channel: str
    f_hz: np.ndarray
    g_s: np.ndarray            # complex, V'/E
    g_o: np.ndarray            # complex, -V/V'
    amplitude_V: float
    stable: bool = True
    reason: str = ""
    max_radius_m: float = 0.0
    repeatability: float = 0.0   # largest relative change of a line from the previous period to the last
    note: str = ""
    wall_s: float = 0.0          # wall time of this axis' measurement
    resolution_hz: float = 0.0   # the grid's line spacing actually used (rounded to divide the speed)
    zoom_center_hz: float | None = None
    zoom_f_hz: np.ndarray = field(default_factory=lambda: np.zeros(0))
    zoom_g_s: np.ndarray = field(default_factory=lambda: np.zeros(0, complex))
    zoom_g_o: np.ndarray = field(default_factory=lambda: np.zeros(0, complex))
    speed_hz: float = 0.0        # the running speed (the harmonics the peak is checked against)
    samples: int = 0             # control samples of this axis' runs (grid and zoom)

    @property
    def g_c(self):
        return 1.0 - self.g_s

    def _all_lines(self):
        return np.concatenate([self.f_hz, self.zoom_f_hz]), np.concatenate([self.g_s, self.zoom_g_s])

    @property
    def peak(self) -> float:
        if not self.stable or self.g_s.size == 0:
            return math.inf
        return float(np.max(np.abs(self._all_lines()[1])))

    @property
    def peak_hz(self) -> float | None:
        if not self.stable or self.g_s.size == 0:
            return None
        f, g = self._all_lines()
        return float(f[int(np.argmax(np.abs(g)))])

    @property
    def peak_resolution_hz(self) -> float | None:
        """Distance (Hz) from the peak's line to the nearest other measured line."""
        if not self.stable or self.g_s.size < 2:
            return None
        f = np.sort(self._all_lines()[0])
        gaps = np.abs(f - self.peak_hz)
        return float(np.min(gaps[gaps > 0])) if np.any(gaps > 0) else None

    @property
    def harmonic(self) -> int | None:
        """Order of the running speed's harmonic next to the peak (within one grid line), or None."""
        if not self.stable or self.g_s.size == 0:
            return None
        return harmonic_near(self.peak_hz, self.speed_hz, self.resolution_hz)

    @property
    def zone(self) -> str:
        return sensitivity_zone(self.peak) if self.stable else "D"

    @property
    def summary(self) -> str:
        """The axis' word in a command's summary line: its peak, ``unstable`` or ``not measured``,
        and ``UNSETTLED`` when a line still changed by more than REPEATABILITY_LIMIT between the last
        periods (the peak may then be under-read: measure with more settle periods)."""
        if not self.stable:
            return "not measured" if self.reason.startswith("not measured") else "unstable"
        return f"{self.peak:.3f}" + ("" if self.settled else " UNSETTLED")

    @property
    def settled(self) -> bool:
        """Whether every line repeated within REPEATABILITY_LIMIT over the last two periods (an
        unsettled peak may be under-read: the zone is then not to be trusted as a pass)."""
        return self.repeatability <= REPEATABILITY_LIMIT

    def describe_peak(self) -> str:
        """One line: the peak, its frequency, the resolution there, and the harmonic flag."""
        text = (f"peak |G_s| = {self.peak:.3f} ({20 * math.log10(self.peak):.2f} dB) at {self.peak_hz:.4g} Hz, "
                f"zone {self.zone}{'' if self.settled else ' UNSETTLED (the peak may be under-read)'} "
                f"(lines every {self.resolution_hz:.4g} Hz")
        if self.zoom_f_hz.size:
            text += f", zoomed around {self.zoom_center_hz:.4g} Hz: nearest line {self.peak_resolution_hz:.3g} Hz away"
        text += ")"
        h = self.harmonic
        if h is not None:
            text += (f"; NEXT TO THE RUNNING SPEED's {h}x harmonic ({h * self.speed_hz:.4g} Hz): measured with the "
                     f"unbalance response subtracted")
        return text

    def as_json(self) -> dict:
        stable = self.stable and self.g_s.size > 0
        peak = self.peak if stable else None
        return {"peak": peak, "peak_db": 20.0 * math.log10(peak) if stable else None,
                "peak_hz": self.peak_hz if stable else None, "zone": self.zone, "stable": stable,
                "reason": self.reason, "excitation_peak_V": self.amplitude_V,
                "max_orbit_radius_m": self.max_radius_m, "repeatability": self.repeatability,
                "settled": self.settled,
                "lines": int(self.f_hz.size), "resolution_hz": self.resolution_hz,
                "zoom_center_hz": self.zoom_center_hz, "zoom_lines_hz": self.zoom_f_hz.tolist(),
                "peak_resolution_hz": self.peak_resolution_hz if stable else None,
                "peak_next_to_harmonic": self.harmonic if stable else None, "note": self.note,
                "wall_s": self.wall_s}


@dataclass
class Transient:
    """Lift-off or restore: time histories after power-on and what they mean."""

    kind: str                  # liftoff | restore
    model: str                 # linear | nonlinear (the magnet)
    t: np.ndarray              # s after power on
    radius_m: np.ndarray       # largest probe-plane radius
    current_A: np.ndarray      # largest |i_c| held
    contact: np.ndarray        # journals in contact (0, 1, 2)
    lifted: bool
    t_liftoff_s: float | None
    t_settle_s: float | None
    reason: str = ""
    note: str = ""
    at_power_on: dict = field(default_factory=dict)   # restore: the rotor's state when the power came back
    phases: list = field(default_factory=list)        # restore: every cut phase's result (as_json of each)

    def as_json(self) -> dict:
        out = {"model": self.model, "lifted_off": bool(self.lifted), "t_liftoff_s": self.t_liftoff_s,
               "t_settle_s": self.t_settle_s, "reason": self.reason, "note": self.note,
               "final_radius_m": float(self.radius_m[-1]) if self.radius_m.size else None,
               "peak_current_A": float(np.max(self.current_A)) if self.current_A.size else None}
        if self.at_power_on:
            out["at_power_on"] = dict(self.at_power_on)
        if self.phases:
            out["phases"] = list(self.phases)
        return out

    @property
    def severity(self) -> tuple:
        """Order of the worse result: not lifted off first, then the longer settling."""
        return (not self.lifted, self.t_settle_s if self.t_settle_s is not None else math.inf)


@dataclass
class QualifyResult:
    controller: str
    params: object = field(repr=False)
    options: QualifyOptions = field(repr=False)
    clearance_m: float = 0.0
    sensitivity: dict = field(default_factory=dict)        # axis -> ChannelResult
    orbit: dict = field(default_factory=dict)
    orbit_xy: np.ndarray = field(default_factory=lambda: np.zeros((0, 4)), repr=False)
    transients: list = field(default_factory=list)
    stability: str = ""
    notes: list = field(default_factory=list)
    wall_s: float = 0.0
    samples: int = 0

    @property
    def zone(self) -> str:
        zones = [r.zone for r in self.sensitivity.values()]
        return max(zones) if zones else "D"

    def as_json(self) -> dict:
        out = {"controller": self.controller, "controller_stability": self.stability,
               "sensitivity": {a: r.as_json() for a, r in self.sensitivity.items()},
               "zone": self.zone, "orbit": self.orbit}
        for tr in self.transients:
            out.setdefault(tr.kind, {})[tr.model] = tr.as_json()
        out["response"] = {a: {"f_hz": r.f_hz.tolist(), "gs_abs": np.abs(r.g_s).tolist(),
                               "gs_deg": np.degrees(np.angle(r.g_s)).tolist()}
                           for a, r in self.sensitivity.items()}
        out["notes"] = list(self.notes)
        out["clearance_m"] = self.clearance_m
        out["wall_s"] = self.wall_s
        out["samples"] = self.samples
        return out


# ---- the loop ---------------------------------------------------------------------------------------
class _Stopped(Exception):
    def __init__(self, reason, j):
        super().__init__(reason)
        self.reason = reason
        self.j = j


def probe_radius(volts, params) -> float:
    """Largest orbit radius (m) of the two probe planes from probe volts (eq. 1 inverted)."""
    g = params.probe.sensitivity
    off = 0.5 * params.amb.air_gap
    d = np.asarray(volts) / g - off
    return max(math.hypot(d[0], d[1]), math.hypot(d[2], d[3]))


def run_loop(plant, ctrl: EmbeddedController, n: int, probe=None, guard_m=None, progress=None, current=None):
    """n control samples of the embedded loop with ``probe`` (n x 4 V, optional) injected.

    Returns (seen, before): the volts the law saw and the probe volts before the injection point
    (n x 4 each). ``current`` (optional, n): filled with the largest |i_c| (A) of the four coils'
    commands held at each sample. Raises :class:`_Stopped` when a journal touches a catcher
    bearing or the probe-plane radius passes ``guard_m``.
    """
    ts = ctrl.sample_time
    k0 = int(round(plant.t / ts))
    seen = np.empty((n, 4))
    g = plant.params.probe.sensitivity
    off = 0.5 * plant.params.amb.air_gap
    guard2 = math.inf if guard_m is None else guard_m * guard_m
    mode = plant.mode
    for j in range(n):
        v = ctrl.step(plant, None if probe is None else probe[j])
        seen[j] = v
        if current is not None:
            u = plant.u
            current[j] = max(abs(u[L.U_CURRENT]), abs(u[L.U_CURRENT + 1]), abs(u[L.U_CURRENT + 2]),
                             abs(u[L.U_CURRENT + 3]))
        try:
            plant.advance((k0 + j + 1) * ts)
        except PlantError as exc:
            raise _Stopped(f"integrator stopped: {exc}", j) from None
        if mode[0] or mode[1]:
            raise _Stopped(f"a journal touched the {('left', 'right')[0 if mode[0] else 1]} catcher bearing "
                           f"at t = {plant.t:.4f} s (rotor caught)", j)
        b = v if probe is None else v - probe[j]
        x1, y1, x2, y2 = b[0] / g - off, b[1] / g - off, b[2] / g - off, b[3] / g - off
        if x1 * x1 + y1 * y1 > guard2 or x2 * x2 + y2 * y2 > guard2:
            raise _Stopped(f"orbit radius passed {GUARD_FRACTION:g} x clearance ({guard_m * 1e6:.0f} um) at "
                           f"t = {plant.t:.4f} s", j)
        if progress is not None and j % 2000 == 0:
            progress(2000 if j else 0)
    before = seen if probe is None else seen - probe
    return seen, before


def line_response(n, bins, lines_hz, injected, seen, settle_periods, periods):
    """(f, G_s, G_o, repeatability, per-period G_s) on ``bins`` of a period of n samples.

    ``seen`` is V' (what the law saw) less any response not caused by the excitation (the
    unbalance reference, see :class:`Reference`), so G_s = V'/E on every bin, the running speed's
    harmonics included. The estimate averages the DFT over ``periods`` periods after
    ``settle_periods``; the repeatability is the largest relative change of a line from the
    previous period to the last one (0 with one period).
    """
    start = settle_periods * n
    e = injected[start:start + periods * n].reshape(periods, n)
    y = seen[start:start + periods * n].reshape(periods, n)
    E = np.fft.rfft(e, axis=1)[:, bins]
    Y = np.fft.rfft(y, axis=1)[:, bins]
    V = Y - E
    gs_p = Y / E
    gs = Y.mean(axis=0) / E.mean(axis=0)
    go = -V.mean(axis=0) / Y.mean(axis=0)
    rep = float(np.max(np.abs(gs_p[-1] - gs_p[-2]) / np.abs(gs_p[-1]))) if periods > 1 else 0.0
    return np.asarray(lines_hz, dtype=float).copy(), gs, go, rep, gs_p


def _snapshot(plant, ctrl):
    """Independent copies of a plant and its controller (the parameters, read-only, are shared)."""
    memo = {id(plant.params): plant.params}
    return copy.deepcopy(plant, memo), copy.deepcopy(ctrl, memo)


class Reference:
    """The loop without excitation from the same levitated state: V' of the unbalance response.

    The simulation is deterministic and the levitated loop linear (eq. 2, no contact, no
    saturation), so the response to the excitation alone is the excited run's V' less this one's,
    sample for sample: the running speed's harmonics (where the unbalance response sits) are
    measured like any other line. Run once for all axes, extended on demand (:meth:`seen`).
    """

    def __init__(self, plant, ctrl, guard_m, progress=None):
        self.plant, self.ctrl = _snapshot(plant, ctrl)
        self.guard_m = guard_m
        self.progress = progress
        self._seen = np.zeros((0, 4))

    def seen(self, n: int) -> np.ndarray:
        """V' (n x 4) of the first n samples (raises :class:`_Stopped` if the loop leaves the guard)."""
        if n > len(self._seen):
            more, _ = run_loop(self.plant, self.ctrl, n - len(self._seen), None, self.guard_m, self.progress)
            self._seen = np.concatenate([self._seen, more])
        return self._seen[:n]

    @property
    def samples(self) -> int:
        """Control samples run so far."""
        return len(self._seen)


def peak_between_lines(f_hz, g_s) -> float:
    """Frequency (Hz) of the largest |G_s| between lines: the vertex of the parabola through the
    largest line and its two neighbours (the largest line itself at an end of the grid)."""
    mag = np.abs(g_s)
    k = int(np.argmax(mag))
    if k == 0 or k == len(mag) - 1:
        return float(f_hz[k])
    f0, f1, f2 = f_hz[k - 1:k + 2]
    a0, a1, a2 = mag[k - 1:k + 2]
    # Lagrange parabola through the three points; its vertex
    d = (f0 - f1) * (f0 - f2) * (f1 - f2)
    a = (f2 * (a1 - a0) + f1 * (a0 - a2) + f0 * (a2 - a1)) / d
    b = (f2 * f2 * (a0 - a1) + f1 * f1 * (a2 - a0) + f0 * f0 * (a1 - a2)) / d
    if a >= 0:
        return float(f_hz[k])
    return float(min(max(-b / (2 * a), f0), f2))


def harmonic_near(f_hz: float, speed_hz: float, within_hz: float):
    """Order h >= 1 of the running speed's harmonic within ``within_hz`` of ``f_hz`` (None: none)."""
    if speed_hz <= 0 or f_hz is None:
        return None
    h = max(1, int(round(f_hz / speed_hz)))
    return h if abs(f_hz - h * speed_hz) <= within_hz else None


def _excite(plant, ctrl, reference, axis_index, sequence, n_total, guard, progress, current=None):
    """Run n_total samples with the periodic ``sequence`` at the probe of one axis; returns
    (injected, V' less the reference, V before the injection point, less the reference)."""
    inj = np.zeros((n_total, 4))
    reps = -(-n_total // len(sequence))
    inj[:, axis_index] = np.tile(sequence, reps)[:n_total]
    seen, before = run_loop(plant, ctrl, n_total, inj, guard, progress, current)
    ref = reference.seen(n_total)
    return inj[:, axis_index], seen[:, axis_index] - ref[:, axis_index], before


def excite_linear(plant, ctrl, reference, axis_index, make_sequence, n_total, amplitude, guard, progress=None):
    """:func:`_excite` from copies of ``plant``/``ctrl`` with ``make_sequence(amplitude)``, the
    amplitude halved and the run repeated (from the same state) while a coil's command reaches the
    law's current limit (the clip |i_c| <= i_max makes the loop nonlinear: its intermodulation lands
    on the lines, a few % at the peak). Returns (injected, V', V, amplitude, samples run, note, (plant,
    controller) at the end of the kept run: :func:`settle_further` continues from there)."""
    limit = ctrl.gains.current_limit * (1.0 - 1e-9)
    samples, note, first = 0, "", amplitude
    for attempt in range(SATURATION_RETRIES + 1):
        p, c = _snapshot(plant, ctrl)
        current = np.zeros(n_total)
        e, y, before = _excite(p, c, reference, axis_index, make_sequence(amplitude), n_total, guard, progress,
                               current)
        samples += n_total
        peak_i = float(np.max(current))
        if peak_i < limit:
            break
        if attempt == SATURATION_RETRIES:
            return (e, y, before, amplitude, samples, saturation_note(first, amplitude, ctrl.gains.current_limit, True),
                    (p, c))
        amplitude *= 0.5
    return e, y, before, amplitude, samples, saturation_note(first, amplitude, ctrl.gains.current_limit, False), (p, c)


def join_notes(*notes: str) -> str:
    """The non-empty notes joined with "; " (a result's ``note``)."""
    return "; ".join(n for n in notes if n)


def grid_resolution(resolution_hz: float, speed_hz: float) -> float:
    """The grid's line spacing: ``resolution_hz`` rounded to divide the running speed (so its
    harmonics fall on lines); unchanged without a speed."""
    if speed_hz <= 0:
        return resolution_hz
    return speed_hz / max(1, round(speed_hz / resolution_hz))


#: the note of a restore whose rotor never touched a catcher bearing before power-on
NO_CONTACT_NOTE = f"the rotor did not reach a catcher bearing within {MAX_FALL_S:g} s of the cut: restored in flight"


def saturation_note(first: float, amplitude: float, limit_A: float, still_saturated: bool) -> str:
    """What the amplitude rule did when a coil's command reached the law's current limit ("" = nothing)."""
    if still_saturated:
        return (f"the control current still reaches the {limit_A:g} A limit at {amplitude:.4g} V: the law "
                f"saturates, the lines are not those of the linear loop")
    if amplitude < first:
        return (f"excitation amplitude halved from {first:.4g} to {amplitude:.4g} V: at {first:.4g} V a coil's "
                f"command reached the {limit_A:g} A limit (the law saturates)")
    return ""


def repeatability_note(rep: float) -> str:
    """The warning when a line still changed by more than REPEATABILITY_LIMIT between the last periods."""
    if rep <= REPEATABILITY_LIMIT:
        return ""
    return (f"lines still settling: a line changed by {100 * rep:.2g} % from one period to the next (more than "
            f"{100 * REPEATABILITY_LIMIT:.2g} % = 0.4 deg): measure with more settle periods")


def zoom_plan(f_hz, g_s, resolution_hz: float, sample_time: float):
    """(centre f* Hz, period n samples, line bins) of the zoomed multisine around the peak between lines.

    f* is the vertex of the parabola through the largest line and its neighbours; the period is a
    whole number m of cycles of f* (m = f*/resolution rounded, whole samples), so f* is a line of
    its own and the ZOOM_LINES lines sit every ~resolution beside it.
    """
    centre = peak_between_lines(f_hz, g_s)
    m = max(ZOOM_LINES // 2 + 1, int(round(centre / resolution_hz)))
    n = int(round(m / (centre * sample_time)))
    half = ZOOM_LINES // 2
    bins = np.arange(m - half, m + half + 1)
    return centre, n, bins[(bins >= 1) & (bins < n // 2)]


def measure_channel(plant, ctrl, params, axis: str, options: QualifyOptions, amplitude: float, avoid_hz: float,
                    progress=None, reference: Reference | None = None) -> ChannelResult:
    """G_s of one axis (the others closed) with a multisine at its probe injection point, then a
    zoomed multisine around the largest line (module docstring, "Peak")."""
    ts = ctrl.sample_time
    resolution = grid_resolution(options.resolution_hz, avoid_hz)
    ex = parse_request({"signal": "multisine", "point": "probe", "channel": axis, "amplitude": amplitude,
                        "f_min_hz": options.f_min_hz, "f_max_hz": options.f_max_hz, "resolution_hz": resolution,
                        "periods": options.settle_periods + options.periods}, ts)
    guard = GUARD_FRACTION * params.radial_clearance
    if reference is None:
        reference = Reference(plant, ctrl, guard, progress)
    n = ex.length
    requested = amplitude
    try:
        e, y, before, amplitude, samples, note, state = excite_linear(plant, ctrl, reference, ex.axis,
                                                                      lambda a: ex.sequence * (a / requested), n,
                                                                      amplitude, guard, progress)
        f, gs, go, rep, _ = line_response(ex.period, ex.line_bins, ex.lines_hz, e, y, options.settle_periods,
                                          options.periods)
        if rep > REPEATABILITY_LIMIT:
            e, y, before, extra, (f, gs, go, rep) = settle_further(
                state, reference, ex, ex.sequence * (amplitude / requested), e, y, before, options, guard, progress)
            samples += extra * ex.period
            if extra:
                note = join_notes(note, f"{extra} settle periods added (a line still changed by more than "
                                        f"{100 * REPEATABILITY_LIMIT:.2g} % per period)")
    except _Stopped as stop:
        return ChannelResult(axis, np.zeros(0), np.zeros(0, complex), np.zeros(0, complex), amplitude, stable=False,
                             reason=f"unstable during the {axis} measurement: {stop.reason}", max_radius_m=guard)
    g = params.probe.sensitivity
    d = before / g - 0.5 * params.amb.air_gap
    radius = float(np.max(np.maximum(np.hypot(d[:, 0], d[:, 1]), np.hypot(d[:, 2], d[:, 3]))))
    res = ChannelResult(axis, f, gs, go, amplitude, max_radius_m=radius, repeatability=rep,
                        resolution_hz=1.0 / (ex.period * ts), samples=samples, note=note)
    res.note = join_notes(res.note, repeatability_note(rep))
    if options.zoom and f.size >= 3:
        try:
            zoom_lines(res, plant, ctrl, reference, ex.axis, options, amplitude, guard, progress)
        except _Stopped as stop:
            res.stable = False
            res.reason = f"unstable during the {axis} zoom around {res.zoom_center_hz:g} Hz: {stop.reason}"
    return res


def settle_further(state, reference, ex, sequence, e, y, before, options, guard, progress=None):
    """Continue the multisine one period at a time from ``state`` (plant, controller) while a line
    still changes by more than REPEATABILITY_LIMIT from one period to the next, at most
    MAX_EXTRA_SETTLE_PERIODS; the lines come from the last ``options.periods`` periods. Returns
    (e, y, before, periods added, (f, G_s, G_o, repeatability))."""
    plant, ctrl = state
    n = ex.period
    total = len(e)
    inj = np.zeros((n, 4))
    inj[:, ex.axis] = sequence
    extra = 0
    lines = line_response(n, ex.line_bins, ex.lines_hz, e, y, total // n - options.periods, options.periods)[:4]
    while lines[3] > REPEATABILITY_LIMIT and extra < MAX_EXTRA_SETTLE_PERIODS:
        seen, more = run_loop(plant, ctrl, n, inj, guard, progress)
        ref = reference.seen(total + n)[total:]
        e = np.concatenate([e, sequence])
        y = np.concatenate([y, seen[:, ex.axis] - ref[:, ex.axis]])
        before = np.concatenate([before, more])
        total += n
        extra += 1
        lines = line_response(n, ex.line_bins, ex.lines_hz, e, y, total // n - options.periods, options.periods)[:4]
    return e, y, before, extra, lines


def zoom_lines(res: ChannelResult, plant, ctrl, reference, axis_index, options, amplitude, guard, progress=None):
    """Measure ZOOM_LINES lines around the peak between the grid's lines (``res`` updated in place;
    the lines: :func:`zoom_plan`)."""
    ts = ctrl.sample_time
    res.zoom_center_hz, n, bins = zoom_plan(res.f_hz, res.g_s, res.resolution_hz, ts)
    total = (max(1, options.settle_periods) + 1) * n
    e, y, _, used, samples, note, _ = excite_linear(plant, ctrl, reference, axis_index,
                                                 lambda a: schroeder_multisine(n, bins, a), total, amplitude,
                                                 guard, progress)
    f, gs, go, _, _ = line_response(n, bins, bins / (n * ts), e, y, max(1, options.settle_periods), 1)
    res.zoom_f_hz, res.zoom_g_s, res.zoom_g_o = f, gs, go
    res.samples += samples
    if note:
        res.note = join_notes(res.note, f"zoom: {note}" if note else "")


# ---- lift-off and restore ---------------------------------------------------------------------
def _transient(plant, ctrl, params, duration, kind, model, progress=None) -> Transient:
    """Power on (law pre-loaded) and follow the rotor for ``duration`` s."""
    ts = ctrl.sample_time
    n = int(round(duration / ts))
    k0 = int(round(plant.t / ts))
    ctrl.relay.restore()
    ctrl.law.reset(ctrl.static_current)
    # the coil currents are what decayed while the power was off (CoilAmplifier): as in sim_node
    radius = np.empty(n)
    current = np.empty(n)
    contact = np.empty(n)
    reason = ""
    m = n
    limit = ctrl.gains.current_limit
    for j in range(n):
        v = ctrl.step(plant)
        radius[j] = probe_radius(v, params)
        current[j] = float(np.max(np.abs(plant.u[L.U_CURRENT:L.U_CURRENT + 4])))
        try:
            plant.advance((k0 + j + 1) * ts)
        except PlantError as exc:
            reason = f"integrator stopped: {exc}"
            m = j + 1
            break
        contact[j] = (plant.mode[0] != 0) + (plant.mode[1] != 0)
        if progress is not None and j % 2000 == 0:
            progress(2000 if j else 0)
    t = ts * np.arange(m)
    return analyse_transient(kind, model, t, radius[:m], current[:m], contact[:m], params.radial_clearance,
                             limit, ts, reason)


def analyse_transient(kind, model, t, radius, current, contact, clearance, limit, ts, reason="") -> Transient:
    """Lift-off and settling times from the histories after power-on (see module docstring)."""
    c = clearance
    m = len(t)
    touching = np.flatnonzero(contact > 0)
    lifted = bool(m > 0 and contact[-1] == 0 and radius[-1] < GUARD_FRACTION * c and not reason)
    t_lift = t_settle = None
    if lifted:
        t_lift = float(t[touching[-1] + 1]) if touching.size else 0.0
        tail = max(1, int(round(0.01 / ts)))
        final = float(np.mean(radius[-tail:]))
        outside = np.flatnonzero(np.abs(radius - final) > SETTLE_FRACTION * c)
        if not outside.size:
            t_settle = 0.0
        elif outside[-1] + 1 < m:
            t_settle = float(t[outside[-1] + 1])
        else:
            lifted, reason = False, "still moving at the end of the test"
    if not lifted and not reason and m:
        sat = float(np.mean(current >= limit * (1 - 1e-9)))
        if contact[-1] > 0:
            reason = (f"after {m * ts:.3f} s a journal still touches a catcher bearing; |i_c| was at the "
                      f"{limit:g} A limit {100 * sat:.0f} % of the time")
            if touching.size and np.any(contact[:touching[-1]] == 0):
                reason += " (it lifted off and fell back: the loop does not hold the rotor)"
        else:
            reason = (f"the orbit radius ends at {radius[-1] * 1e6:.0f} um (> {GUARD_FRACTION:g} x clearance): "
                      f"the loop does not settle")
    note = "" if touching.size or not m else "no journal touched a catcher bearing after power-on (in flight then)"
    return Transient(kind, model, t, radius, current, contact, lifted, t_lift, t_settle, reason, note)


def liftoff_test(params, design, options: QualifyOptions, model="linear", progress=None) -> Transient:
    """Rotor at rest on both catcher bearings, power off; power on and follow the lift-off."""
    plant, ctrl = prepare_levitated(params, options.catcher, options.seed, design=design)
    plant.set_spin_speed(2 * math.pi * options.liftoff_speed_hz)
    gx, gy = params.gravity.gx, params.gravity.gy
    g = math.hypot(gx, gy)
    down = (-gx / g, -gy / g) if g > 0 else (-1.0, 0.0)
    c = params.radial_clearance
    plant.y[L.X] = down[0] * c
    plant.y[L.Y] = down[1] * c
    plant.set_state(plant.y)
    ctrl.relay.request_cut(immediate=True)
    ts = ctrl.sample_time
    n_rest = int(round(options.rest_s / ts))
    k0 = int(round(plant.t / ts))
    for j in range(n_rest):
        ctrl.step(plant)
        plant.advance((k0 + j + 1) * ts)
        if progress is not None and j % 2000 == 0:
            progress(2000 if j else 0)
    return _transient(plant, ctrl, params, options.liftoff_s, "liftoff", model, progress)


def restore_test(plant, ctrl, params, options: QualifyOptions, model="linear", progress=None) -> Transient:
    """From a levitated state at speed: power cut, the rotor falls onto the catcher bearings and rubs
    for ``rub_s`` from its first contact (so the power comes back to a rubbing rotor, not one in
    mid-air), then power on. Repeated from ``restore_phases`` cut instants spread over one
    revolution (the unbalance phase decides how the rotor bounces); returns the worst (not lifted
    off, else the longest settling), with every phase's result in ``phases`` and the state at
    power-on in ``at_power_on``."""
    ts = ctrl.sample_time
    omega = params.rotor.spin_speed
    rev = max(1, int(round(2 * math.pi / omega / ts))) if omega > 0 else 1
    results = []
    for i in range(options.restore_phases):
        p, c = _snapshot(plant, ctrl)
        run_loop(p, c, (i * rev) // options.restore_phases)
        results.append(_restore_after_rub(p, c, params, options, model, progress))
    worst = max(results, key=lambda tr: tr.severity)
    worst.phases = [dict(tr.as_json(), phase_of_revolution=i / options.restore_phases)
                    for i, tr in enumerate(results)]
    return worst


def _restore_after_rub(plant, ctrl, params, options, model, progress=None) -> Transient:
    """One restore: cut now, wait for the first catcher-bearing contact (at most MAX_FALL_S), rub
    for ``rub_s``, then power on at the next sample a journal touches (at most MAX_FALL_S later) and
    follow for ``restore_s``."""
    ts = ctrl.sample_time
    ctrl.relay.request_cut(immediate=True)
    k0 = int(round(plant.t / ts))
    n_fall = int(round(MAX_FALL_S / ts))
    n_rub = int(round(options.rub_s / ts))
    first = None
    contact = []
    j = 0
    while True:
        ctrl.step(plant)
        plant.advance((k0 + j + 1) * ts)
        touching = (plant.mode[0] != 0, plant.mode[1] != 0)
        if first is None and any(touching):
            first = j
        if first is not None:
            contact.append(touching)
        j += 1
        if progress is not None and j % 2000 == 0:
            progress(2000)
        if first is None and j >= n_fall:
            break
        # rubbed long enough, and a journal touches now: the power comes back to a rotor in contact
        # (a bouncing rotor is in flight between its impacts; wait for the next one, at most MAX_FALL_S)
        if first is not None and j - first >= n_rub and (any(touching) or j - first >= n_rub + n_fall):
            break
    c_min = params.radial_clearance
    state = {"power_off_s": j * ts, "first_contact_s": None if first is None else first * ts,
             "rub_s": 0.0 if first is None else (j - first) * ts,
             "contact_share_while_rubbing": float(np.mean(np.any(contact, axis=1))) if contact else 0.0,
             "touching_at_power_on": {"left": bool(plant.mode[0] != 0), "right": bool(plant.mode[1] != 0)},
             "rotor_speed_hz": float(plant.y[L.SPIN_SPEED]) / (2 * math.pi),
             "journal_radius_fraction_of_clearance": max(
                 math.hypot(*plant.journal_position(z)) for z in (-params.rotor.cb_offset, params.rotor.cb_offset))
             / c_min}
    tr = _transient(plant, ctrl, params, options.restore_s, "restore", model, progress)
    tr.at_power_on = state
    if first is None:
        tr.note = join_notes(tr.note, NO_CONTACT_NOTE)
    return tr


# ---- the whole qualification ------------------------------------------------------------------
def total_samples(options: QualifyOptions, sample_time: float) -> int:
    """Control samples :func:`qualify` runs (for progress bars)."""
    per = (options.settle_periods + options.periods) / options.resolution_hz
    total = options.levitate_s + options.orbit_s + len(options.channels) * per
    models = 2 if options.compare_magnet else 1
    if options.liftoff:
        total += models * (options.rest_s + options.liftoff_s + options.levitate_s * 0)
    if options.restore:
        per_phase = 0.01 + options.rub_s + options.restore_s + 1.0 / 400      # fall, rub, follow, phase offset
        total += models * (options.restore_phases * per_phase + options.levitate_s)
    return int(total / sample_time)


def qualify(params, design=None, options: QualifyOptions | None = None, progress=None, log=None) -> QualifyResult:
    """Qualify the law (``design`` = a controller file's LtiDesign, None = the paper's PID)."""
    options = (options or QualifyOptions())
    t_wall = time.perf_counter()
    plant, ctrl = prepare_levitated(params, options.catcher, options.seed, design=design)
    ts = ctrl.sample_time
    options.validated(ts)
    if options.amplitude_V is not None:
        check_amplitude("probe", options.amplitude_V, params, 0.0)     # refused before anything runs
    say = log or (lambda text: None)
    bar = progress or (lambda n: None)
    c = params.radial_clearance
    desc = (f"PID Kp={ctrl.gains.kp:g} Ki={ctrl.gains.ki:g} 1/s Kd={ctrl.gains.kd:g} s tau_d={ctrl.gains.tau_d:g} s, "
            f"G_a={ctrl.gains.amplifier_gain:g} A/V" if design is None else design.summary())
    result = QualifyResult(desc, params, options, clearance_m=c,
                           stability="n/a (the paper's PID)" if design is None else design.stability)
    samples = 0

    # levitate and grade the orbit at speed
    n_lev = int(round(options.levitate_s / ts))
    n_orb = max(1, int(round(options.orbit_s / ts)))
    guard = GUARD_FRACTION * c
    try:
        run_loop(plant, ctrl, n_lev, None, guard, bar)
        _, before = run_loop(plant, ctrl, n_orb, None, guard, bar)
        samples += n_lev + n_orb
    except _Stopped as stop:
        reason = f"the rotor does not levitate: {stop.reason}"
        say(f"unstable: {reason}")
        result.orbit = {"radius_m": None, "zone": "D", "reason": reason, "fraction_of_clearance": None}
        for axis in options.channels:
            result.sensitivity[axis] = ChannelResult(axis, np.zeros(0), np.zeros(0, complex), np.zeros(0, complex),
                                                     0.0, stable=False, reason=reason)
        result.wall_s = time.perf_counter() - t_wall
        result.samples = samples + stop.j
        return result
    g = params.probe.sensitivity
    d = before / g - 0.5 * params.amb.air_gap
    r = np.maximum(np.hypot(d[:, 0], d[:, 1]), np.hypot(d[:, 2], d[:, 3]))
    radius = float(np.max(r))
    omega = params.rotor.spin_speed
    rev = max(1, int(round(2 * math.pi / omega / ts))) if omega > 0 else max(1, n_orb // 4)
    growth = orbit_growth(r, rev)
    unstable = None
    if growth > GROWTH_LIMIT:
        # the orbit grows from one revolution to the next: follow it longer to tell a slow
        # instability from a settling transient (a stable loop's orbit stops growing)
        try:
            _, more = run_loop(plant, ctrl, CONFIRM_REVOLUTIONS * rev, None, guard, bar)
            samples += CONFIRM_REVOLUTIONS * rev
            dm = more / g - 0.5 * params.amb.air_gap
            r2 = np.concatenate([r, np.maximum(np.hypot(dm[:, 0], dm[:, 1]), np.hypot(dm[:, 2], dm[:, 3]))])
            total = orbit_growth(r2, rev)
            if total > growth:
                rate = math.log(total) / ((len(r2) - rev) * ts)
                unstable = (f"unstable: the levitated orbit grows by {100 * (total - 1):.0f} % in "
                            f"{(len(r2) - rev) * ts * 1e3:.0f} ms (growth rate {rate:.1f} 1/s)")
        except _Stopped as stop:
            samples += stop.j
            unstable = f"unstable: the levitated orbit grows: {stop.reason}"
    result.orbit_xy = d
    result.orbit = {"radius_m": radius, "fraction_of_clearance": radius / c, "zone": orbit_zone(radius, c),
                    "speed_hz": omega / (2 * math.pi), "window_s": options.orbit_s,
                    "growth_per_window": growth}
    say(f"levitated orbit at {result.orbit['speed_hz']:g} Hz: {radius * 1e6:.1f} um = {radius / c:.3f} x clearance, "
        f"ISO 14839-2 zone {result.orbit['zone']}")

    # the excitation's amplitude: the rule, then each channel from the same levitated state
    reason = unstable
    amplitude = note = None
    if reason is None:
        try:
            amplitude, note = check_amplitude("probe", options.amplitude_V, params, radius)
        except ExcitationError as exc:
            if options.amplitude_V is not None and radius <= 0.3 * c:
                raise
            reason = f"not measured: {str(exc).removeprefix('excitation: ')}"
    if reason is not None:
        say(reason)
        if unstable:
            result.orbit["zone"] = "D"
            result.orbit["reason"] = unstable
        for axis in options.channels:
            result.sensitivity[axis] = ChannelResult(axis, np.zeros(0), np.zeros(0, complex), np.zeros(0, complex),
                                                     0.0, stable=False, reason=reason)
        result.wall_s = time.perf_counter() - t_wall
        result.samples = samples
        return result
    if note:
        result.notes.append(note)
        say(note)
    avoid = params.rotor.spin_speed / (2 * math.pi)
    start_plant, start_ctrl = _snapshot(plant, ctrl)
    reference = Reference(start_plant, start_ctrl, guard, bar)
    for axis in options.channels:
        p_ch, c_ch = _snapshot(start_plant, start_ctrl)
        w0 = time.perf_counter()
        try:
            res = measure_channel(p_ch, c_ch, params, axis, options, amplitude, avoid, bar, reference)
        except _Stopped as stop:        # the reference itself left the guard: the loop does not hold
            res = ChannelResult(axis, np.zeros(0), np.zeros(0, complex), np.zeros(0, complex), amplitude,
                                stable=False, reason=f"unstable without excitation: {stop.reason}")
        res.wall_s = time.perf_counter() - w0
        res.speed_hz = avoid
        result.sensitivity[axis] = res
        samples += res.samples
        if res.note:
            say(f"{axis}: {res.note}")
        if res.stable and 0 < res.amplitude_V < amplitude:
            amplitude = res.amplitude_V         # the next axes start where this one stopped saturating
        if res.stable:
            say(f"{axis}: {res.describe_peak()}")
        else:
            say(f"{axis}: {res.reason}: zone D")

    # lift-off and restore, with the paper's magnet and (for comparison) the nonlinear one
    variants = [("linear" if params.amb.force_model == "linear" else "nonlinear", params)]
    if options.compare_magnet and params.amb.force_model == "linear":
        variants.append(("nonlinear", params.with_overrides(NONLINEAR_VARIANT)))
    for model, p in variants:
        if options.liftoff:
            tr = liftoff_test(p, design, options, model, bar)
            result.transients.append(tr)
            say(_transient_line(tr))
        if options.restore:
            if model == variants[0][0]:
                rp, rc = _snapshot(start_plant, start_ctrl)
            else:
                rp, rc = prepare_levitated(p, options.catcher, options.seed, design=design)
                run_loop(rp, rc, n_lev, None, None, bar)
            tr = restore_test(rp, rc, p, options, model, bar)
            result.transients.append(tr)
            say(_transient_line(tr))
    samples += reference.samples
    result.wall_s = time.perf_counter() - t_wall
    result.samples = samples
    return result


def _transient_line(tr: Transient) -> str:
    what = "lift-off from rest" if tr.kind == "liftoff" else "restore at speed"
    if tr.at_power_on:
        st = tr.at_power_on
        what += (f" after {st['rub_s'] * 1e3:.0f} ms of rubbing (contact {100 * st['contact_share_while_rubbing']:.0f} "
                 f"% of it; worst of {max(1, len(tr.phases))} cut phases)")
    if tr.lifted:
        return (f"{what} ({tr.model} magnet): off the catcher bearings after {tr.t_liftoff_s * 1e3:.2f} ms, "
                f"settled after {tr.t_settle_s * 1e3:.2f} ms")
    return f"{what} ({tr.model} magnet): did not lift off: {tr.reason}"

"""Excitation of the closed loop at its injection points (ISO 14839-3), sample by sample.

Two injection points per axis x1, y1, x2, y2, in every placement of the controller:

* ``probe``: a voltage E added to the probe channel's volts before the controller sees them
  (ISO 14839-3's disturbance E; the sensitivity G_s is measured against it), in V;
* ``force``: a disturbance force F_d at the AMB plane of that axis, in N (the plant input
  ``U_FORCE``: an exciter acting on the rotor, independent of the amplifier power switches).

Signals (all sampled at the control instants t_k = k Ts, held over the sample; ``amplitude`` is
the signal's peak value):

* ``sine``: ``frequency_hz``, ``duration_s`` (0 = until stopped);
* ``stepped_sine``: ``frequencies_hz`` (list), each for ``settle_periods`` + ``periods`` periods;
* ``multisine``: equal lines at the multiples of ``resolution_hz`` in [``f_min_hz``, ``f_max_hz``]
  (the period is 1/resolution, a whole number of samples), Schroeder phases (low crest factor),
  repeated ``periods`` times (0 = until stopped); the lines of ``avoid_hz`` and its harmonics
  (the running speed, whose unbalance response sits there) are left out: with a resolution that
  divides ``avoid_hz`` each harmonic falls on a bin of its own, otherwise both neighbours of a
  harmonic are left out;
* ``chirp``: a sweep from ``f_min_hz`` to ``f_max_hz`` in ``duration_s`` (``sweep`` linear | log).

A request is a mapping (the library's argument, sim_node's ``excitation`` parameter as YAML/JSON)
checked by :func:`parse_request`, which raises :class:`ExcitationError` with one line naming the
entry, the value and the accepted range.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy import signal as sps

from amb_params.magnet import displacement_stiffness

AXES = ("x1", "y1", "x2", "y2")
SIGNALS = ("sine", "stepped_sine", "multisine", "chirp")
UNITS = {"probe": "V", "force": "N"}
#: entries each signal accepts besides signal, point, channel, amplitude
SIGNAL_KEYS = {
    "sine": {"frequency_hz", "duration_s"},
    "stepped_sine": {"frequencies_hz", "periods", "settle_periods"},
    "multisine": {"f_min_hz", "f_max_hz", "resolution_hz", "periods", "avoid_hz"},
    "chirp": {"f_min_hz", "f_max_hz", "duration_s", "sweep"},
}
_COMMON = ("signal", "point", "channel", "amplitude")
#: longest signal the library precomputes (samples): 100 s at 100 kHz
MAX_SAMPLES = 10_000_000
#: amplitude limits (V at the probe: the probe's 0-5 V span; N: ten times the rotor's weight)
MAX_AMPLITUDE = {"probe": 5.0, "force": 500.0}


class ExcitationError(ValueError):
    """A bad excitation request; the message is one line naming the entry and the accepted range."""


def _fail(entry, value, why) -> ExcitationError:
    return ExcitationError(f"excitation: entry '{entry}' = {value!r} is not accepted: {why}")


def _num(tree, key, low, high, unit, default=None, closed_low=False, integer=False):
    value = tree.get(key, default)
    if value is None:
        raise _fail(key, value, f"required for signal {tree.get('signal')!r}")
    if isinstance(value, str):
        try:
            value = float(value)
        except ValueError:
            pass
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise _fail(key, value, f"expected a number ({unit})" if unit else "expected a number")
    v = float(value)
    ok = math.isfinite(v) and (v >= low if closed_low else v > low) and v <= high
    if integer and ok and v != int(v):
        raise _fail(key, value, "expected a whole number")
    if not ok:
        lo = "[" if closed_low else "("
        raise _fail(key, value, f"out of range: accepted {lo}{low:g}, {high:g}]" + (f" {unit}" if unit else ""))
    return int(v) if integer else v


@dataclass
class Excitation:
    """A checked request, sampled at ``sample_time``: :meth:`value` of the j-th sample since start."""

    request: dict
    signal: str
    point: str
    channel: str
    amplitude: float
    sample_time: float
    sequence: np.ndarray                      # the samples (one period when ``periodic``)
    periodic: bool = False                    # repeat ``sequence`` (multisine/sine until stopped)
    repeats: int | None = None                # periodic: number of periods (None = until stopped)
    lines_hz: np.ndarray = field(default_factory=lambda: np.zeros(0))     # multisine lines
    line_bins: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))
    steps: list = field(default_factory=list)  # stepped sine: (start, settle, measure, f_hz)

    @property
    def unit(self) -> str:
        return UNITS[self.point]

    @property
    def axis(self) -> int:
        return AXES.index(self.channel)

    @property
    def period(self) -> int:
        return len(self.sequence)

    @property
    def length(self) -> int | None:
        """Samples until the signal ends (None: until stopped)."""
        if not self.periodic:
            return len(self.sequence)
        return None if self.repeats is None else self.repeats * len(self.sequence)

    def value(self, j: int) -> float:
        """The j-th sample since the start (0 before the start and after the end)."""
        n = len(self.sequence)
        if j < 0:
            return 0.0
        if self.periodic:
            if self.repeats is not None and j >= self.repeats * n:
                return 0.0
            return float(self.sequence[j % n])
        return float(self.sequence[j]) if j < n else 0.0

    def samples(self, n: int) -> np.ndarray:
        """The first n samples."""
        if self.periodic:
            reps = -(-n // len(self.sequence))
            out = np.tile(self.sequence, reps)[:n]
            if self.repeats is not None:
                out[self.repeats * len(self.sequence):] = 0.0
            return out
        out = np.zeros(n)
        m = min(n, len(self.sequence))
        out[:m] = self.sequence[:m]
        return out

    def describe(self) -> str:
        r = self.request
        what = f"{self.signal} at the {self.point} of {self.channel}, {self.amplitude:g} {self.unit} peak"
        if self.signal == "multisine":
            what += (f", {len(self.lines_hz)} lines {self.lines_hz[0]:g}-{self.lines_hz[-1]:g} Hz every "
                     f"{1.0 / (self.period * self.sample_time):g} Hz")
        elif self.signal == "sine":
            what += f", {r['frequency_hz']:g} Hz"
        elif self.signal == "stepped_sine":
            what += f", {len(self.steps)} frequencies"
        else:
            what += f", {r['f_min_hz']:g}-{r['f_max_hz']:g} Hz in {r['duration_s']:g} s"
        return what


def multisine_lines(f_min, f_max, resolution, sample_time, avoid_hz=0.0):
    """(period in samples, line bins, line frequencies Hz) of a multisine (see module docstring)."""
    n = int(round(1.0 / (resolution * sample_time)))
    df = 1.0 / (n * sample_time)
    bins = np.arange(max(1, int(math.ceil(f_min / df - 1e-9))), int(math.floor(f_max / df + 1e-9)) + 1)
    if avoid_hz > 0:
        h = avoid_hz * np.arange(1, int(f_max / avoid_hz) + 2)
        near = np.abs(bins[:, None] * df - h[None, :]) < df * (1.0 - 1e-9)
        bins = bins[~near.any(axis=1)]
    return n, bins, bins * df


def schroeder_multisine(n, bins, peak):
    """One period (n samples) of equal cosines at ``bins`` with Schroeder phases, scaled to ``peak``."""
    k = np.arange(len(bins))
    phases = -math.pi * k * (k + 1) / max(len(bins), 1)
    spec = np.zeros(n // 2 + 1, dtype=complex)
    spec[bins] = np.exp(1j * phases)
    x = np.fft.irfft(spec, n)
    return x * (peak / np.max(np.abs(x)))


def parse_request(tree, sample_time: float) -> Excitation:
    """Check an excitation request (mapping) and sample it (see module docstring)."""
    if not isinstance(tree, dict):
        raise ExcitationError(f"excitation: request {tree!r} is not accepted: expected a mapping "
                              f"(signal, point, channel, amplitude, ...)")
    sig = tree.get("signal")
    if sig not in SIGNALS:
        raise _fail("signal", sig, "choose " + " | ".join(SIGNALS))
    allowed = set(_COMMON) | SIGNAL_KEYS[sig]
    for key in tree:
        if key not in allowed:
            raise _fail(key, tree[key], f"unknown entry for signal {sig}; accepted: {', '.join(sorted(allowed))}")
    point = tree.get("point", "probe")
    if point not in UNITS:
        raise _fail("point", point, "choose probe (volts added to the probe signal) or force (N at the AMB plane)")
    channel = tree.get("channel")
    if channel not in AXES:
        raise _fail("channel", channel, "choose x1 | y1 | x2 | y2")
    unit = UNITS[point]
    amplitude = _num(tree, "amplitude", 0.0, MAX_AMPLITUDE[point], unit)
    ts = float(sample_time)
    nyquist = 0.5 / ts
    req = {"signal": sig, "point": point, "channel": channel, "amplitude": amplitude}
    common = dict(request=req, signal=sig, point=point, channel=channel, amplitude=amplitude, sample_time=ts)

    def check_length(n, entry, value):
        if n > MAX_SAMPLES:
            raise _fail(entry, value, f"the signal would be {n} samples long: at most {MAX_SAMPLES} "
                        f"({MAX_SAMPLES * ts:g} s)")

    if sig == "sine":
        f = _num(tree, "frequency_hz", 0.0, nyquist, "Hz (below Nyquist)")
        duration = _num(tree, "duration_s", 0.0, MAX_SAMPLES * ts, "s (0 = until stopped)", default=0.0,
                        closed_low=True)
        req.update(frequency_hz=f, duration_s=duration)
        if duration == 0.0:
            # until stopped: one period made of whole samples, as close to f as the grid allows
            n = max(2, int(round(1.0 / (f * ts))))
            cycles = max(1, int(round(f * n * ts)))
            n = max(2, int(round(cycles / (f * ts))))
            check_length(n, "frequency_hz", f)
            seq = amplitude * np.sin(2 * math.pi * cycles * np.arange(n) / n)
            return Excitation(**common, sequence=seq, periodic=True)
        n = int(round(duration / ts))
        return Excitation(**common, sequence=amplitude * np.sin(2 * math.pi * f * ts * np.arange(n)))

    if sig == "stepped_sine":
        freqs = tree.get("frequencies_hz")
        if not isinstance(freqs, (list, tuple)) or not freqs:
            raise _fail("frequencies_hz", freqs, "expected a non-empty list of frequencies (Hz)")
        out = []
        for i, f in enumerate(freqs):
            out.append(_num({"signal": sig, f"frequencies_hz[{i}]": f}, f"frequencies_hz[{i}]", 0.0, nyquist,
                            "Hz (below Nyquist)"))
        periods = _num(tree, "periods", 0, 1e6, "", default=4, integer=True)
        settle = _num(tree, "settle_periods", 0, 1e6, "", default=2, closed_low=True, integer=True)
        req.update(frequencies_hz=out, periods=periods, settle_periods=settle)
        parts, steps, start = [], [], 0
        for f in out:
            n_settle = int(round(settle / (f * ts)))
            n_meas = max(2, int(round(periods / (f * ts))))
            j = np.arange(n_settle + n_meas)
            parts.append(amplitude * np.sin(2 * math.pi * f * ts * j))
            steps.append((start, n_settle, n_meas, f))
            start += n_settle + n_meas
        check_length(start, "frequencies_hz", out)
        return Excitation(**common, sequence=np.concatenate(parts), steps=steps)

    f_min = _num(tree, "f_min_hz", 0.0, nyquist, "Hz (below Nyquist)")
    f_max = _num(tree, "f_max_hz", 0.0, nyquist, "Hz (below Nyquist)")
    if f_max <= f_min:
        raise _fail("f_max_hz", f_max, f"must exceed f_min_hz = {f_min:g} Hz")
    req.update(f_min_hz=f_min, f_max_hz=f_max)

    if sig == "multisine":
        res = _num(tree, "resolution_hz", 1.0 / (MAX_SAMPLES * ts), nyquist, "Hz (line spacing = 1/period)",
                   default=None)
        if res > f_max:
            raise _fail("resolution_hz", res, f"must not exceed f_max_hz = {f_max:g} Hz")
        periods = _num(tree, "periods", 0, 1e6, "(0 = until stopped)", default=0, closed_low=True, integer=True)
        avoid = _num(tree, "avoid_hz", 0.0, nyquist, "Hz (0 = none)", default=0.0, closed_low=True)
        n, bins, lines = multisine_lines(f_min, f_max, res, ts, avoid)
        if len(bins) == 0:
            raise _fail("resolution_hz", res, f"no line left in [{f_min:g}, {f_max:g}] Hz (after leaving out "
                        f"the harmonics of {avoid:g} Hz)")
        check_length(n, "resolution_hz", res)
        req.update(resolution_hz=1.0 / (n * ts), periods=periods, avoid_hz=avoid)
        seq = schroeder_multisine(n, bins, amplitude)
        return Excitation(**common, sequence=seq, periodic=True, repeats=periods or None, lines_hz=lines,
                          line_bins=bins)

    duration = _num(tree, "duration_s", 0.0, MAX_SAMPLES * ts, "s")
    sweep = tree.get("sweep", "log")
    if sweep not in ("linear", "log"):
        raise _fail("sweep", sweep, "choose linear | log")
    req.update(duration_s=duration, sweep=sweep)
    t = ts * np.arange(int(round(duration / ts)))
    seq = amplitude * sps.chirp(t, f_min, duration, f_max, method="linear" if sweep == "linear" else "logarithmic",
                                phi=-90.0)
    return Excitation(**common, sequence=seq)


class Injection:
    """The excitation running in a loop: what to add at sample k (the placements call :meth:`at`)."""

    def __init__(self):
        self.excitation: Excitation | None = None
        self.k0: int | None = None
        self.ended_at: int | None = None

    @property
    def active(self) -> bool:
        return self.excitation is not None

    def start(self, excitation: Excitation, k0: int) -> None:
        self.excitation = excitation
        self.k0 = int(k0)
        self.ended_at = None

    def stop(self, k: int | None = None) -> None:
        self.excitation = None
        self.ended_at = k

    def at(self, k: int):
        """(probe volts, disturbance forces) to add at sample k, 4 entries each, or None when done."""
        ex = self.excitation
        if ex is None:
            return None
        j = k - self.k0
        n = ex.length
        if n is not None and j >= n:
            self.stop(k)
            return None
        value = ex.value(j)
        probe = [0.0, 0.0, 0.0, 0.0]
        force = [0.0, 0.0, 0.0, 0.0]
        (probe if ex.point == "probe" else force)[ex.axis] = value
        return probe, force


# ---- amplitude rule ---------------------------------------------------------------------------------
#: |G_c| = |1 - G_s| <= 1 + |G_s| <= 6 for every loop up to the ISO 14839-3 C/D limit |G_s| = 5;
#: likewise a force disturbance moves the rotor by at most |G_s| F / k_x (the plant's compliance at
#: the magnet plane is at most 1/k_x at any frequency)
GAIN_BOUND = 6.0
#: the excitation keeps the predicted orbit inside ISO 14839-2 zone A (0.3 of the minimum clearance)
TARGET_FRACTION = 0.3


def predicted_excursion(point: str, amplitude: float, params, orbit_radius: float = 0.0) -> float:
    """Largest orbit radius (m) an excitation of peak ``amplitude`` (V or N) should give (see GAIN_BOUND)."""
    if point == "probe":
        per_unit = GAIN_BOUND / params.probe.sensitivity
    else:
        per_unit = GAIN_BOUND / displacement_stiffness(params.amb)
    return orbit_radius + per_unit * amplitude


def check_amplitude(point: str, amplitude, params, orbit_radius: float = 0.0, reduce: bool = True):
    """(amplitude, message) after the amplitude rule; ``amplitude`` None = the largest the rule allows.

    Refused (:class:`ExcitationError`) when the predicted orbit could reach the catcher bearings'
    clearance; above the zone-A target it is reduced to the target (``reduce``) with a message, or
    accepted with a warning message (``reduce=False``, sim_node: the user's own experiment).
    """
    clearance = params.radial_clearance
    unit = UNITS[point]
    per_unit = predicted_excursion(point, 1.0, params, 0.0)
    target = (TARGET_FRACTION * clearance - orbit_radius) / per_unit
    if target <= 0:
        raise ExcitationError(f"excitation: the orbit is already {orbit_radius * 1e6:.1f} um, beyond "
                              f"{TARGET_FRACTION:g} x the {clearance * 1e6:.0f} um clearance: no room for an excitation")
    if amplitude is None:
        return target, (f"excitation amplitude {target:.4g} {unit} peak: the amplitude rule's largest "
                        f"(orbit {orbit_radius * 1e6:.1f} um + {GAIN_BOUND:g} x amplitude"
                        f"{' / G_probe' if point == 'probe' else ' / k_x'} <= {TARGET_FRACTION:g} x clearance)")
    r = predicted_excursion(point, amplitude, params, orbit_radius)
    limit = (clearance - orbit_radius) / per_unit
    if r >= clearance:
        raise ExcitationError(
            f"excitation: entry 'amplitude' = {amplitude:g} {unit} is not accepted: it could move the rotor by up to "
            f"{r * 1e6:.0f} um (orbit {orbit_radius * 1e6:.1f} um + {GAIN_BOUND:g} x {amplitude:g} {unit}"
            f"{' / G_probe' if point == 'probe' else ' / k_x'}), onto the catcher bearings "
            f"({clearance * 1e6:.0f} um); accepted below {limit:.4g} {unit}, {target:.4g} {unit} keeps it in zone A")
    if r > TARGET_FRACTION * clearance:
        if reduce:
            return target, (f"excitation amplitude reduced from {amplitude:g} to {target:.4g} {unit}: "
                            f"{amplitude:g} {unit} could move the rotor by {r * 1e6:.0f} um, beyond "
                            f"{TARGET_FRACTION:g} x the {clearance * 1e6:.0f} um clearance")
        return amplitude, (f"excitation amplitude {amplitude:g} {unit} could move the rotor by {r * 1e6:.0f} um, "
                           f"beyond {TARGET_FRACTION:g} x the {clearance * 1e6:.0f} um clearance")
    return float(amplitude), ""

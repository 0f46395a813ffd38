"""The rig's instruments as small models, and the DAQ front end that samples them (ROS-free).

Signal path. The paper (section 4, Fig. 10) measures the rotor displacement with eddy-current
probes, the rotor speed with a fibre sensor over black and white stripes on the shaft and "the
rotating speeds of the inner and intermediate races" with two more fibre sensors, and the
inner-race temperature with an infrared thermometer; three NI-9215 boards (four simultaneously
sampled channels each, +-10 V, 16 bit) "collect all the sensor signals except the temperature
signals". The emulation differs in two named assumptions of the ``daq:`` parameters (each with
the paper's choice as the other value):

- ``stripe_sensors.on_both_catcher_bearings`` (default true): five stripe sensors - the rotor
  and the inner and intermediate race of both catcher bearings; false: the paper's three
  (rotor, left inner race, left intermediate race);
- ``ir_thermometer.through_ni9215`` (default true): the IR thermometers' analog outputs
  (0-10 V) are NI-9215 channels and the DAQ converts the sampled volts back to degC; false: the
  paper's path, the thermometers' own readings go to /daq/temperature and no channel is used.

A third, ``stripe_sensors.quadrature`` (default false, like the paper's single-track sensors),
adds a second sensor a quarter stripe pitch behind each one so that the speed gets its sign;
without it /daq/speed carries speed magnitudes. The channels are filled in a fixed order
(:func:`channel_map`): probes, rotor, left CB (stripes, IR), right CB (stripes, IR), spares;
more than the boards' twelve channels is refused when the parameters are loaded.

- :class:`NI9215` - quantisation (16 bit over +-10 V) and clipping, optional input noise.
- Eddy-current probes - the plant's :class:`amb_plant.sensors.EddyCurrentProbes` (the volts the
  controller sees); :class:`ProbeConversion` is the post-processing v -> displacement per plane
  and the rigid-rotor extrapolation to the catcher-bearing planes.
- :class:`StripeSensor` - fibre-optic sensor over ``stripes`` stripes per turn: a 0 / high V
  pulse from the simulated angle (optionally placed a fraction of a pitch behind, for quadrature).
- :class:`EdgeSpeedEstimator` - speed from the sampled pulse's rising edges the way a LabVIEW
  loop computes it: edges are only known to the sample clock (quantisation 1/fs), every
  1/update_rate the speed is the edge count over the last ``window`` divided by the time between
  the first and last edge in it (at least two edges), else from the last two edges, capped by
  the time since the last edge when an edge is overdue, 0 after ``timeout`` without an edge;
  signed by the quadrature channel when there is one.
- :class:`IRThermometer` - emissivity error, first-order lag, reading resolution and update rate,
  analog output 0-10 V over [output_low, output_high].
- :class:`DaqFrontEnd` - all of the above on the channel map, fed with truth rows
  (``amb_plant.truth``) and returning raw frames, displacements, speeds, temperatures.

Names: the measured parts are named as the plant's joints (/amb/truth/joint_states): ``rotor``,
``cb_left_inner_race``, ``cb_left_intermediate_race``, ``cb_right_inner_race``,
``cb_right_intermediate_race``; channels are ``probe_<axis>_voltage``, ``stripe_<part>_voltage``
(+ ``stripe_<part>_quadrature_voltage``), ``ir_<part>_voltage``, ``spare_<board>_ai<n>_voltage``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.signal import lfilter

from amb_plant.frames import CB_FRAMES, ROTOR_FRAME
from amb_plant.sensors import EddyCurrentProbes
from amb_plant.truth import COLUMN

SIGMA = 5.670374419e-8  # W/(m^2 K^4), Stefan-Boltzmann (only ratios are used)
KELVIN = 273.15

#: The measured parts, named as the plant's joints (sim_node's /amb/truth/joint_states).
PART_NAMES = ("rotor", "cb_left_inner_race", "cb_left_intermediate_race", "cb_right_inner_race",
              "cb_right_intermediate_race")
#: The parts the paper's fibre sensors read: the rotor and the races of one catcher bearing.
PAPER_STRIPE_PARTS = ("rotor", "cb_left_inner_race", "cb_left_intermediate_race")
#: The races with an IR thermometer.
TEMPERATURE_NAMES = ("cb_left_inner_race", "cb_right_inner_race")
#: frames of /amb/frames (amb_plant.frames) the instruments' headers name: an IR thermometer reads
#: the inner race in its catcher-bearing plane; the stripe sensors' speeds are joint states of the
#: rotor and the races about the bearing axis, like truth/joint_states (the rotor's nominal frame)
TEMPERATURE_FRAMES = {"cb_left_inner_race": CB_FRAMES[0], "cb_right_inner_race": CB_FRAMES[1]}
SPEED_FRAME = ROTOR_FRAME
DISPLACEMENT_COLUMNS = ("t", "x1", "y1", "x2", "y2")
PROBE_AXES = ("x1", "y1", "x2", "y2")
BOARDS = ("mod1", "mod2", "mod3")
CHANNELS_PER_BOARD = 4


def truth_column(part: str, quantity: str) -> str:
    """Truth column of a part's quantity: ("cb_left_inner_race", "angle") -> "left_inner_race_angle"."""
    return f"{part[3:] if part.startswith('cb_') else part}_{quantity}"


def stripes_per_turn(part: str, stripe_sensors) -> int:
    """Stripes on ``part`` (the ``daq.stripe_sensors`` counts)."""
    if part == "rotor":
        return stripe_sensors.stripes_rotor
    return stripe_sensors.stripes_inner_race if part.endswith("inner_race") else stripe_sensors.stripes_intermediate_race


def probe_channel(axis: str) -> str:
    """Channel name of the eddy-current probe of axis x1, y1, x2 or y2."""
    return f"probe_{axis}_voltage"


def stripe_channel(part: str, quadrature: bool = False) -> str:
    """Channel name of the stripe sensor over ``part`` (or of its quadrature partner)."""
    return f"stripe_{part}_quadrature_voltage" if quadrature else f"stripe_{part}_voltage"


def ir_channel(part: str) -> str:
    """Channel name of the IR thermometer's analog output on ``part`` (a TEMPERATURE_NAMES entry)."""
    return f"ir_{part}_voltage"


def spare_channel(board: str, ai: int) -> str:
    return f"spare_{board}_ai{ai}_voltage"


@dataclass(frozen=True)
class SignalPath:
    """Which instruments exist and how they are wired (the ``daq:`` section's named assumptions)."""

    stripe_parts: tuple = PART_NAMES     # parts with a stripe sensor, PART_NAMES order
    quadrature: bool = False             # a second sensor a quarter pitch behind each
    ir_through_ni9215: bool = True       # IR analog outputs on NI-9215 channels

    @classmethod
    def from_instruments(cls, inst) -> "SignalPath":
        st = inst.stripe_sensors
        parts = PART_NAMES if st.on_both_catcher_bearings else PAPER_STRIPE_PARTS
        return cls(parts, bool(st.quadrature), bool(inst.ir_thermometer.through_ni9215))

    def signals(self) -> list[str]:
        """The analog signals on the boards, in wiring order: probes, rotor, left CB, right CB."""
        out = [probe_channel(a) for a in PROBE_AXES]

        def stripes(part):
            if part in self.stripe_parts:
                out.append(stripe_channel(part))
                if self.quadrature:
                    out.append(stripe_channel(part, quadrature=True))
        stripes("rotor")
        for cb in ("left", "right"):
            stripes(f"cb_{cb}_inner_race")
            stripes(f"cb_{cb}_intermediate_race")
            if self.ir_through_ni9215:
                out.append(ir_channel(f"cb_{cb}_inner_race"))
        return out

    def channel_map(self) -> dict[str, tuple[str, ...]]:
        """board -> channel names ai0..ai3; unused channels are spares (0 V)."""
        sig = self.signals()
        capacity = len(BOARDS) * CHANNELS_PER_BOARD
        if len(sig) > capacity:
            raise ValueError(f"{len(sig)} analog signals do not fit the {capacity} channels of "
                             f"{len(BOARDS)} NI-9215 boards")
        out = {}
        for i, board in enumerate(BOARDS):
            names = []
            for ai in range(CHANNELS_PER_BOARD):
                j = i * CHANNELS_PER_BOARD + ai
                names.append(sig[j] if j < len(sig) else spare_channel(board, ai))
            out[board] = tuple(names)
        return out


def channel_map(inst=None) -> dict[str, tuple[str, ...]]:
    """The channel map of the instruments ``inst`` (default: the emulation's default wiring)."""
    return (SignalPath() if inst is None else SignalPath.from_instruments(inst)).channel_map()


#: The default channel map (five stripe sensors, IR through the boards, no quadrature).
CHANNEL_MAP = channel_map()


def frame_label(board: str, cmap=None) -> str:
    """dim[1] label of a raw frame: the columns, sample time first."""
    return ",".join(("t",) + (cmap or CHANNEL_MAP)[board])


# --------------------------------------------------------------------------------------------
class NI9215:
    """One NI-9215 input stage: +-``range`` V, ``bits``-bit two's-complement codes.

    The code is round(v / LSB) clipped to [-2^(bits-1), 2^(bits-1) - 1], LSB = 2 range / 2^bits;
    the volts returned are code * LSB, so an input beyond the range reads the end codes
    (-10 V and +10 V - 1 LSB for the 16-bit, +-10 V board).
    """

    def __init__(self, range_v=10.0, bits=16, noise_rms=0.0, rng=None):
        self.range = float(range_v)
        self.bits = int(bits)
        self.lsb = 2.0 * self.range / 2 ** self.bits
        self.code_min = -(2 ** (self.bits - 1))
        self.code_max = 2 ** (self.bits - 1) - 1
        self.noise_rms = float(noise_rms)
        self.rng = rng if rng is not None else np.random.default_rng(0)

    @classmethod
    def from_instruments(cls, inst, rng=None):
        ni = inst.ni9215
        return cls(ni.range, ni.resolution, ni.noise_rms, rng)

    def codes(self, volts) -> np.ndarray:
        v = np.asarray(volts, dtype=float)
        if self.noise_rms > 0:
            v = v + self.rng.normal(0.0, self.noise_rms, size=v.shape)
        return np.clip(np.rint(v / self.lsb), self.code_min, self.code_max)

    def sample(self, volts) -> np.ndarray:
        """Quantised, clipped volts of the analog inputs ``volts``."""
        return self.codes(volts) * self.lsb


class ProbeConversion:
    """The rig's post-processing of the probe volts: displacement at each probe plane (m), and
    the journal centre at the catcher-bearing planes by rigid-rotor extrapolation.

    x = v / G_s - x0 / 2 (eq. 1 inverted; the plant's probe model provides the constants).
    Probe planes at z = -l_s (1) and +l_s (2); CB planes at z = -l_b (left) and +l_b (right).

    No output range: the probe model (the plant's ``probe:`` section) has none, so eq. 1 stays
    linear beyond its 0 V floor - a journal more than x0/2 = 125 um towards a probe (which the
    catcher bearings' compliance allows: ~140 um in a drop) reads below 0 V, e.g. -0.26 V, and
    converts back to its true displacement. A real probe driver would clip at the end of its
    output range (often 0 V or its supply); the NI-9215 itself only clips at +-10 V.
    """

    def __init__(self, params):
        self.probes = EddyCurrentProbes.from_params(params, sample_time=1.0)
        self.sensor_offset = params.rotor.sensor_offset
        self.cb_offset = params.rotor.cb_offset

    def displacement(self, volts) -> np.ndarray:
        return self.probes.displacement(volts)

    def at_cb_planes(self, x1, y1, x2, y2):
        """(x_left, y_left, x_right, y_right) of the journal at the CB planes (m)."""
        r = self.cb_offset / self.sensor_offset
        xm, ym = 0.5 * (x1 + x2), 0.5 * (y1 + y2)
        dx, dy = 0.5 * (x2 - x1), 0.5 * (y2 - y1)
        return xm - r * dx, ym - r * dy, xm + r * dx, ym + r * dy


class StripeSensor:
    """Fibre-optic stripe sensor: ``high`` V while a reflective stripe (``duty`` of the pitch)
    passes, 0 V otherwise. Stripe j starts at angle 2 pi j / stripes; a sensor mounted ``lag``
    pitches behind (in the sense of positive rotation) sees every stripe ``lag`` of a pitch later:
    a quadrature partner has lag = 1/4."""

    def __init__(self, stripes, duty=0.5, high=5.0, lag=0.0):
        self.stripes = int(stripes)
        self.duty = float(duty)
        self.high = float(high)
        self.lag = float(lag)

    def voltage(self, angle) -> np.ndarray:
        phase = np.mod(np.asarray(angle, dtype=float) * self.stripes / (2 * math.pi) - self.lag, 1.0)
        return np.where(phase < self.duty, self.high, 0.0)


class EdgeSpeedEstimator:
    """Speed (rad/s) from the rising edges of a sampled stripe pulse.

    Feed consecutive blocks of (sample times, sampled volts) with :meth:`feed`; it returns the
    estimates at the update instants m / update_rate that the block completed. Quantisation:
    an edge is seen at the first sample at or after it, so each edge time is late by [0, 1/fs)
    and a span T between two edges is known to within 1/fs: the estimate over n edges errs by
    at most omega_avg * (1/fs) / (T - 1/fs) (:meth:`quantisation_bound`). With fewer than two
    edges in the window (a slow part) the mean over the last pitch is carried from the middle of
    that pitch to the update instant with the slope of the last two pitch means; the quantisation
    errors of both means then enter through that slope.

    Direction: without a quadrature channel the estimate is the speed magnitude (>= 0): one
    stripe track looks the same turning either way. With one (``feed(t, a, b)``, the partner a
    quarter pitch behind), the partner's level at each rising edge of the main channel gives the
    sense: turning forward (+z) the main channel rises at a stripe's leading boundary, where the
    partner is still low (its phase is 3/4 of a pitch); turning backward it rises at the
    trailing boundary, where the partner is high (phase duty - 1/4) - valid for 1/4 < duty < 3/4.
    The estimate takes the sense of the last edge it uses.
    """

    def __init__(self, stripes, sample_rate, update_rate, window, timeout, threshold):
        self.stripes = int(stripes)
        self.fs = float(sample_rate)
        self.update_period = 1.0 / float(update_rate)
        self.window = float(window)
        self.timeout = float(timeout)
        self.threshold = float(threshold)
        self._prev_level = None
        self._edges: list[float] = []
        self._senses: list[float] = []      # +1 / -1 per edge (+1 without quadrature)
        self._next_update = None
        self._t_first = None                # the first sample's time

    def quantisation_bound(self, omega_avg, span):
        """Largest error of an estimate made from edges ``span`` seconds apart."""
        q = 1.0 / self.fs
        return abs(omega_avg) * q / max(span - q, q)

    def _estimate(self, t_u):
        """The speed at update instant ``t_u``: the mean over the edges in the window, else over
        the last two edges carried to ``t_u`` (see the comment below); 0 after ``timeout``
        without an edge (stopped); NaN when there is no estimate - fewer than two edges in the
        window and fewer than three edges so far (and no timeout yet), or two of the last three
        more than ``timeout`` apart (the first edges after a standstill say the part moved, not
        how fast it turns now)."""
        e = self._edges
        hi = np.searchsorted(e, t_u, side="right")
        if hi == 0:                    # no edge yet: stopped once a timeout has passed without one
            return 0.0 if t_u - self._t_first > self.timeout else math.nan
        last = e[hi - 1]
        if t_u - last > self.timeout:
            return 0.0
        lo = np.searchsorted(e, t_u - self.window, side="right")
        pitch = 2 * math.pi / self.stripes
        if hi - lo >= 2:
            w = pitch * (hi - 1 - lo) / (last - e[lo])
            period = (last - e[lo]) / (hi - 1 - lo)
        elif hi >= 3 and last - e[hi - 2] <= self.timeout and e[hi - 2] - e[hi - 3] <= self.timeout:
            # the mean over the last pitch is the speed at its middle, up to 1.5 periods before t_u:
            # carried to t_u with the slope of the last two pitch means (exact for a constant
            # acceleration), so a race speeding up slowly reads no late speed. Three edges since a
            # standstill are needed for that; before, there is no estimate.
            period = last - e[hi - 2]
            w = pitch / period
            w_prev = pitch / (e[hi - 2] - e[hi - 3])
            slope = (w - w_prev) / (0.5 * (last - e[hi - 3]))
            w = max(w + slope * (t_u - 0.5 * (last + e[hi - 2])), 0.0)
        else:
            return math.nan
        overdue = t_u - last
        if overdue > period:           # the next edge is late: the speed is below pitch / overdue
            w = min(w, pitch / overdue)
        return w * self._senses[hi - 1]

    def feed(self, t, volts, quadrature_volts=None):
        """Process a block (sample times, main channel volts, optionally the quadrature partner's
        volts); returns (update times, speeds) of the updates it completed."""
        t = np.asarray(t, dtype=float)
        level = np.asarray(volts, dtype=float) >= self.threshold
        if t.size == 0:
            return np.zeros(0), np.zeros(0)
        if self._next_update is None:
            self._next_update = math.ceil(t[0] / self.update_period - 1e-9) * self.update_period
            self._prev_level = bool(level[0])   # no edge at the very first sample
            self._t_first = float(t[0])
        prev = np.concatenate(([self._prev_level], level[:-1]))
        rising = np.flatnonzero(level & ~prev)
        self._edges.extend(t[rising].tolist())
        if quadrature_volts is None:
            self._senses.extend([1.0] * rising.size)
        else:
            partner_high = np.asarray(quadrature_volts, dtype=float)[rising] >= self.threshold
            self._senses.extend(np.where(partner_high, -1.0, 1.0).tolist())
        self._prev_level = bool(level[-1])
        times, speeds = [], []
        while self._next_update <= t[-1] + 1e-12:
            tu = self._next_update
            times.append(tu)
            speeds.append(self._estimate(tu))
            self._next_update = tu + self.update_period
        # forget edges no estimate can use any more (keep three for the period fallback and its slope)
        horizon = t[-1] - max(self.window, self.timeout)
        cut = int(np.searchsorted(self._edges, horizon))
        if cut > 3:
            del self._edges[: cut - 3]
            del self._senses[: cut - 3]
        return np.asarray(times), np.asarray(speeds)


class IRThermometer:
    """Infrared thermometer on a race: emissivity, first-order lag, resolution, update rate.

    Apparent temperature (grey body, total radiation, reflected background at ``ambient``):
    eps_set (T_a^4 - T_b^4) = eps (T^4 - T_b^4) in kelvin, so the reading is exact when the
    instrument's emissivity setting equals the surface's. The detector lags with time constant
    ``tau`` (exact zero-order-hold discretisation at the sample clock); the reading is refreshed
    every 1/update_rate and rounded to ``resolution``; the analog output maps
    [output_low, output_high] degC to [0, 10] V.
    """

    def __init__(self, surface_emissivity, emissivity_setting, tau, resolution, update_rate,
                 output_low, output_high, ambient=20.0):
        self.eps = float(surface_emissivity)
        self.eps_set = float(emissivity_setting)
        self.tau = float(tau)
        self.resolution = float(resolution)
        self.update_period = 1.0 / float(update_rate)
        self.low = float(output_low)
        self.high = float(output_high)
        self.ambient = float(ambient)
        self._y = None           # lagged apparent temperature (degC)
        self._held = None        # current reading (degC), held between updates
        self._next_update = None

    @classmethod
    def from_instruments(cls, inst, ambient):
        ir = inst.ir_thermometer
        return cls(ir.surface_emissivity, ir.emissivity_setting, ir.time_constant, ir.resolution,
                   ir.update_rate, ir.output_low, ir.output_high, ambient)

    def apparent(self, temperature_c):
        t4 = (np.asarray(temperature_c, dtype=float) + KELVIN) ** 4
        b4 = (self.ambient + KELVIN) ** 4
        return (b4 + self.eps / self.eps_set * (t4 - b4)) ** 0.25 - KELVIN

    def quantise(self, reading):
        if self.resolution <= 0:
            return reading
        return np.round(np.asarray(reading) / self.resolution) * self.resolution

    def volts(self, reading):
        return np.clip(10.0 * (np.asarray(reading) - self.low) / (self.high - self.low), 0.0, 10.0)

    def temperature_from_volts(self, volts):
        return self.low + np.asarray(volts, dtype=float) / 10.0 * (self.high - self.low)

    def feed(self, t, temperature_c, sample_period):
        """Block of true temperatures at sample times ``t``: returns (analog output volts per
        sample, update times, readings at the updates)."""
        t = np.asarray(t, dtype=float)
        u = self.apparent(temperature_c)
        if t.size == 0:
            return np.zeros(0), np.zeros(0), np.zeros(0)
        if self._y is None:
            self._y = float(u[0])
            self._held = float(self.quantise(self._y))
            self._next_update = math.ceil(t[0] / self.update_period - 1e-9) * self.update_period
        if self.tau > 0:
            a = 1.0 - math.exp(-sample_period / self.tau)
            # y[k] = y[k-1] + a (u[k-1] - y[k-1]): the lag sees the input one sample late (ZOH)
            uin = np.concatenate(([self._u_last if hasattr(self, "_u_last") else u[0]], u[:-1]))
            y, zf = lfilter([a], [1.0, -(1.0 - a)], uin, zi=[(1.0 - a) * self._y])
            self._y = float(y[-1])
        else:
            y = u
            self._y = float(u[-1])
        self._u_last = float(u[-1])
        out = np.empty_like(y)
        times, readings = [], []
        start = 0
        while self._next_update <= t[-1] + 1e-12:
            k = int(np.searchsorted(t, self._next_update - 1e-12))
            out[start:k] = self._held
            self._held = float(self.quantise(y[k]))
            times.append(self._next_update)
            readings.append(self._held)
            start = k
            self._next_update += self.update_period
        out[start:] = self._held
        return self.volts(out), np.asarray(times), np.asarray(readings)


# --------------------------------------------------------------------------------------------
@dataclass
class DaqOutput:
    """What one call of :meth:`DaqFrontEnd.process` produced (all in sim time)."""

    frames: dict = field(default_factory=dict)     # board -> (n, 5) [t, ai0..ai3] quantised V
    displacement: np.ndarray | None = None          # (n, 5) [t, x1, y1, x2, y2] m
    speed_times: np.ndarray | None = None           # (m,)
    speeds: np.ndarray | None = None                # (m, parts) rad/s, DaqFrontEnd.speed_names order
    temperature_times: np.ndarray | None = None     # (p,)
    temperatures: np.ndarray | None = None          # (p, 2) degC, TEMPERATURE_NAMES order


class DaqFrontEnd:
    """The three NI-9215 boards with every instrument of the signal path on its channel map.

    Feed truth rows (columns of ``amb_plant.truth.TRUTH_COLUMNS``, increasing time) with
    :meth:`process`. The boards sample on their own clock t_k = k / fs; the analog signals are
    reconstructed between plant samples by linear interpolation. Every analog signal is built
    under its channel name and the frames, displacements, speeds and temperatures are taken from
    the sampled channels by name (:attr:`channel_map`). Raw frames are emitted per
    ``frame_period`` of sample clock (all boards share the clock, as one cDAQ chassis).
    """

    def __init__(self, params, instruments, seed=0):
        self.params = params
        self.inst = instruments
        ni, st = instruments.ni9215, instruments.stripe_sensors
        self.fs = ni.sample_rate
        self.dt = 1.0 / self.fs
        rng = np.random.default_rng(seed)
        self.adc = NI9215.from_instruments(instruments, rng)
        self.probe = ProbeConversion(params)
        self.path = SignalPath.from_instruments(instruments)
        self.channel_map = self.path.channel_map()
        self.channels = tuple(name for board in BOARDS for name in self.channel_map[board])
        #: /daq/speed joint names: the parts with a stripe sensor (the plant's joint names)
        self.speed_names = self.path.stripe_parts
        self.stripes, self.partners, self.speed = {}, {}, {}
        for name in self.speed_names:
            n = stripes_per_turn(name, st)
            self.stripes[name] = StripeSensor(n, st.duty_cycle, st.pulse_high)
            if self.path.quadrature:
                self.partners[name] = StripeSensor(n, st.duty_cycle, st.pulse_high, lag=0.25)
            self.speed[name] = EdgeSpeedEstimator(n, self.fs, st.update_rate, st.window, st.timeout,
                                                  st.threshold)
        self.ir = {name: IRThermometer.from_instruments(instruments, params.thermal.ambient)
                   for name in TEMPERATURE_NAMES}
        self.frame_samples = max(1, int(round(ni.frame_period * self.fs)))
        self._last_row = None
        self._next_k = None
        self._pending = {b: [] for b in BOARDS}
        self._pending_n = 0
        #: truth column read for each signal the instruments need
        self._inputs = {**{probe_channel(a): COLUMN[probe_channel(a)] for a in PROBE_AXES},
                        **{f"{n}.angle": COLUMN[truth_column(n, "angle")] for n in self.speed_names},
                        **{f"{n}.temperature": COLUMN[truth_column(n, "temperature")] for n in TEMPERATURE_NAMES}}

    def _sample_clock(self, rows):
        """Sample times k / fs covered by the rows (and the previous batch's last row)."""
        t_last = rows[-1, 0]
        if self._next_k is None:
            self._next_k = math.ceil(rows[0, 0] * self.fs - 1e-6)
        k_end = math.floor(t_last * self.fs + 1e-6)
        if k_end < self._next_k:
            return np.zeros(0, dtype=np.int64)
        ks = np.arange(self._next_k, k_end + 1, dtype=np.int64)
        self._next_k = k_end + 1
        return ks

    def process(self, rows) -> DaqOutput:
        rows = np.atleast_2d(np.asarray(rows, dtype=float))
        out = DaqOutput()
        if rows.shape[0] == 0:
            return out
        src = rows if self._last_row is None else np.vstack((self._last_row, rows))
        self._last_row = rows[-1:].copy()
        ks = self._sample_clock(rows)
        if ks.size == 0:
            return out
        t = ks / self.fs
        truth = {key: np.interp(t, src[:, 0], src[:, c]) for key, c in self._inputs.items()}
        # the analog signal of every instrument, by channel name
        analog = {probe_channel(a): truth[probe_channel(a)] for a in PROBE_AXES}
        for name in self.speed_names:
            analog[stripe_channel(name)] = self.stripes[name].voltage(truth[f"{name}.angle"])
            if name in self.partners:
                analog[stripe_channel(name, quadrature=True)] = self.partners[name].voltage(truth[f"{name}.angle"])
        ir_times, ir_read = [], []
        for name in TEMPERATURE_NAMES:
            v, ut, ur = self.ir[name].feed(t, truth[f"{name}.temperature"], self.dt)
            analog[ir_channel(name)] = v
            ir_times.append(ut)
            ir_read.append(ur)
        zero = np.zeros(t.size)
        # the boards sample the channels of the map (spares: 0 V); q holds them in channel order
        q = self.adc.sample(np.column_stack([analog[n] if not n.startswith("spare_") else zero
                                             for n in self.channels]))
        sampled = {name: q[:, i] for i, name in enumerate(self.channels)}
        # engineering units from the sampled volts, each picked by its channel name
        disp = np.empty((t.size, 5))
        disp[:, 0] = t
        disp[:, 1:] = self.probe.displacement(np.column_stack([sampled[probe_channel(a)] for a in PROBE_AXES]))
        out.displacement = disp
        sp_t, sp = None, []
        for name in self.speed_names:
            partner = sampled.get(stripe_channel(name, quadrature=True))
            ut, w = self.speed[name].feed(t, sampled[stripe_channel(name)], partner)
            sp_t = ut
            sp.append(w)
        out.speed_times = sp_t
        out.speeds = np.column_stack(sp) if sp_t.size else np.zeros((0, len(self.speed_names)))
        out.temperature_times = ir_times[0]
        if not ir_times[0].size:
            out.temperatures = np.zeros((0, len(TEMPERATURE_NAMES)))
        elif self.path.ir_through_ni9215:
            # the reading as the DAQ sees it: the sampled analog output converted back to degC
            idx = np.clip(np.searchsorted(t, ir_times[0] - 1e-12), 0, t.size - 1)
            out.temperatures = np.column_stack([
                self.ir[name].temperature_from_volts(sampled[ir_channel(name)][idx]) for name in TEMPERATURE_NAMES])
        else:
            # the paper's path: the thermometers' own readings, no NI-9215 channel in between
            out.temperatures = np.column_stack(ir_read)
        # raw frames per frame_period
        frames = {b: np.column_stack([t] + [sampled[name] for name in self.channel_map[b]]) for b in BOARDS}
        for b in BOARDS:
            self._pending[b].append(frames[b])
        self._pending_n += t.size
        if self._pending_n >= self.frame_samples:
            nfull = (self._pending_n // self.frame_samples) * self.frame_samples
            for b in BOARDS:
                allrows = np.vstack(self._pending[b])
                out.frames[b] = allrows[:nfull]
                rest = allrows[nfull:]
                self._pending[b] = [rest] if rest.size else []
            self._pending_n -= nfull
        return out

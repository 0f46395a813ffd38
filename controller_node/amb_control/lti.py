"""Controllers from a file: a transfer function or a state-space model per axis, discretised once.

A controller file (YAML) maps the controller input v_c = setpoint - v_s (V) of each axis to the
control current i_c (A) -- the amplifier gain is part of the law, the amplifier's saturation
``current_limit`` is applied after it::

    type: transfer_function     # or state_space
    domain: s                   # s: continuous, discretised at the sample rate; z: discrete, as is
    discretisation: tustin      # domain s only: tustin (optional prewarp_hz) | zoh
    sample_rate_hz: 100000      # domain z only, required: the rate the law was discretised at
    num: [b_m, ..., b_0]        # highest power first (of s, or of z)
    den: [a_n, ..., a_0]
    channels: all               # or a mapping x1, y1, x2, y2 -> {num, den} (or {A, B, C, D})

``state_space`` gives ``A`` (n x n), ``B`` (n x 1), ``C`` (1 x n), ``D`` (1 x 1) instead of num/den
(single input v_c, single output i_c per axis). ``description`` is an optional free text.
Conversion and discretisation are scipy.signal's: ``tf2ss`` (controllable canonical form) and
``cont2discrete`` (``bilinear`` for tustin, ``zoh``). Tustin with a prewarp frequency w_p maps
s -> (w_p / tan(w_p Ts / 2)) (z - 1)/(z + 1), i.e. scipy's bilinear map with the sample time
T' = 2 tan(w_p Ts / 2) / w_p, so the discrete response equals the continuous one exactly at w_p.

A z-domain law is a difference equation: it means what it does only at the rate it was
discretised at, so ``sample_rate_hz`` is required with ``domain: z`` and must equal the loop's
rate (:func:`check_sample_time`, called by every placement that runs a design: the embedded
controller, controller_node's core); a law discretised at 10 kHz run at 100 kHz would otherwise
respond ten times too fast and still look "stable".

Refused (:class:`ControllerFileError`, one line naming the entry): unknown keys, missing entries,
non-finite numbers, wrong matrix sizes, an improper (non-causal) transfer function, a zero
leading denominator coefficient, an order above :data:`MAX_ORDER`, a prewarp frequency outside
(0, Nyquist). An unstable controller (a pole outside the unit circle after discretisation) is
accepted and reported by :attr:`LtiDesign.stability`.

Anti-windup (:class:`LtiController`): conditional integration, as the built-in PID. The
integrator of an axis is its mode at z = 1 (right eigenvector v, A v = v; left w, w A = w,
w v = 1; its coordinate xi = w x). While the axis' output saturates, the integrator's update
d xi = w (x+ - x) is dropped whenever it would drive the output further beyond the limit (C v d xi
of the same sign as the excess): x+ <- x+ - v d xi; every other state (a derivative filter, a
lead, a notch) moves on, so the paper's PID written as a file law follows the built-in PID's
samples through a saturation. A law without an integrator has nothing that winds up and is not
clamped; a static gain has no state.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml
from scipy import signal

AXES = ("x1", "y1", "x2", "y2")
TYPES = ("transfer_function", "state_space")
DOMAINS = ("s", "z")
DISCRETISATIONS = ("tustin", "zoh")
#: highest controller order (states per axis) a file may give
MAX_ORDER = 20
_TOP_KEYS = {"type", "domain", "discretisation", "prewarp_hz", "sample_rate_hz", "channels", "description"}
#: relative tolerance of a z-domain law's sample_rate_hz against the loop's rate (rounding of 1/Ts)
RATE_TOLERANCE = 1e-9
_LAW_KEYS = {"transfer_function": ("num", "den"), "state_space": ("A", "B", "C", "D")}
#: largest magnitude of an entry of the discretised law (A, B, C, D): beyond it the file's numbers
#: are out of any physical range (A/V gains of 1e12 and more) and the loop would overflow
MAX_LAW_ENTRY = 1e12
#: |pole| above this counts as outside the unit circle (an integrator at z = 1 rounds to 1 +- 1e-15)
UNSTABLE_MARGIN = 1e-9


class ControllerFileError(ValueError):
    """A controller file cannot be used; the message is one line naming the file and the entry."""


@dataclass(frozen=True)
class ChannelLaw:
    """The discrete law of one axis: x+ = A x + B e, u = C x + D e (e = v_c in V, u = i_c in A)."""

    A: np.ndarray
    B: np.ndarray      # (n,)
    C: np.ndarray      # (n,)
    D: float

    @property
    def order(self) -> int:
        return self.A.shape[0]

    def poles(self) -> np.ndarray:
        return np.linalg.eigvals(self.A) if self.order else np.zeros(0)

    def frequency_response(self, omega, sample_time):
        """C (zI - A)^-1 B + D at z = exp(j w Ts), complex (A/V)."""
        z = np.exp(1j * np.asarray(omega, dtype=float) * sample_time)
        n = self.order
        out = np.full(z.shape, complex(self.D))
        if n:
            eye = np.eye(n)
            for i, zi in np.ndenumerate(z):
                out[i] += self.C @ np.linalg.solve(zi * eye - self.A, self.B)
        return out


@dataclass(frozen=True)
class LtiDesign:
    """A validated controller file, discretised at ``sample_time``: one :class:`ChannelLaw` per axis."""

    source: str
    kind: str
    domain: str
    discretisation: str | None
    prewarp_hz: float | None
    sample_time: float
    laws: tuple            # ChannelLaw for x1, y1, x2, y2
    description: str = ""

    @property
    def max_pole_radius(self) -> list[float]:
        return [float(np.max(np.abs(law.poles()))) if law.order else 0.0 for law in self.laws]

    @property
    def unstable(self) -> bool:
        return any(r > 1.0 + UNSTABLE_MARGIN for r in self.max_pole_radius)

    @property
    def stability(self) -> str:
        """One line: 'stable', or which axes have poles outside the unit circle (allowed)."""
        bad = [f"{axis} (max |pole| = {r:.6f})" for axis, r in zip(AXES, self.max_pole_radius)
               if r > 1.0 + UNSTABLE_MARGIN]
        if bad:
            return "unstable controller: poles outside the unit circle on " + ", ".join(bad)
        marginal = [axis for axis, r in zip(AXES, self.max_pole_radius) if r > 1.0 - 1e-7]
        if marginal:
            return "stable (poles on the unit circle, e.g. an integrator, on " + ", ".join(marginal) + ")"
        return "stable"

    @property
    def anti_windup(self) -> tuple:
        return tuple(_anti_windup(law) for law in self.laws)

    def summary(self) -> str:
        how = f"domain {self.domain}" + (f", {self.discretisation}" if self.discretisation else "")
        if self.prewarp_hz:
            how += f" prewarped at {self.prewarp_hz:g} Hz"
        orders = ",".join(str(law.order) for law in self.laws)
        return (f"{self.kind} from {self.source} ({how}; order {orders}; anti-windup "
                f"{'/'.join(sorted(set(self.anti_windup)))}; {self.stability})")


# ---- reading and validating ---------------------------------------------------------------------
def _fail(source, entry, value, why) -> ControllerFileError:
    shown = repr(value)
    if len(shown) > 80:
        shown = shown[:77] + "..."
    return ControllerFileError(f"controller file {source}: entry '{entry}' = {shown} is not accepted: {why}")


def _number(source, entry, value) -> float:
    if isinstance(value, str):
        try:                     # PyYAML (YAML 1.1) reads 1e-6 as a string: accept it as YAML 1.2 would
            value = float(value)
        except ValueError:
            pass
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise _fail(source, entry, value, "expected a number")
    if not math.isfinite(value):
        raise _fail(source, entry, value, "must be finite")
    return float(value)


def _vector(source, entry, value) -> np.ndarray:
    if not isinstance(value, (list, tuple)) or not value:
        raise _fail(source, entry, value, "expected a non-empty list of numbers, highest power first")
    return np.array([_number(source, f"{entry}[{i}]", v) for i, v in enumerate(value)])


def _matrix(source, entry, value, rows, cols) -> np.ndarray:
    """A rows x cols matrix from nested lists; a column/row vector may be given flat."""
    if rows == 0 or cols == 0:
        if value in (None, [], [[]]):
            return np.zeros((rows, cols))
        raise _fail(source, entry, value, f"expected an empty matrix ({rows} x {cols}) for a static gain")
    if not isinstance(value, (list, tuple)):
        raise _fail(source, entry, value, f"expected a {rows} x {cols} matrix (list of rows)")
    flat = all(not isinstance(v, (list, tuple)) for v in value)
    if flat and (rows == 1 or cols == 1):
        if len(value) != rows * cols:
            raise _fail(source, entry, value, f"expected {rows * cols} numbers ({rows} x {cols}), got {len(value)}")
        nums = [_number(source, f"{entry}[{i}]", v) for i, v in enumerate(value)]
        return np.array(nums).reshape(rows, cols)
    if len(value) != rows or any(not isinstance(r, (list, tuple)) or len(r) != cols for r in value):
        got = f"{len(value)} rows" + (f" of {sorted({len(r) for r in value if isinstance(r, (list, tuple))})} columns"
                                      if all(isinstance(r, (list, tuple)) for r in value) else "")
        raise _fail(source, entry, value, f"expected a {rows} x {cols} matrix, got {got}")
    return np.array([[_number(source, f"{entry}[{i}][{j}]", v) for j, v in enumerate(r)]
                     for i, r in enumerate(value)])


def _read_law(source, kind, where, tree) -> tuple:
    """(A, B, C, D) of one axis as given (continuous or discrete), validated."""
    prefix = f"{where}." if where else ""
    if kind == "transfer_function":
        num = _vector(source, prefix + "num", tree.get("num"))
        den = _vector(source, prefix + "den", tree.get("den"))
        if den[0] == 0.0:
            raise _fail(source, prefix + "den", tree.get("den"),
                        "the leading coefficient (highest power first) must be non-zero")
        nz = np.flatnonzero(num)
        num = num[nz[0]:] if nz.size else np.zeros(1)
        order = den.size - 1
        if order > MAX_ORDER:
            raise _fail(source, prefix + "den", tree.get("den"), f"order {order} exceeds the maximum {MAX_ORDER}")
        if num.size > den.size:
            raise _fail(source, prefix + "num", tree.get("num"),
                        f"improper transfer function: numerator degree {num.size - 1} > denominator degree "
                        f"{order} (not causal)")
        if order == 0:
            return np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), np.array([[num[-1] / den[0]]])
        a, b, c, d = signal.tf2ss(num, den)
        return a, b, c, d
    n_given = tree.get("A")
    if n_given is None:
        raise _fail(source, prefix + "A", None, "state_space needs A, B, C, D")
    n = len(n_given) if isinstance(n_given, (list, tuple)) else -1
    if n < 0:
        raise _fail(source, prefix + "A", n_given, "expected an n x n matrix (list of rows)")
    if n > MAX_ORDER:
        raise _fail(source, prefix + "A", n_given, f"order {n} exceeds the maximum {MAX_ORDER}")
    a = _matrix(source, prefix + "A", n_given, n, n)
    b = _matrix(source, prefix + "B", tree.get("B"), n, 1)
    c = _matrix(source, prefix + "C", tree.get("C"), 1, n)
    d = _matrix(source, prefix + "D", tree.get("D", [[0.0]]), 1, 1)
    return a, b, c, d


def _discretise(abcd, domain, method, prewarp_hz, sample_time):
    a, b, c, d = abcd
    if domain == "z" or a.shape[0] == 0:
        return a, b, c, d
    dt = sample_time
    if method == "tustin" and prewarp_hz:
        wp = 2.0 * math.pi * prewarp_hz
        dt = 2.0 * math.tan(wp * sample_time / 2.0) / wp
    ad, bd, cd, dd, _ = signal.cont2discrete((a, b, c, d), dt, method="bilinear" if method == "tustin" else "zoh")
    return ad, bd, cd, dd


def design_from_mapping(tree, sample_time: float, source: str = "<mapping>", expected_type: str | None = None
                        ) -> LtiDesign:
    """Validate a controller description (the YAML mapping) and discretise it at ``sample_time``."""
    if not isinstance(tree, dict):
        raise ControllerFileError(f"controller file {source}: expected a mapping of entries (type, domain, ...)")
    kind = tree.get("type")
    if kind not in TYPES:
        raise _fail(source, "type", kind, "choose transfer_function or state_space")
    if expected_type is not None and kind != expected_type:
        raise _fail(source, "type", kind, f"controller_type is {expected_type}")
    allowed = _TOP_KEYS | set(_LAW_KEYS[kind])
    for key in tree:
        if key not in allowed:
            raise _fail(source, str(key), tree[key], f"unknown key; accepted: {', '.join(sorted(allowed))}")
    domain = tree.get("domain")
    if domain not in DOMAINS:
        raise _fail(source, "domain", domain, "choose s (continuous, discretised here) or z (discrete, as is)")
    method = tree.get("discretisation")
    prewarp = tree.get("prewarp_hz")
    if domain == "s":
        if method not in DISCRETISATIONS:
            raise _fail(source, "discretisation", method, "domain s needs tustin or zoh")
        if prewarp is not None:
            if method != "tustin":
                raise _fail(source, "prewarp_hz", prewarp, "a prewarp frequency applies to tustin only")
            prewarp = _number(source, "prewarp_hz", prewarp)
            nyquist = 0.5 / sample_time
            if not 0.0 < prewarp < nyquist:
                raise _fail(source, "prewarp_hz", prewarp, f"accepted (0, {nyquist:g}) Hz (below Nyquist)")
        if "sample_rate_hz" in tree:
            raise _fail(source, "sample_rate_hz", tree["sample_rate_hz"], "applies to domain z only (a domain s "
                        "law is discretised at the loop's rate)")
    else:
        for key, value in (("discretisation", method), ("prewarp_hz", prewarp)):
            if value is not None:
                raise _fail(source, key, value, "applies to domain s only (a z-domain law is used as is)")
        rate = tree.get("sample_rate_hz")
        if rate is None:
            raise _fail(source, "sample_rate_hz", rate, f"required for domain z: the rate the law was discretised "
                        f"at (the loop runs at {1.0 / sample_time:g} Hz)")
        rate = _number(source, "sample_rate_hz", rate)
        if not rate > 0.0:
            raise _fail(source, "sample_rate_hz", rate, "must be > 0 Hz")
        _check_rate(source, rate, sample_time)
    description = tree.get("description", "")
    if not isinstance(description, str):
        raise _fail(source, "description", description, "expected a text")
    channels = tree.get("channels", "all")
    law_keys = _LAW_KEYS[kind]
    if channels == "all":
        given = [_read_law(source, kind, "", tree)] * len(AXES)
    elif isinstance(channels, dict):
        present = [k for k in law_keys if k in tree]
        if present:
            raise _fail(source, present[0], tree[present[0]], "give the law either at the top (channels: all) "
                        "or per channel, not both")
        if set(channels) != set(AXES):
            extra = sorted(set(map(str, channels)) - set(AXES))
            missing = [a for a in AXES if a not in channels]
            why = f"unknown channel {extra[0]!r}" if extra else f"missing channel {missing[0]}"
            raise _fail(source, "channels", sorted(map(str, channels)), f"{why}: expected exactly x1, y1, x2, y2")
        given = []
        for axis in AXES:
            entry = channels[axis]
            if not isinstance(entry, dict):
                raise _fail(source, f"channels.{axis}", entry, f"expected a mapping with {', '.join(law_keys)}")
            for key in entry:
                if key not in law_keys:
                    raise _fail(source, f"channels.{axis}.{key}", entry[key],
                                f"unknown key; accepted: {', '.join(law_keys)}")
            given.append(_read_law(source, kind, f"channels.{axis}", entry))
    else:
        raise _fail(source, "channels", channels, "expected all, or a mapping x1, y1, x2, y2 -> law")
    laws = []
    for abcd in given:
        ad, bd, cd, dd = _discretise(abcd, domain, method, prewarp, sample_time)
        law = ChannelLaw(np.array(ad, dtype=float), np.array(bd, dtype=float).reshape(-1),
                         np.array(cd, dtype=float).reshape(-1), float(np.asarray(dd).reshape(-1)[0]))
        if not (np.all(np.isfinite(law.A)) and np.all(np.isfinite(law.B)) and np.all(np.isfinite(law.C))
                and math.isfinite(law.D)):
            raise ControllerFileError(f"controller file {source}: the discretised law is not finite "
                                      f"(a pole at s = 2/Ts for tustin?)")
        largest = max([float(np.max(np.abs(m))) for m in (law.A, law.B, law.C) if m.size] + [abs(law.D)])
        if largest > MAX_LAW_ENTRY:
            entry = "num" if kind == "transfer_function" else "A"
            value = tree.get(entry) if channels == "all" else "(per channel)"
            raise _fail(source, entry, value, f"the discretised law has an entry of {largest:.3g}: accepted "
                        f"|A|, |B|, |C|, |D| <= {MAX_LAW_ENTRY:g} (numbers out of any physical range)")
        laws.append(law)
    return LtiDesign(source, kind, domain, method if domain == "s" else None, prewarp if domain == "s" else None,
                     float(sample_time), tuple(laws), description)


def _check_rate(source, rate_hz: float, sample_time: float) -> None:
    loop = 1.0 / sample_time
    if abs(rate_hz - loop) > RATE_TOLERANCE * loop:
        raise _fail(source, "sample_rate_hz", rate_hz, f"the law is discrete at {rate_hz:g} Hz but the loop samples "
                    f"at {loop:g} Hz: discretise it at {loop:g} Hz or give it as domain s")


def check_sample_time(design: "LtiDesign", sample_time: float) -> None:
    """Refuse (:class:`ControllerFileError`, one line) a design made for another sample time than
    the loop's: a z-domain law's ``sample_rate_hz``, or a domain-s law discretised at another rate."""
    if abs(design.sample_time - sample_time) > RATE_TOLERANCE * sample_time:
        if design.domain == "z":
            _check_rate(design.source, 1.0 / design.sample_time, sample_time)
        raise ControllerFileError(f"controller file {design.source}: discretised at {1.0 / design.sample_time:g} Hz, "
                                  f"the loop samples at {1.0 / sample_time:g} Hz")


def load_controller_file(path, sample_time: float, expected_type: str | None = None) -> LtiDesign:
    """Read, validate and discretise a controller file (see module docstring)."""
    source = str(path)
    try:
        text = Path(path).read_text()
    except OSError as exc:
        raise ControllerFileError(f"controller file {source}: cannot be read: {exc.strerror}") from None
    try:
        tree = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        line = str(exc).replace("\n", " ")
        raise ControllerFileError(f"controller file {source}: not valid YAML: {line}") from None
    return design_from_mapping(tree, sample_time, source, expected_type)


# ---- running -------------------------------------------------------------------------------------
def integrator_mode(law: ChannelLaw):
    """(v, w) of the law's integrator (A v = v, w A = w, w v = 1), or None without a pole at z = 1."""
    if law.order == 0:
        return None
    vals, right = np.linalg.eig(law.A)
    k = int(np.argmin(np.abs(vals - 1.0)))
    if abs(vals[k] - 1.0) > 1e-9:
        return None
    vals_l, left = np.linalg.eig(law.A.T)
    kl = int(np.argmin(np.abs(vals_l - 1.0)))
    v = np.real(right[:, k])
    w = np.real(left[:, kl])
    scale = float(w @ v)
    if abs(scale) < 1e-12:
        return None
    return v, w / scale


def _anti_windup(law: ChannelLaw) -> str:
    if law.order == 0:
        return "none (static gain)"
    return "conditional integration" if integrator_mode(law) is not None else "none (no integrator)"


class LtiController:
    """Four axes of a file controller, with setpoint and amplifier saturation; one update per sample.

    ``update(v_s)`` -> i_c (A): e = setpoint - v_s, u = C x + D e, i_c = clip(u, +-current_limit),
    then the state update with the conditional integration of the module docstring. The same interface as
    :class:`amb_control.DiscretePid` (``update``, ``reset(preload_current)``).
    """

    def __init__(self, design: LtiDesign, setpoint: float, current_limit: float):
        self.design = design
        self.setpoint = float(setpoint)
        self.current_limit = float(current_limit)
        self.channels = len(design.laws)
        orders = [law.order for law in design.laws]
        n = sum(orders)
        self.n_states = n
        self.A = np.zeros((n, n))
        self.B = np.zeros((n, self.channels))
        self.C = np.zeros((self.channels, n))
        self.D = np.array([law.D for law in design.laws])
        self.blocks = []
        start = 0
        for j, law in enumerate(design.laws):
            sl = slice(start, start + law.order)
            self.blocks.append(sl)
            self.A[sl, sl] = law.A
            self.B[sl, j] = law.B
            self.C[j, sl] = law.C
            start += law.order
        self.x = np.zeros(n)
        self.integrators = [integrator_mode(law) for law in design.laws]

    @property
    def anti_windup(self) -> tuple:
        return self.design.anti_windup

    def set_limits(self, setpoint: float | None = None, current_limit: float | None = None) -> None:
        if setpoint is not None:
            self.setpoint = float(setpoint)
        if current_limit is not None:
            self.current_limit = float(current_limit)

    def preload_state(self, current) -> np.ndarray:
        """The state that holds the output at ``current`` (A per axis) with zero error: x = A x, C x = i.

        Exists when the law has a pole at z = 1 (an integrator) that the output sees; axes without
        one start from zero (their steady error then carries the load).
        """
        x = np.zeros(self.n_states)
        for j, (law, sl) in enumerate(zip(self.design.laws, self.blocks)):
            if law.order == 0:
                continue
            m = np.eye(law.order) - law.A
            _, s, vt = np.linalg.svd(m)
            tol = 1e-9 * max(1.0, s[0])
            null = vt[s <= tol]
            if null.size == 0:
                continue
            g = null @ law.C
            k = int(np.argmax(np.abs(g)))
            if abs(g[k]) < 1e-12:
                continue
            x[sl] = null[k] * (float(current[j]) / g[k])
        return x

    def can_preload(self) -> list[bool]:
        probe = self.preload_state(np.ones(self.channels))
        return [bool(np.any(probe[sl] != 0.0)) for sl in self.blocks]

    def reset(self, preload_current=None) -> None:
        """Clear the state; ``preload_current`` (A per axis) starts it at the integrator's steady state."""
        self.x = np.zeros(self.n_states) if preload_current is None else self.preload_state(preload_current)

    def update(self, sensor_voltage) -> np.ndarray:
        """One sample: probe voltages v_s (V) -> control currents i_c (A)."""
        v = np.asarray(sensor_voltage, dtype=float)
        if v.shape != (self.channels,):
            raise ValueError(f"sensor_voltage has {v.size} entries: accepted {self.channels}")
        e = self.setpoint - v
        x = self.x
        u = self.C @ x + self.D * e
        limit = self.current_limit
        out = np.clip(u, -limit, limit)
        x_next = self.A @ x + self.B @ e
        saturated = out != u
        if saturated.any():
            for j in np.flatnonzero(saturated):
                mode = self.integrators[j]
                if mode is None:
                    continue
                v, w = mode
                sl = self.blocks[j]
                step = float(w @ (x_next[sl] - x[sl]))          # the integrator's update d xi
                push = float(self.C[j, sl] @ v) * step           # its effect on the output
                if (u[j] > limit and push > 0) or (u[j] < -limit and push < 0):
                    x_next[sl] -= v * step       # hold the integrator: it would wind the axis further
        self.x = x_next
        return out

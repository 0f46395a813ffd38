"""The DAQ's instrument parameters: the `daq:` section of a YAML file, units in the key names.

``load_instruments()`` reads the ``daq:`` section of the bench's one parameter file
(``amb_params/paper.yaml``, or a file of the user's with the same layout), applies dotted
overrides (``{"daq.ni9215.sample_rate_hz": 100000}``), checks every value against its accepted
range and converts it to SI once. A refused value raises :class:`InstrumentParameterError` whose
message names the key, the value and the accepted range, e.g.::

    daq.ni9215.sample_rate_hz = 200000.0 is out of range: accepted (0, 100000] Hz

The same table (:data:`SPECS`) gives the ROS node its ParameterDescriptors (range, unit).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import Any, Mapping


from amb_params import DEFAULT_PARAMETERS_FILE, ParameterError, Section, read_parameter_tree

#: The instruments live in the `daq:` section of the bench's one parameter file.
DEFAULT_INSTRUMENTS_FILE = DEFAULT_PARAMETERS_FILE
SECTION = "daq"
_INF = math.inf


class InstrumentParameterError(ParameterError):
    """An instrument parameter is missing, of the wrong type or outside its accepted range."""


@dataclass(frozen=True)
class Spec:
    key: str            # dotted YAML key under `daq.`, unit in the name
    factor: float       # SI value = YAML value * factor
    low: float
    high: float
    unit: str           # unit of the YAML value (for messages and descriptors)
    description: str
    closed_low: bool = False
    kind: str = "float"  # float | int | bool

    @property
    def full_key(self) -> str:
        return f"{SECTION}.{self.key}"

    @property
    def name(self) -> str:
        """SI attribute name: the key without its unit suffix."""
        return self.key

    def range_text(self) -> str:
        if self.kind == "bool":
            return "true | false"
        lo = "[" if self.closed_low else "("
        return f"{lo}{self.low:g}, {self.high:g}]{' ' + self.unit if self.unit else ''}"

    def check(self, value) -> float | int:
        """The SI value of ``value`` (in the key's unit) or InstrumentParameterError."""
        where = f"{self.full_key} = {value!r}"
        if self.kind == "bool":
            if not isinstance(value, bool):
                raise InstrumentParameterError(f"{where} has the wrong type: accepted {self.range_text()}")
            return value
        if isinstance(value, str):
            try:
                value = float(value)   # PyYAML reads 1e-6 as a string
            except ValueError:
                pass
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise InstrumentParameterError(f"{where} has the wrong type: accepted a number in {self.range_text()}")
        v = float(value)
        if self.kind == "int" and v != int(v):
            raise InstrumentParameterError(f"{where} must be a whole number in {self.range_text()}")
        low_ok = v >= self.low if self.closed_low else v > self.low
        if not math.isfinite(v) or not low_ok or v > self.high:
            raise InstrumentParameterError(f"{where} is out of range: accepted {self.range_text()}")
        return int(v) if self.kind == "int" else v * self.factor


def _s(key, factor, low, high, unit, description, closed_low=False, kind="float"):
    return Spec(key, factor, low, high, unit, description, closed_low, kind)


def _flag(key, description):
    return Spec(key, 1.0, 0.0, 1.0, "", description, True, "bool")


SPECS: tuple[Spec, ...] = (
    _s("ni9215.sample_rate_hz", 1.0, 0.0, 100e3, "Hz", "NI-9215 sample rate per channel (board max 100 kS/s)"),
    _s("ni9215.range_V", 1.0, 0.0, 10.0, "V", "NI-9215 input range +-range (data sheet: 10 V)"),
    _s("ni9215.resolution_bits", 1.0, 1, 24, "bit", "ADC resolution (NI-9215: 16 bit)", True, "int"),
    _s("ni9215.noise_rms_mV", 1e-3, 0.0, 1e3, "mV", "ADC input noise (rms)", True),
    _s("ni9215.frame_period_ms", 1e-3, 0.0, 1e3, "ms", "sim time covered by one raw frame"),
    _s("stripe_sensors.stripes_rotor", 1.0, 1, 1000, "stripes/turn", "stripes on the shaft", True, "int"),
    _s("stripe_sensors.stripes_inner_race", 1.0, 1, 1000, "stripes/turn", "stripes per inner race", True, "int"),
    _s("stripe_sensors.stripes_intermediate_race", 1.0, 1, 1000, "stripes/turn",
       "stripes per intermediate race", True, "int"),
    _s("stripe_sensors.duty_cycle", 1.0, 0.0, 0.99, "", "reflective share of a stripe pitch"),
    _s("stripe_sensors.pulse_high_V", 1.0, 0.0, 10.0, "V", "detector output on a reflective stripe"),
    _s("stripe_sensors.threshold_V", 1.0, 0.0, 10.0, "V", "edge detection threshold"),
    _s("stripe_sensors.update_rate_hz", 1.0, 0.0, 100e3, "Hz", "speed estimate update rate"),
    _s("stripe_sensors.window_ms", 1e-3, 0.0, 1e4, "ms", "edge counting window of the speed estimate"),
    _s("stripe_sensors.timeout_ms", 1e-3, 0.0, 1e5, "ms", "no edge for this long: speed reads 0"),
    _flag("stripe_sensors.on_both_catcher_bearings", "stripe sensors on the races of both CBs (five "
          "sensors); false: the paper's three (rotor, left inner race, left intermediate race)"),
    _flag("stripe_sensors.quadrature", "a second stripe sensor a quarter pitch behind each, so /daq/speed "
          "is signed; false: single-track sensors (the paper's), speed magnitudes"),
    _s("ir_thermometer.surface_emissivity", 1.0, 0.0, 1.0, "", "emissivity of the measured spot"),
    _s("ir_thermometer.emissivity_setting", 1.0, 0.0, 1.0, "", "emissivity set on the instrument"),
    _s("ir_thermometer.time_constant_ms", 1e-3, 0.0, 1e5, "ms", "first-order response time (63 %)", True),
    _s("ir_thermometer.resolution_C", 1.0, 0.0, 10.0, "degC", "reading resolution (0 = none)", True),
    _s("ir_thermometer.update_rate_hz", 1.0, 0.0, 10e3, "Hz", "reading update rate"),
    _s("ir_thermometer.output_low_C", 1.0, -273.15, 3000.0, "degC", "temperature at 0 V analog output", True),
    _s("ir_thermometer.output_high_C", 1.0, -273.15, 3000.0, "degC", "temperature at 10 V analog output"),
    _flag("ir_thermometer.through_ni9215", "IR analog outputs sampled on NI-9215 channels; false: the "
          "paper's path, the thermometers' own readings (no channel)"),
)
SPEC = {s.key: s for s in SPECS}


def _si_name(key_tail: str) -> str:
    """`sample_rate_hz` -> `sample_rate`; unit suffixes are dropped for the SI attribute."""
    for suffix in ("_hz", "_V", "_mV", "_ms", "_C", "_bits"):
        if key_tail.endswith(suffix):
            return key_tail[: -len(suffix)]
    return key_tail


@dataclass(frozen=True)
class Instruments:
    """The DAQ's instrument parameters in SI (s, Hz, V, degC), grouped like the YAML section."""

    ni9215: Section
    stripe_sensors: Section
    ir_thermometer: Section
    raw: Mapping[str, Any]          # the YAML values (units in the keys), for bag metadata
    source: str

    def yaml_values(self) -> dict:
        """{dotted key: YAML value} of every parameter (for ROS parameters and records)."""
        out = {}
        for s in SPECS:
            group, tail = s.key.split(".")
            out[s.key] = self.raw[group][tail]
        return out


def _lookup(tree, dotted, source):
    node = tree
    for part in dotted.split("."):
        if not isinstance(node, Mapping) or part not in node:
            raise InstrumentParameterError(f"{SECTION}.{dotted} is missing from {source}")
        node = node[part]
    return node


def load_instruments(path: str | Path | None = None,
                     overrides: Mapping[str, Any] | None = None) -> Instruments:
    """Read the `daq:` section, apply overrides (keys with or without the `daq.` prefix), validate.

    Raises InstrumentParameterError naming key, value and accepted range.
    """
    path = Path(path) if path is not None else DEFAULT_INSTRUMENTS_FILE
    tree = read_parameter_tree(path, InstrumentParameterError, "instrument file")
    if not isinstance(tree.get(SECTION), dict):
        raise InstrumentParameterError(f"{path} has no `{SECTION}:` section")
    section = {g: dict(v) if isinstance(v, dict) else v for g, v in tree[SECTION].items()}
    for key, value in (overrides or {}).items():
        k = key[len(SECTION) + 1:] if key.startswith(SECTION + ".") else key
        if k not in SPEC:
            raise InstrumentParameterError(f"unknown instrument parameter {key!r}: accepted keys are "
                                           f"those of the `{SECTION}:` section of {path.name}")
        group, tail = k.split(".")
        section.setdefault(group, {})[tail] = value
    groups: dict[str, dict] = {}
    for s in SPECS:
        v = s.check(_lookup(section, s.key, str(path)))
        group, tail = s.key.split(".")
        groups.setdefault(group, {})[_si_name(tail)] = v
    inst = Instruments(**{g: Section(v) for g, v in groups.items()},
                       raw=MappingProxyType(section), source=str(path))
    _check_consistency(inst)
    return inst


#: Three NI-9215 boards of four channels (paper section 4).
NI9215_CHANNELS = 12


def analog_channels_needed(stripe_sensors, ir_thermometer) -> int:
    """NI-9215 channels the signal path takes: 4 probes, 1 or 2 per stripe sensor (quadrature),
    2 IR outputs when they go through the boards."""
    sensors = 5 if stripe_sensors.on_both_catcher_bearings else 3
    return 4 + sensors * (2 if stripe_sensors.quadrature else 1) + (2 if ir_thermometer.through_ni9215 else 0)


def _check_consistency(p: Instruments) -> None:
    st, ni, ir = p.stripe_sensors, p.ni9215, p.ir_thermometer
    needed = analog_channels_needed(st, ir)
    if needed > NI9215_CHANNELS:
        raise InstrumentParameterError(
            f"{SECTION}.stripe_sensors.quadrature = true needs {needed} NI-9215 channels with "
            f"stripe_sensors.on_both_catcher_bearings = {str(st.on_both_catcher_bearings).lower()} and "
            f"ir_thermometer.through_ni9215 = {str(ir.through_ni9215).lower()}: the three boards have "
            f"{NI9215_CHANNELS}; accepted with stripe_sensors.on_both_catcher_bearings = false "
            f"(the paper's three sensors)")
    if st.quadrature and not 0.25 < st.duty_cycle < 0.75:
        raise InstrumentParameterError(
            f"{SECTION}.stripe_sensors.duty_cycle = {p.raw['stripe_sensors']['duty_cycle']!r} cannot give "
            f"a quadrature pair its sense: accepted (0.25, 0.75) with stripe_sensors.quadrature = true")
    if st.pulse_high > ni.range:
        raise InstrumentParameterError(
            f"{SECTION}.stripe_sensors.pulse_high_V = {p.raw['stripe_sensors']['pulse_high_V']!r} exceeds "
            f"the NI-9215 input range: accepted (0, {ni.range:g}] V")
    if not st.threshold < st.pulse_high:
        raise InstrumentParameterError(
            f"{SECTION}.stripe_sensors.threshold_V = {p.raw['stripe_sensors']['threshold_V']!r} must lie "
            f"below pulse_high_V: accepted (0, {st.pulse_high:g}) V")
    if st.update_rate > ni.sample_rate:
        raise InstrumentParameterError(
            f"{SECTION}.stripe_sensors.update_rate_hz = {p.raw['stripe_sensors']['update_rate_hz']!r} "
            f"exceeds the sample rate: accepted (0, {ni.sample_rate:g}] Hz")
    if not ir.output_high > ir.output_low:
        raise InstrumentParameterError(
            f"{SECTION}.ir_thermometer.output_high_C = {p.raw['ir_thermometer']['output_high_C']!r} must "
            f"exceed output_low_C = {p.raw['ir_thermometer']['output_low_C']!r}: accepted "
            f"({ir.output_low:g}, 3000] degC")

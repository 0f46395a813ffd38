"""The bench's parameters: one YAML file with units in the key names, SI inside.

``load_parameters()`` reads ``paper.yaml`` (or a file of the user's), applies dotted overrides
(``{"contact.mu_dynamic": 0.05}``), checks every value against its accepted range and converts it
to SI exactly once. Everything downstream (model, controller, instruments, ROS nodes) reads the
returned :class:`Parameters` and never sees a millimetre or a gram.

An invalid value raises :class:`ParameterError`, whose message names the parameter (its YAML
key), the value and the accepted range, e.g.::

    rotor.mass_kg = -2.0 is out of range: accepted (0, inf) kg
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import Any, Mapping

import yaml

DEFAULT_PARAMETERS_FILE = Path(__file__).with_name("paper.yaml")

_INF = math.inf


class ParameterError(ValueError):
    """A parameter is missing, of the wrong type or outside its accepted range."""


@dataclass(frozen=True)
class _Spec:
    key: str            # dotted YAML key, units in the name
    name: str           # dotted SI name used in code
    factor: float       # SI value = YAML value * factor
    low: float          # accepted range (low, high)
    high: float
    unit: str           # unit of the YAML value, for messages
    closed_low: bool = False   # low itself accepted
    kind: str = "float"        # float | int | bool | choice
    choices: tuple = ()


def _f(key, name, factor, low, high, unit, closed_low=False):
    return _Spec(key, name, factor, low, high, unit, closed_low)


_POS = (0.0, _INF)
_SPECS: tuple[_Spec, ...] = (
    # rotor
    _f("rotor.mass_kg", "rotor.mass", 1.0, *_POS, "kg"),
    _f("rotor.transverse_moi_kg_mm2", "rotor.transverse_moi", 1e-6, *_POS, "kg*mm^2"),
    _f("rotor.polar_moi_kg_mm2", "rotor.polar_moi", 1e-6, *_POS, "kg*mm^2"),
    _f("rotor.unbalance_eccentricity_mm", "rotor.unbalance_eccentricity", 1e-3, 0.0, 1.0, "mm", True),
    _f("rotor.journal_radius_mm", "rotor.journal_radius", 1e-3, *_POS, "mm"),
    _f("rotor.amb_offset_m", "rotor.amb_offset", 1.0, *_POS, "m"),
    _f("rotor.cb_offset_m", "rotor.cb_offset", 1.0, *_POS, "m"),
    _f("rotor.sensor_offset_m", "rotor.sensor_offset", 1.0, *_POS, "m"),
    _f("rotor.spin_speed_hz", "rotor.spin_speed", 2.0 * math.pi, 0.0, 800.0, "Hz", True),
    # gravity
    _f("gravity.gx_m_s2", "gravity.gx", 1.0, -100.0, 100.0, "m/s^2", True),
    _f("gravity.gy_m_s2", "gravity.gy", 1.0, -100.0, 100.0, "m/s^2", True),
    # AMB
    _f("amb.pole_area_cm2", "amb.pole_area", 1e-4, *_POS, "cm^2"),
    _Spec("amb.turns", "amb.turns", 1.0, 0, 1e6, "turns", kind="int"),
    _f("amb.mu0_uH_per_m", "amb.mu0", 1e-6, *_POS, "uH/m"),
    _f("amb.air_gap_mm", "amb.air_gap", 1e-3, *_POS, "mm"),
    _f("amb.bias_current_A", "amb.bias_current", 1.0, 0.0, 50.0, "A", True),
    _f("amb.command_current_limit_per_bias", "amb.command_current_limit_per_bias", 1.0, 0.0, 100.0, "x I0"),
    _Spec("amb.force_model", "amb.force_model", 1.0, 0, 0, "", kind="choice", choices=("linear", "nonlinear")),
    _f("amb.saturation_flux_density_T", "amb.saturation_flux_density", 1.0, 0.0, 10.0, "T", True),
    _f("amb.saturation_knee_exponent", "amb.saturation_knee_exponent", 1.0, 6.0, 100.0, "", True),
    _f("amb.amplifier_voltage_limit_V", "amb.amplifier_voltage_limit", 1.0, 0.0, 1e4, "V", True),
    _f("amb.coil_resistance_ohm", "amb.coil_resistance", 1.0, 0.0, 1e3, "ohm", True),
    # controller
    _f("controller.Kp", "controller.kp", 1.0, 0.0, 1e3, "V/V", True),
    _f("controller.Ki_per_s", "controller.ki", 1.0, 0.0, 1e6, "1/s", True),
    _f("controller.Kd_s", "controller.kd", 1.0, 0.0, 1.0, "s", True),
    _f("controller.tau_d_s", "controller.tau_d", 1.0, *_POS, "s"),
    _f("controller.amplifier_gain_A_per_V", "controller.amplifier_gain", 1.0, *_POS, "A/V"),
    _f("controller.setpoint_V", "controller.setpoint", 1.0, -10.0, 10.0, "V", True),
    _f("controller.sample_rate_hz", "controller.sample_rate", 1.0, 1e3, 1e6, "Hz", True),
    _f("controller.current_limit_A", "controller.current_limit", 1.0, *_POS, "A"),
    _Spec("controller.cut_reference", "controller.cut_reference", 1.0, 0, 0, "", kind="choice",
          choices=("probe_centre", "mass_centre")),
    # probe
    _f("probe.sensitivity_V_per_mm", "probe.sensitivity", 1e3, *_POS, "V/mm"),
    _f("probe.noise_rms_mV", "probe.noise_rms", 1e-3, 0.0, 1e4, "mV", True),
    _f("probe.bandwidth_hz", "probe.bandwidth", 1.0, 0.0, 1e7, "Hz", True),
    # contact
    _f("contact.stiffness_N_per_m_10_9", "contact.stiffness", 1.0, *_POS, "N/m^(10/9)"),
    _f("contact.damping_factor_s_per_m", "contact.damping_factor", 1.0, 0.0, 1e4, "s/m", True),
    _f("contact.bore_radius_mm", "contact.bore_radius", 1e-3, *_POS, "mm"),
    _f("contact.mu_dynamic", "contact.mu_dynamic", 1.0, 0.0, 10.0, "", True),
    _f("contact.mu_static", "contact.mu_static", 1.0, 0.0, 10.0, "", True),
    # catcher bearing races
    _f("catcher_bearing.inner_race_mass_g", "cb.inner_race_mass", 1e-3, *_POS, "g"),
    _f("catcher_bearing.inner_race_polar_moi_kg_mm2", "cb.inner_race_polar_moi", 1e-6, *_POS, "kg*mm^2"),
    _f("catcher_bearing.intermediate_race_mass_g", "cb.intermediate_race_mass", 1e-3, *_POS, "g"),
    _f("catcher_bearing.intermediate_race_polar_moi_kg_mm2", "cb.intermediate_race_polar_moi", 1e-6,
       *_POS, "kg*mm^2"),
    _Spec("catcher_bearing.clearance_is_diametral", "cb.clearance_is_diametral", 1.0, 0, 1, "",
          kind="bool"),
    _Spec("catcher_bearing.palmgren_load", "cb.palmgren_load", 1.0, 0, 0, "", kind="choice",
          choices=("contact_force", "ball_load")),
    _f("catcher_bearing.drag_regularisation_speed_rad_s", "cb.drag_regularisation_speed", 1.0, *_POS,
       "rad/s"),
    # materials
    _f("materials.ball_modulus_GPa", "materials.ball_modulus", 1e9, *_POS, "GPa"),
    _f("materials.ball_poisson", "materials.ball_poisson", 1.0, 0.0, 0.5, "", True),
    _f("materials.race_modulus_GPa", "materials.race_modulus", 1e9, *_POS, "GPa"),
    _f("materials.race_poisson", "materials.race_poisson", 1.0, 0.0, 0.5, "", True),
    _f("materials.density_g_cm3", "materials.density", 1e3, *_POS, "g/cm^3"),
    # thermal
    _f("thermal.specific_heat_J_per_kg_K", "thermal.specific_heat", 1.0, *_POS, "J/(kg*K)"),
    _f("thermal.housing_mass_g", "thermal.housing_mass", 1e-3, *_POS, "g"),
    _f("thermal.inner_bearing_conductance_W_per_K", "thermal.inner_bearing_conductance", 1.0, *_POS, "W/K"),
    _f("thermal.outer_bearing_conductance_W_per_K", "thermal.outer_bearing_conductance", 1.0, *_POS, "W/K"),
    _f("thermal.housing_to_ambient_W_per_K", "thermal.housing_to_ambient", 1.0, *_POS, "W/K"),
    _f("thermal.ambient_C", "thermal.ambient", 1.0, -100.0, 500.0, "degC", True),
    _f("thermal.rub_heat_share_to_bearing", "thermal.rub_heat_share_to_bearing", 1.0, 0.0, 1.0, "", True),
    _f("thermal.drag_heat_share_to_inner_race", "thermal.drag_heat_share_to_inner_race", 1.0, 0.0, 1.0,
       "", True),
    # simulation
    _f("simulation.relative_tolerance", "simulation.rtol", 1.0, 1e-13, 1e-2, ""),
    _Spec("simulation.method", "simulation.method", 1.0, 0, 0, "", kind="choice",
          choices=("DOPRI5", "BS3", "DOP853", "VERNER65", "ROS34PW2", "HYBRID")),   # integrate.tableaus.METHODS
    _f("simulation.output_rate_hz", "simulation.output_rate", 1.0, 1e2, 1e7, "Hz", True),
    _f("simulation.levitation_s", "simulation.levitation", 1.0, 0.0, 100.0, "s", True),
)

_BEARING_SPECS: tuple[_Spec, ...] = (
    _Spec("bearings_side_by_side", "count", 1.0, 1, 16, "", True, kind="int"),
    _Spec("balls", "balls", 1.0, 3, 200, "", True, kind="int"),
    _f("ball_diameter_mm", "ball_diameter", 1e-3, *_POS, "mm"),
    _f("pitch_diameter_mm", "pitch_diameter", 1e-3, *_POS, "mm"),
    _f("ball_mass_mg", "ball_mass", 1e-6, 0.0, _INF, "mg", True),
    _f("clearance_um", "clearance_printed", 1e-6, 0.0, 1e4, "um", True),
    _f("damping_N_s_per_m", "damping", 1.0, 0.0, 1e7, "N*s/m", True),
    _f("static_load_rating_kN", "static_load_rating", 1e3, *_POS, "kN"),
    _f("groove_conformity_inner", "groove_conformity_inner", 1.0, 0.5, 1.0, ""),
    _f("groove_conformity_outer", "groove_conformity_outer", 1.0, 0.5, 1.0, ""),
    _f("palmgren_f1", "palmgren_f1", 1.0, 0.0, 1.0, "", True),
    _f("palmgren_f0", "palmgren_f0", 1.0, 0.0, 100.0, "", True),
    _f("viscosity_mm2_per_s", "viscosity", 1e-6, 0.0, 1e5, "mm^2/s", True),
)
for _layer in ("inner_bearing", "outer_bearing"):
    _SPECS += tuple(
        _Spec(f"catcher_bearing.{_layer}.{s.key}", f"cb.{_layer}.{s.name}", s.factor, s.low, s.high,
              s.unit, s.closed_low, s.kind, s.choices)
        for s in _BEARING_SPECS)


class Section(Mapping):
    """Read-only attribute/mapping view of one parameter group (SI values)."""

    def __init__(self, values: dict):
        object.__setattr__(self, "_values", values)

    def __getattr__(self, name):
        try:
            return self._values[name]
        except KeyError:
            raise AttributeError(name) from None

    def __setattr__(self, name, value):
        raise AttributeError("parameters are read-only; pass overrides to the loader")

    def __getitem__(self, name):
        return self._values[name]

    def __iter__(self):
        return iter(self._values)

    def __len__(self):
        return len(self._values)

    def __repr__(self):
        return f"Section({dict(self._values)!r})"


@dataclass(frozen=True)
class Parameters:
    """All bench parameters in SI, grouped like the YAML file.

    ``raw`` keeps the YAML values (units in the keys) for records and reports; ``source`` is the
    file they came from; ``overrides`` the dotted overrides applied on top.
    """

    rotor: Section
    gravity: Section
    amb: Section
    controller: Section
    probe: Section
    contact: Section
    cb: Section
    materials: Section
    thermal: Section
    simulation: Section
    raw: Mapping[str, Any]
    source: str
    overrides: Mapping[str, Any]

    # -- derived quantities used in several places (single definitions) -----------------------
    @property
    def radial_clearance(self) -> float:
        """Rotor-inner race radial clearance R_b - R_r (m), eq. 11."""
        return self.contact.bore_radius - self.rotor.journal_radius

    @property
    def command_current_limit(self) -> float:
        """Largest |i_c| (A) the plant accepts from a controller: amb.command_current_limit_per_bias x I0
        (eq. 2's linear law needs |i_c| <= I0)."""
        return self.amb.command_current_limit_per_bias * self.amb.bias_current

    def bearing_radial_clearance(self, layer: str) -> float:
        """Radial internal clearance of a bearing layer (m), used in eq. 19."""
        printed = self.cb[layer].clearance_printed
        return 0.5 * printed if self.cb.clearance_is_diametral else printed

    def raw_tree(self) -> dict:
        """A plain-dict deep copy of ``raw`` (the YAML values, units in the keys)."""
        return plain_tree(self.raw)

    def with_overrides(self, overrides: Mapping[str, Any]) -> "Parameters":
        """A copy with more dotted overrides applied (YAML keys and units)."""
        merged = dict(self.overrides)
        merged.update(overrides)
        return load_parameters(self.source, merged)


def plain_tree(tree):
    """A plain-dict (and list) deep copy of a read-only parameter tree."""
    if isinstance(tree, Mapping):
        return {k: plain_tree(v) for k, v in tree.items()}
    if isinstance(tree, (list, tuple)):
        return [plain_tree(v) for v in tree]
    return tree


def _lookup(tree: Mapping, dotted: str, source: str):
    node: Any = tree
    for part in dotted.split("."):
        if not isinstance(node, Mapping) or part not in node:
            raise ParameterError(f"{dotted} is missing from {source}")
        node = node[part]
    return node


def _set(tree: dict, dotted: str, value):
    parts = dotted.split(".")
    node = tree
    for part in parts[:-1]:
        node = node.setdefault(part, {})
    node[parts[-1]] = value


def _convert(spec: _Spec, value):
    where = f"{spec.key} = {value!r}"
    if spec.kind == "choice":
        if value not in spec.choices:
            raise ParameterError(f"{where} is not accepted: choose one of {', '.join(spec.choices)}")
        return value
    if spec.kind == "bool":
        if not isinstance(value, bool):
            raise ParameterError(f"{where} has the wrong type: accepted true or false")
        return value
    if isinstance(value, str):
        # YAML 1.1 (PyYAML) reads 1e-6 or 1.6e4 as strings; accept them as YAML 1.2 would
        try:
            value = float(value)
        except ValueError:
            pass
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParameterError(f"{where} has the wrong type: accepted a number"
                             f"{' (' + spec.unit + ')' if spec.unit else ''}")
    if spec.kind == "int" and int(value) != value:
        raise ParameterError(f"{where} must be a whole number in [{spec.low:g}, {spec.high:g}]")
    v = float(value)
    low_ok = v >= spec.low if spec.closed_low else v > spec.low
    if not math.isfinite(v) or not low_ok or v > spec.high:
        lo = "[" if spec.closed_low else "("
        raise ParameterError(f"{where} is out of range: accepted {lo}{spec.low:g}, {spec.high:g}]"
                             f"{' ' + spec.unit if spec.unit else ''}")
    return int(v) if spec.kind == "int" else v * spec.factor


def read_parameter_tree(path: Path, error=ParameterError, what: str = "parameter file") -> dict:
    """The YAML mapping of a parameter file; ``error`` (a ParameterError) says why it is unusable."""
    try:
        tree = yaml.safe_load(Path(path).read_text())
    except OSError as exc:
        raise error(f"cannot read {what} {path}: {exc.strerror}") from None
    except yaml.YAMLError as exc:
        raise error(f"{what} {path} is not valid YAML: {exc}") from None
    if not isinstance(tree, dict):
        raise error(f"{what} {path} must hold a mapping of sections")
    return tree


def load_parameters(path: str | Path | None = None,
                    overrides: Mapping[str, Any] | None = None) -> Parameters:
    """Read the YAML parameter file, apply dotted overrides, validate, convert to SI.

    Parameters
    ----------
    path : file to read; default ``paper.yaml`` beside this module (the paper's values).
    overrides : ``{"yaml.key_with_unit": value}`` applied on top of the file, in the file's units.

    Raises
    ------
    ParameterError naming the key, the value and the accepted range.
    """
    path = Path(path) if path is not None else DEFAULT_PARAMETERS_FILE
    tree = read_parameter_tree(path)
    known = {s.key for s in _SPECS}
    for key, value in (overrides or {}).items():
        if key not in known:
            raise ParameterError(f"unknown parameter {key!r}: accepted keys are those of {path.name}")
        _set(tree, key, value)

    groups: dict[str, dict] = {}
    for spec in _SPECS:
        value = _convert(spec, _lookup(tree, spec.key, str(path)))
        parts = spec.name.split(".")
        node = groups.setdefault(parts[0], {})
        for part in parts[1:-1]:
            node = node.setdefault(part, {})
        node[parts[-1]] = value

    def freeze(d):
        return Section({k: freeze(v) if isinstance(v, dict) else v for k, v in d.items()})

    p = Parameters(**{k: freeze(v) for k, v in groups.items()}, raw=MappingProxyType(tree),
                   source=str(path), overrides=MappingProxyType(dict(overrides or {})))
    _check_consistency(p)
    return p


#: Samples per revolution the power-cut trigger's one-revolution fit accepts
#: (amb_control.synchronous.MIN_SAMPLES, MAX_SAMPLES; tests/physics/test_cut_trigger.py checks they agree).
TRIGGER_SAMPLES_PER_REVOLUTION = (8, 1 << 22)


def _check_consistency(p: Parameters) -> None:
    """Relations between parameters that single ranges cannot express."""
    spin_hz = p.rotor.spin_speed / (2.0 * math.pi)
    lo, hi = TRIGGER_SAMPLES_PER_REVOLUTION
    if spin_hz > 0 and not lo <= round(p.controller.sample_rate / spin_hz) <= hi:
        raise ParameterError(
            f"rotor.spin_speed_hz = {p.raw['rotor']['spin_speed_hz']!r} at controller.sample_rate_hz = "
            f"{p.raw['controller']['sample_rate_hz']!r} gives {p.controller.sample_rate / spin_hz:.3g} samples per "
            f"revolution: the power-cut trigger accepts [{lo}, {hi}]")
    if p.radial_clearance <= 0.0:
        raise ParameterError(
            f"contact.bore_radius_mm = {p.raw['contact']['bore_radius_mm']!r} must exceed "
            f"rotor.journal_radius_mm = {p.raw['rotor']['journal_radius_mm']!r} (zero or negative clearance)")
    if p.contact.mu_static < p.contact.mu_dynamic:
        raise ParameterError(
            f"contact.mu_static = {p.contact.mu_static!r} must be >= contact.mu_dynamic = "
            f"{p.contact.mu_dynamic!r}")
    for layer in ("inner_bearing", "outer_bearing"):
        b = p.cb[layer]
        if b.ball_diameter >= b.pitch_diameter:
            raise ParameterError(
                f"catcher_bearing.{layer}.ball_diameter_mm must be smaller than pitch_diameter_mm")
    if not (p.rotor.sensor_offset > 0 and p.rotor.amb_offset > 0):
        raise ParameterError("rotor offsets must be positive")

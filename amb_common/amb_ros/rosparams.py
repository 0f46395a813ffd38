"""ROS parameters of the bench's nodes: one table per node, declared with full descriptors.

Every parameter has a type, a description that ends with its unit, a range (numbers) or a list
of accepted values (strings), and ``read_only`` when it is structural (it shapes the model or the
loop and cannot change while running). :func:`declare` checks the values coming from the
parameters file *before* declaring and raises :class:`StartupError` with one line naming the
parameter, the value and the accepted range; nodes print that line and exit non-zero. At run
time rclpy refuses out-of-range values and read-only changes with a reason, the node's own
checks (choices, cross-checks) are added by :func:`install_set_callback`; a refused value leaves
the old one in place.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Callable

import yaml
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType,
                                SetParametersResult)
from rclpy.parameter import Parameter

from amb_params import ParameterError, load_parameters

_TYPES = {
    float: ParameterType.PARAMETER_DOUBLE,
    int: ParameterType.PARAMETER_INTEGER,
    bool: ParameterType.PARAMETER_BOOL,
    str: ParameterType.PARAMETER_STRING,
    list: ParameterType.PARAMETER_STRING_ARRAY,
}
_TYPE_NAMES = {float: "double", int: "integer", bool: "bool", str: "string", list: "string array"}


class StartupError(RuntimeError):
    """A node cannot start; the message is the one line it prints before exiting non-zero."""


@dataclass
class Spec:
    """One parameter: name, type (float, int, bool, str or list of str), default, unit, text.

    ``low``/``high`` bound numbers (closed range), ``choices`` strings; ``read_only`` for
    structural parameters.
    """

    name: str
    kind: type
    default: Any
    unit: str
    text: str
    low: float | None = None
    high: float | None = None
    choices: tuple = ()
    read_only: bool = False
    extra: dict = field(default_factory=dict)

    def accepted(self) -> str:
        if self.choices:
            return "accepted " + " | ".join(self.choices)
        if self.low is not None:
            unit = f" {self.unit}" if self.unit and self.unit != "1" else ""
            return f"accepted [{self.low:g}, {self.high:g}]{unit}"
        return f"accepted a {_TYPE_NAMES[self.kind]}"

    def descriptor(self) -> ParameterDescriptor:
        unit = f" [{self.unit}]" if self.unit else ""
        d = ParameterDescriptor(name=self.name, type=_TYPES[self.kind],
                                description=f"{self.text}{unit}", read_only=self.read_only)
        if self.kind is float and self.low is not None:
            d.floating_point_range = [FloatingPointRange(from_value=float(self.low), to_value=float(self.high),
                                                         step=0.0)]
        if self.kind is int and self.low is not None:
            d.integer_range = [IntegerRange(from_value=int(self.low), to_value=int(self.high), step=1)]
        if self.choices:
            d.additional_constraints = "one of: " + ", ".join(self.choices)
        return d

    def check(self, value) -> str | None:
        """None if ``value`` is acceptable, else the one-line reason."""
        if self.kind is float:
            ok_type = isinstance(value, (int, float)) and not isinstance(value, bool)
        elif self.kind is int:
            ok_type = isinstance(value, int) and not isinstance(value, bool)
        elif self.kind is list:
            ok_type = isinstance(value, (list, tuple)) and all(isinstance(v, str) for v in value)
        else:
            ok_type = isinstance(value, self.kind)
        if not ok_type:
            return (f"parameter '{self.name}' = {value!r} has the wrong type: expected "
                    f"{_TYPE_NAMES[self.kind]}; {self.accepted()}")
        if self.kind in (float, int) and self.low is not None:
            if not (math.isfinite(value) and self.low <= value <= self.high):
                return f"parameter '{self.name}' = {value!r} is out of range: {self.accepted()}"
        if self.choices and value not in self.choices:
            return f"parameter '{self.name}' = {value!r} is not accepted: {self.accepted()}"
        return None


def _override_value(node, name):
    overrides = getattr(node, "_parameter_overrides", {})   # rclpy keeps the file's values here
    p = overrides.get(name)
    return None if p is None else p.value


def declare(node, specs: list[Spec]) -> dict:
    """Declare ``specs`` on ``node`` (values from the parameters file or the defaults).

    Integers given for double parameters are accepted (2 means 2.0). Raises
    :class:`StartupError` with one line for the first bad value.
    """
    values = {}
    overrides = getattr(node, "_parameter_overrides", {})
    for spec in specs:
        raw = _override_value(node, spec.name)
        if raw is not None:
            if spec.kind is float and isinstance(raw, int) and not isinstance(raw, bool):
                raw = float(raw)
                overrides[spec.name] = Parameter(spec.name, Parameter.Type.DOUBLE, raw)
            if spec.kind is list and isinstance(raw, (list, tuple)) and len(raw) == 0:
                raw = []
            reason = spec.check(list(raw) if spec.kind is list and isinstance(raw, (list, tuple)) else raw)
            if reason:
                raise StartupError(reason)
        default = spec.default
        if spec.kind is list:
            default = list(default)
            # an empty list has no type for rclpy: declare the type, then the value
            if not default:
                try:
                    p = node.declare_parameter(spec.name, Parameter.Type.STRING_ARRAY, spec.descriptor())
                except Exception as exc:
                    raise StartupError(f"parameter '{spec.name}': {exc}; {spec.accepted()}") from None
                values[spec.name] = list(p.value) if p.value is not None else []
                continue
        try:
            p = node.declare_parameter(spec.name, default, spec.descriptor())
        except Exception as exc:   # rclpy's own checks (type, range) as a last resort
            raise StartupError(f"parameter '{spec.name}': {exc}; {spec.accepted()}") from None
        v = p.value
        values[spec.name] = list(v) if spec.kind is list and v is not None else v
    return values


def install_set_callback(node, specs: list[Spec], apply: Callable[[dict], None],
                         cross_check: Callable[[dict], str | None] | None = None) -> None:
    """Refuse bad run-time changes with a reason; ``apply(changes)`` takes the accepted ones.

    ``cross_check(proposed_values)`` may refuse combinations (returns the reason or None). An
    integer for a double parameter is taken as that double (:func:`integers_as_doubles`).
    """
    table = {s.name: s for s in specs}

    def on_set(params):
        proposed = {}
        for p in params:
            spec = table.get(p.name)
            if spec is None:
                continue
            value = p.value
            if spec.kind is list and value is not None:
                value = list(value)
            reason = spec.check(value)
            if reason:
                return SetParametersResult(successful=False, reason=reason + "; the old value is kept")
            proposed[p.name] = value
        if cross_check is not None and proposed:
            reason = cross_check(proposed)
            if reason:
                return SetParametersResult(successful=False, reason=reason + "; the old value is kept")
        return SetParametersResult(successful=True)

    def post_set(params):
        changes = {p.name: p.value for p in params if p.name in table}
        if changes:
            apply(changes)

    integers_as_doubles(node)
    node.add_on_set_parameters_callback(on_set)
    node.add_post_set_parameters_callback(post_set)


def integers_as_doubles(node) -> None:
    """Take an integer given for a declared double parameter as that double, at run time.

    ``ros2 param set /amb/controller_node kp 3`` sends an integer; rclpy compares its type with the
    declared one before any callback and refuses it. A pre-set callback (it runs before that
    comparison) turns it into 3.0, as the parameters file does (:func:`declare`); the range and
    the node's own checks then apply as for any double. Installed once per node: rclpy
    concatenates what every pre-set callback returns.
    """
    if getattr(node, "_amb_integers_as_doubles", False):
        return
    node._amb_integers_as_doubles = True

    def pre_set(params):
        out = []
        for p in params:
            if (p.type_ == Parameter.Type.INTEGER and node.has_parameter(p.name)
                    and node.describe_parameter(p.name).type == ParameterType.PARAMETER_DOUBLE):
                p = Parameter(p.name, Parameter.Type.DOUBLE, float(p.value))
            out.append(p)
        return out

    node.add_pre_set_parameters_callback(pre_set)


def physics_overrides(entries: list[str]) -> dict:
    """``["contact.mu_dynamic=0.05", ...]`` -> {key: value} (values parsed as YAML scalars)."""
    out = {}
    for entry in entries:
        if not entry.strip():
            continue            # [""] is how a ROS parameters file spells an empty list
        if "=" not in entry:
            raise StartupError(f"parameter 'physics_overrides' entry {entry!r} is not accepted: "
                               f"expected 'yaml.key=value', e.g. 'contact.mu_dynamic=0.05'")
        key, text = entry.split("=", 1)
        out[key.strip()] = yaml.safe_load(text)
    return out


def load_physics(values: dict):
    """The physics parameters named by a node's ``physics_file``/``physics_overrides``."""
    try:
        return load_parameters(values.get("physics_file") or None,
                               physics_overrides(values.get("physics_overrides") or []))
    except ParameterError as exc:
        raise StartupError(f"physics parameters: {exc}") from None


def physics_specs() -> list[Spec]:
    """The two parameters every bench node shares to read the same physics YAML."""
    return [
        Spec("physics_file", str, "", "", "physics parameters YAML (amb_params format); empty = the "
             "paper's defaults (amb_params/paper.yaml)", read_only=True),
        Spec("physics_overrides", list, [], "", "overrides of the physics file, 'yaml.key=value' in "
             "the file's units, e.g. 'contact.mu_dynamic=0.05'", read_only=True),
    ]

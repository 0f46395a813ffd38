"""What a calibration fits to: the figures of a recording, or a YAML of target figures.

A targets file (every figure with its standard uncertainty, in the figure's unit)::

    catcher: ddcb                 # optional (default ddcb; --catcher overrides)
    after_drop_s: 0.3             # optional: length of the model's drops after the cut (s)
    figures:
      t_bi_s: {value: 0.04, sigma: 0.005}
      t_bo_s: {value: 0.15, sigma: 0.02}
      speed_ratio: {value: 0.17, sigma: 0.02}

A bag (:func:`amb_daq.calibrate.figures.bag_figures`) gives the figures of the one drop it
recorded; their uncertainty is the model's own scatter from seed to seed (a chaotic drop is one
draw of the ensemble), so its ``sigma`` is None here and the fit uses the ensemble's.
Problems raise :class:`TargetsError`, one line naming the entry, the value and what is accepted.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from .spec import FIGURES

TARGET_KEYS = ("catcher", "after_drop_s", "figures")
CATCHERS = ("ddcb", "sdcb")
#: longest model drop a calibration runs per evaluation (s)
MAX_AFTER_DROP_S = 2.0
#: a recording's model drops are at least this long: t_bo and the speed ratio need 0.15 s
MIN_AFTER_DROP_S = 0.16


class TargetsError(ValueError):
    """The source cannot be calibrated to (one line)."""


@dataclass
class Targets:
    """Figures to reach: {name: (value, sigma or None)}; ``recording``: the bag's traces."""

    source: str
    kind: str                                   # "bag" or "targets"
    catcher: str | None
    after_drop_s: float | None
    figures: dict
    instruments: dict = field(default_factory=dict)
    recording: dict | None = None


def _number(entry, v):
    if isinstance(v, str):
        try:
            v = float(v)
        except ValueError:
            pass
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise TargetsError(f"{entry} = {v!r} is not accepted: a finite number")
    return float(v)


def load_targets_file(path: Path) -> Targets:
    try:
        doc = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise TargetsError(f"{path} cannot be read as YAML: {str(exc).splitlines()[0]}") from None
    if not isinstance(doc, dict):
        raise TargetsError(f"{path}: a mapping with {', '.join(TARGET_KEYS)} is accepted, not {type(doc).__name__}")
    for key in doc:
        if key not in TARGET_KEYS:
            raise TargetsError(f"{path}: unknown key {key!r}: accepted {', '.join(TARGET_KEYS)}")
    catcher = doc.get("catcher")
    if catcher is not None and catcher not in CATCHERS:
        raise TargetsError(f"{path}: catcher = {catcher!r} is not accepted: {' or '.join(CATCHERS)}")
    after = doc.get("after_drop_s")
    if after is not None:
        after = _number(f"{path}: after_drop_s", after)
        if not MIN_AFTER_DROP_S <= after <= MAX_AFTER_DROP_S:
            raise TargetsError(f"{path}: after_drop_s = {after:g} is out of range: accepted "
                               f"{MIN_AFTER_DROP_S:g}..{MAX_AFTER_DROP_S:g} s")
    figs = doc.get("figures")
    if not isinstance(figs, dict) or not figs:
        raise TargetsError(f"{path}: figures = {figs!r}: accepted a mapping of figure names "
                           f"({', '.join(FIGURES)}) to {{value, sigma}}")
    out = {}
    for name, spec in figs.items():
        entry = f"{path}: figures.{name}"
        if name not in FIGURES:
            raise TargetsError(f"{entry} is not a figure: accepted {', '.join(FIGURES)}")
        if not isinstance(spec, dict) or "value" not in spec:
            raise TargetsError(f"{entry} = {spec!r}: accepted {{value: V, sigma: S}}")
        if "sigma" not in spec or spec["sigma"] is None:
            raise TargetsError(f"{entry} has no uncertainty: give sigma > 0 (its standard uncertainty)")
        extra = set(spec) - {"value", "sigma"}
        if extra:
            raise TargetsError(f"{entry}: unknown key {sorted(extra)[0]!r}: accepted value, sigma")
        value = _number(f"{entry}.value", spec["value"])
        sigma = _number(f"{entry}.sigma", spec["sigma"])
        if not sigma > 0:
            raise TargetsError(f"{entry}.sigma = {sigma:g} is out of range: accepted > 0")
        out[name] = (value, sigma)
    return Targets(str(path), "targets", catcher, after, out)


def load_bag_targets(path: Path) -> Targets:
    # here, not at the top: the bag reader (rosbags) and amb-analyze's metrics are needed for a
    # bag only, and a targets file is then checked without loading them (cli.py)
    from .figures import RecordingError, bag_figures, recording_instruments, recording_length_s, traces
    try:
        figs, run = bag_figures(path)
    except RecordingError as exc:
        raise TargetsError(str(exc)) from None
    length = recording_length_s(run)
    if length < MIN_AFTER_DROP_S:
        raise TargetsError(f"{path} holds {length:.3f} s after the power cut: a calibration needs at least "
                           f"{MIN_AFTER_DROP_S:g} s (t_bo and the speed ratio are fitted from 0.05 s on)")
    shown = {k: (v, None) for k, v in figs.items() if math.isfinite(v)}
    if not shown:
        raise TargetsError(f"{path}: no figure can be read from its DAQ channels")
    catcher = run.catcher if run.catcher in CATCHERS else None
    inst = recording_instruments(run)
    return Targets(str(path), "bag", catcher, min(length, MAX_AFTER_DROP_S), shown, inst.yaml_values(),
                   traces(run, min(length, MAX_AFTER_DROP_S)))


def load_source(source) -> Targets:
    """A bag directory or a targets YAML file (module docstring); TargetsError otherwise."""
    path = Path(source)
    if path.is_dir():
        return load_bag_targets(path)
    if path.is_file():
        return load_targets_file(path)
    raise TargetsError(f"SOURCE {source}: no such bag directory or targets file")

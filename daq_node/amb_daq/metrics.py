"""The drop metrics of MODEL.md section 10, from plain arrays (ROS-free, no bag access).

Every function takes time histories (s, SI) and the power-cut time ``t_cut``; times in results
are relative to the cut. ``amb-analyze`` feeds them with what it read from a bag; the lead's
``amb-drop`` can feed them with a :class:`amb_plant.scenario.DropResult` (``drop_metrics``).

Definitions (the paper's, made precise here):

- peak contact force: max normal force F_n of the CB over 0-0.2 s after the cut;
- peak journal radius: max |journal centre| at the CB plane after the first 10 ms ("vibration");
- orbit angular range: the smallest arc holding every journal angle atan2(y, x) at which the
  journal touches the CB (F_n > 0) in 0-0.2 s = 360 deg minus the largest empty gap;
- inner-race spin-up time t_bi: first time the inner race's surface speed R_b w_bi reaches
  within 1 % of the journal's R_r w;
- intermediate-race spin-up time t_bo: first time w_bo reaches 95 % of its mean over the last
  0.1 s of the record; speed ratio: mean w_bo / mean w_bi over that last 0.1 s;
- rub and bearing heat at 0.2 s: E_r = 1/2 int H_r, E_b = int H_b (eq. 23) at t_cut + 0.2 s;
- max temperature rise: max T - T(t_cut) of the inner race over the record.
"""
from __future__ import annotations

import math
from typing import Mapping

import numpy as np

from amb_plant import metrics as plant_metrics
from amb_plant.metrics import PAPER  # noqa: F401  (the paper's values: one definition)

# The computations are amb_plant.metrics' (one implementation for amb-drop and amb-analyze);
# this module only adapts them to absolute times with a cut time and to nan for "not there".


def _nan(v):
    return math.nan if v is None else float(v)


def _rel(t, t_cut):
    return np.asarray(t, dtype=float) - t_cut


def peak_contact_force(t, normal_force, t_cut, window=(0.0, 0.2)):
    """(peak F_n in N, its time after the cut in s) within ``window`` after the cut."""
    tr = _rel(t, t_cut)
    f = np.asarray(normal_force, dtype=float)
    m = (tr >= window[0]) & (tr <= window[1])
    if not m.any():
        return math.nan, math.nan
    i = int(np.argmax(np.where(m, f, -np.inf)))
    return _nan(plant_metrics.peak(tr, f, *window)), float(tr[i])


def peak_journal_radius(t, x, y, t_cut, after=0.01, end=math.inf):
    """Max journal-centre radius (m) from ``after`` s after the cut to ``end``."""
    return _nan(plant_metrics.peak(_rel(t, t_cut), np.hypot(np.asarray(x), np.asarray(y)), after, end))


def orbit_angular_range(t, x, y, normal_force, t_cut, window=(0.0, 0.2)):
    """Angular range (deg) of the journal positions in contact (F_n > 0) within ``window``."""
    v = plant_metrics.orbit_angular_range_deg(_rel(t, t_cut), np.asarray(x), np.asarray(y),
                                              np.asarray(normal_force) > 0, *window)
    return 0.0 if v is None else v


def inner_race_spin_up_time(t, rotor_speed, inner_speed, t_cut, journal_radius, bore_radius, tol=0.01):
    """First time after the cut (s) at which R_b w_bi is within ``tol`` of R_r w; nan if never."""
    return _nan(plant_metrics.inner_race_spinup_time(_rel(t, t_cut), np.asarray(rotor_speed, dtype=float),
                                                     np.asarray(inner_speed, dtype=float), journal_radius,
                                                     bore_radius, tol))


def intermediate_race_spin_up_time(t, intermediate_speed, t_cut, last=0.1, fraction=0.95, inner_speed=None):
    """First time after the cut (s) the intermediate race reaches ``fraction`` of its mean over
    the last ``last`` s of the record; nan if it does not turn (SDCB)."""
    w = np.asarray(intermediate_speed, dtype=float)
    inner = w if inner_speed is None else np.asarray(inner_speed, dtype=float)
    t_up, _ = plant_metrics.intermediate_spinup_time_and_ratio(_rel(t, t_cut), inner, w, last, fraction)
    return _nan(t_up)


def speed_ratio(t, numerator_speed, denominator_speed, last=0.1):
    """mean(numerator) / mean(denominator) over the last ``last`` s of the record."""
    tr = _rel(t, 0.0)
    _, ratio = plant_metrics.intermediate_spinup_time_and_ratio(
        tr - tr[0], np.asarray(denominator_speed, dtype=float), np.asarray(numerator_speed, dtype=float), last)
    return _nan(ratio)


def value_at(t, values, t_cut, at=0.2):
    """values interpolated at t_cut + at (nan if the record ends before)."""
    return _nan(plant_metrics.value_at(_rel(t, t_cut), np.asarray(values, dtype=float), at))


def max_temperature_rise(t, temperature, t_cut):
    """max T - T(t_cut) after the cut (K)."""
    return _nan(plant_metrics.temperature_rise(_rel(t, t_cut), np.asarray(temperature, dtype=float)))


def drop_metrics(t, col: Mapping[str, np.ndarray], t_cut, journal_radius, bore_radius, cb="left",
                 force_window=0.2, heat_at=0.2) -> dict:
    """All metrics of one CB from truth columns (names of amb_plant.truth.TRUTH_COLUMNS)."""
    def c(name):
        return np.asarray(col[f"{cb}_{name}"], dtype=float)
    f_peak, f_time = peak_contact_force(t, c("normal_force"), t_cut, (0.0, force_window))
    return {
        "peak_contact_force_N": f_peak,
        "peak_contact_force_time_s": f_time,
        "peak_journal_radius_m": peak_journal_radius(t, c("journal_x"), c("journal_y"), t_cut),
        "orbit_angular_range_deg": orbit_angular_range(t, c("journal_x"), c("journal_y"),
                                                       c("normal_force"), t_cut, (0.0, force_window)),
        "inner_race_spin_up_s": inner_race_spin_up_time(t, col["rotor_speed"], c("inner_race_speed"), t_cut,
                                                        journal_radius, bore_radius),
        "intermediate_race_spin_up_s": intermediate_race_spin_up_time(t, c("intermediate_race_speed"), t_cut,
                                                                      inner_speed=c("inner_race_speed")),
        "intermediate_to_inner_speed_ratio": speed_ratio(t, c("intermediate_race_speed"),
                                                         c("inner_race_speed")),
        "rub_heat_0_2s_J": value_at(t, c("rub_heat"), t_cut, heat_at),
        "bearing_heat_0_2s_J": value_at(t, c("bearing_heat"), t_cut, heat_at),
        "max_temperature_rise_K": max_temperature_rise(t, c("inner_race_temperature"), t_cut),
        "record_after_cut_s": float(np.asarray(t)[-1] - t_cut),
    }


RATIO_KEYS = {
    "peak_contact_force_N": "ratio_peak_contact_force",
    "peak_journal_radius_m": "ratio_peak_journal_radius",
    "rub_heat_0_2s_J": "ratio_rub_heat_0_2s",
    "max_temperature_rise_K": "ratio_max_temperature_rise",
    "orbit_angular_range_deg": "ratio_orbit_angular_range",
}


def ddcb_sdcb_ratios(ddcb: Mapping, sdcb: Mapping) -> dict:
    """DDCB / SDCB ratios of the metrics the paper compares."""
    out = {}
    for k, name in RATIO_KEYS.items():
        a, b = ddcb.get(k, math.nan), sdcb.get(k, math.nan)
        out[name] = float(a / b) if b not in (0, 0.0) and not math.isnan(b) else math.nan
    return out

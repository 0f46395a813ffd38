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

#: The paper's reported values (MODEL.md section 10), for the report's "paper" column.
PAPER = {
    "orbit_angular_range_deg": {"ddcb": 120.0, "sdcb": 270.0},
    "ratio_peak_journal_radius": 0.70,          # "vibration amplitude ~30 % lower with DDCB"
    "ratio_peak_contact_force": (0.70, 0.80),   # "maximum contact force 20-30 % lower"
    "inner_race_spin_up_s": {"sim": 0.06, "experiment": 0.04},
    "intermediate_race_spin_up_s": {"sim": 0.2, "experiment": 0.15},
    "intermediate_to_inner_speed_ratio": 0.17,
    "ratio_rub_heat_0_2s": 0.75,
    "ratio_max_temperature_rise": 0.50,         # experiment
}


def _window(t, t_cut, start, end):
    t = np.asarray(t, dtype=float)
    return (t >= t_cut + start) & (t <= t_cut + end)


def peak_contact_force(t, normal_force, t_cut, window=(0.0, 0.2)):
    """(peak F_n in N, its time after the cut in s) within ``window`` after the cut."""
    m = _window(t, t_cut, *window)
    if not m.any():
        return math.nan, math.nan
    f = np.asarray(normal_force, dtype=float)[m]
    i = int(np.argmax(f))
    return float(f[i]), float(np.asarray(t)[m][i] - t_cut)


def peak_journal_radius(t, x, y, t_cut, after=0.01, end=math.inf):
    """Max journal-centre radius (m) from ``after`` s after the cut to ``end``."""
    m = _window(t, t_cut, after, end)
    if not m.any():
        return math.nan
    return float(np.max(np.hypot(np.asarray(x)[m], np.asarray(y)[m])))


def orbit_angular_range(t, x, y, normal_force, t_cut, window=(0.0, 0.2)):
    """Angular range (deg) of the journal positions in contact (F_n > 0) within ``window``."""
    m = _window(t, t_cut, *window) & (np.asarray(normal_force) > 0)
    if m.sum() < 2:
        return 0.0
    ang = np.sort(np.mod(np.arctan2(np.asarray(y)[m], np.asarray(x)[m]), 2 * math.pi))
    gaps = np.diff(np.concatenate((ang, [ang[0] + 2 * math.pi])))
    return float(math.degrees(2 * math.pi - gaps.max()))


def inner_race_spin_up_time(t, rotor_speed, inner_speed, t_cut, journal_radius, bore_radius, tol=0.01):
    """First time after the cut (s) at which R_b w_bi >= (1 - tol) R_r w; nan if never."""
    t = np.asarray(t, dtype=float)
    m = t >= t_cut
    surf_race = bore_radius * np.asarray(inner_speed, dtype=float)[m]
    surf_journal = journal_radius * np.asarray(rotor_speed, dtype=float)[m]
    hit = np.flatnonzero(surf_race >= (1.0 - tol) * surf_journal)
    return float(t[m][hit[0]] - t_cut) if hit.size else math.nan


def intermediate_race_spin_up_time(t, intermediate_speed, t_cut, last=0.1, fraction=0.95):
    """First time after the cut (s) the intermediate race reaches ``fraction`` of its mean over
    the last ``last`` s of the record; nan if it does not turn (SDCB)."""
    t = np.asarray(t, dtype=float)
    w = np.asarray(intermediate_speed, dtype=float)
    tail = t >= t[-1] - last
    ref = float(np.mean(w[tail])) if tail.any() else 0.0
    if not ref > 0:
        return math.nan
    m = t >= t_cut
    hit = np.flatnonzero(w[m] >= fraction * ref)
    return float(t[m][hit[0]] - t_cut) if hit.size else math.nan


def speed_ratio(t, numerator_speed, denominator_speed, last=0.1):
    """mean(numerator) / mean(denominator) over the last ``last`` s of the record."""
    t = np.asarray(t, dtype=float)
    tail = t >= t[-1] - last
    den = float(np.mean(np.asarray(denominator_speed)[tail]))
    return float(np.mean(np.asarray(numerator_speed)[tail])) / den if den != 0 else math.nan


def value_at(t, values, t_cut, at=0.2):
    """values interpolated at t_cut + at (nan if the record ends before)."""
    t = np.asarray(t, dtype=float)
    if t.size == 0 or t[-1] < t_cut + at - 1e-9:
        return math.nan
    return float(np.interp(t_cut + at, t, np.asarray(values, dtype=float)))


def max_temperature_rise(t, temperature, t_cut):
    """max T - T(t_cut) after the cut (K)."""
    t = np.asarray(t, dtype=float)
    T = np.asarray(temperature, dtype=float)
    m = t >= t_cut
    if not m.any():
        return math.nan
    return float(T[m].max() - np.interp(t_cut, t, T))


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
        "intermediate_race_spin_up_s": intermediate_race_spin_up_time(t, c("intermediate_race_speed"), t_cut),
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

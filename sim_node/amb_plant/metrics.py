"""Figures of merit of a drop (MODEL.md section 10), from truth time histories.

Every function takes plain arrays: times relative to the power cut (s) and columns of
:data:`amb_plant.truth.TRUTH_COLUMNS`, so the same code serves ``amb-drop`` (in-process
histories) and the bag analysis (histories read back from a bag). ``None`` marks a quantity that
does not apply (e.g. the intermediate race of an SDCB) or that the record is too short for.
"""
from __future__ import annotations

import math

import numpy as np

from .truth import COLUMN

#: The paper's reported values (MODEL.md section 10), the reports' "paper" columns.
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


def _first_time(t, condition):
    idx = np.flatnonzero(condition)
    return float(t[idx[0]]) if idx.size else None


def peak(t, values, t0=0.0, t1=math.inf):
    """Largest value in the window t0 <= t <= t1 (None when the window is empty)."""
    m = (t >= t0) & (t <= t1)
    return float(np.max(values[m])) if np.any(m) else None


def orbit_angular_range_deg(t, x, y, in_contact, t0=0.0, t1=0.2):
    """Angular extent (deg) of the journal centre while in contact: 360 minus the largest gap
    between the sorted polar angles of the contact points (the smallest arc holding them all)."""
    m = (t >= t0) & (t <= t1) & in_contact
    if np.count_nonzero(m) < 2:
        return 0.0 if np.any(m) else None
    ang = np.sort(np.mod(np.degrees(np.arctan2(y[m], x[m])), 360.0))
    gaps = np.diff(np.concatenate([ang, [ang[0] + 360.0]]))
    return float(360.0 - gaps.max())


def inner_race_spinup_time(t, rotor_speed, inner_race_speed, journal_radius, bore_radius, tol=0.01):
    """First time the inner race's surface speed R_b w_bi is within ``tol`` of the journal's R_r w."""
    journal = journal_radius * rotor_speed
    race = bore_radius * inner_race_speed
    return _first_time(t, (t >= 0) & (np.abs(journal - race) <= tol * np.abs(journal)))


def intermediate_spinup_time_and_ratio(t, inner_race_speed, mid_race_speed, window=0.1, level=0.95):
    """(first time w_bo reaches ``level`` of its mean over the last ``window`` s,
    mean w_bo / mean w_bi over that window). (None, None) if w_bo never moves or the record is
    shorter than the window."""
    if t.size == 0 or t[-1] - max(t[0], 0.0) < window:
        return None, None
    last = t >= t[-1] - window
    mid_mean = float(np.mean(mid_race_speed[last]))
    inner_mean = float(np.mean(inner_race_speed[last]))
    if mid_mean == 0.0:
        return None, None
    t_up = _first_time(t, (t >= 0) & (mid_race_speed >= level * mid_mean))
    return t_up, (mid_mean / inner_mean if inner_mean != 0.0 else None)


def value_at(t, values, when):
    """Linear interpolation of values at time ``when`` (None outside the record)."""
    if t.size == 0 or when < t[0] or when > t[-1]:
        return None
    return float(np.interp(when, t, values))


def drop_summary(t_rel, truth, params, catcher, cb="left"):
    """The physics keys of amb-drop's JSON summary, for one catcher bearing (default left).

    ``t_rel``: times after the cut (s); ``truth``: rows of TRUTH_COLUMNS.
    """
    after = t_rel >= 0
    t = t_rel[after]
    rows = truth[after]
    jx = rows[:, COLUMN[f"{cb}_journal_x"]]
    jy = rows[:, COLUMN[f"{cb}_journal_y"]]
    fn = rows[:, COLUMN[f"{cb}_normal_force"]]
    rotor_speed = rows[:, COLUMN["rotor_speed"]]
    inner = rows[:, COLUMN[f"{cb}_inner_race_speed"]]
    mid = rows[:, COLUMN[f"{cb}_intermediate_race_speed"]]
    radius = np.hypot(jx, jy)
    t_bo, ratio = (None, None)
    if catcher == "ddcb":
        t_bo, ratio = intermediate_spinup_time_and_ratio(t, inner, mid)
    return {
        f"peak_contact_force_{cb}_N": peak(t, fn, 0.0, 0.2),
        f"peak_journal_radius_{cb}_m": peak(t, radius, 0.01),
        f"orbit_angular_range_{cb}_deg": orbit_angular_range_deg(t, jx, jy, fn > 0.0),
        "t_inner_race_spinup_s": inner_race_spinup_time(t, rotor_speed, inner, params.rotor.journal_radius,
                                                        params.contact.bore_radius),
        "t_intermediate_race_spinup_s": t_bo,
        "intermediate_to_inner_speed_ratio": ratio,
        f"rub_heat_{cb}_J_0p2s": value_at(t, rows[:, COLUMN[f"{cb}_rub_heat"]], 0.2),
        f"bearing_heat_{cb}_J_0p2s": value_at(t, rows[:, COLUMN[f"{cb}_bearing_heat"]], 0.2),
        "rotor_speed_end_hz": float(rotor_speed[-1] / (2 * math.pi)) if rotor_speed.size else None,
    }


def temperature_rise(t, temperature):
    """Largest rise of a temperature over its value at t = 0 (the cut), in K."""
    if t.size == 0 or t[-1] < 0:
        return None
    after = t >= 0
    return float(np.max(temperature[after]) - np.interp(0.0, t, temperature))


def max_temperature_rise(t_rel, truth, cb="left"):
    """Largest inner-race temperature rise after the cut (K), from truth rows."""
    return temperature_rise(t_rel, truth[:, COLUMN[f"{cb}_inner_race_temperature"]])

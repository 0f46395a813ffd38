"""Figures of merit of a drop (docs/model.md §10), from truth time histories.

Every function takes plain arrays: times relative to the power cut (s) and columns of
:data:`amb_plant.truth.TRUTH_COLUMNS`, so the same code serves ``amb-drop`` (in-process
histories) and the bag analysis (histories read back from a bag). ``None`` marks a quantity that
does not apply (e.g. the intermediate race of an SDCB) or that the record is too short for.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import curve_fit

from .truth import COLUMN

#: The paper's reported values (docs/model.md §10), the reports' "paper" columns.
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


#: The inner-race spin-up time t_bi is read on speeds averaged over this trailing window (s):
#: the stripe sensors' counting window (``daq.stripe_sensors.window_ms``, 5 ms), so that the
#: truth and the sensors are held to one definition (the sensors cannot resolve less).
SPEED_WINDOW_S = 5e-3
#: t_bi band: the race's surface speed within this fraction of the journal's. After the spin-up
#: the journal still bounces, and in each flight the Palmgren drag of the two 61801s (~4 mN m at
#: 1200 rad/s on J_bi = 0.16 kg mm^2, ~2 % per ms) slows the race: the 5 ms mean slip swings
#: between 0 and 10-12 % for ~0.1 s (DDCB and SDCB, seeds 0-3). A band inside those swings times
#: the end of the bouncing (0.04-0.33 s, seed by seed), not the spin-up; 10 % lies at their top.
#: The friction-driven ramp before it falls by ~3 %/ms, so the band reads the spin-up ~3 ms
#: before the mean slip first reaches zero (and the window's mean lags the speed by ~2.5 ms).
SPINUP_BAND = 0.10
#: ... and it must stay in the band this long (s): an impact that briefly matches the speeds is
#: not counted. Between 5 and 40 ms the result does not move on those runs.
SPINUP_HOLD_S = 0.02

#: t_bo and the speed ratio come from a fit of the intermediate race's approach to its steady
#: speed ratio (:func:`intermediate_race_approach`) over the record from this time after the cut
#: (s): past the inner race's spin-up (t_bi ~ 35 ms), while w_bi still ramps the ratio means little.
APPROACH_FIT_FROM_S = 0.05
#: the fit is made on the ratio sampled every APPROACH_GRID_S (s) ...
APPROACH_GRID_S = 1e-3
#: ... over at least this long a stretch (s) ...
APPROACH_MIN_SPAN_S = 0.1
#: ... and only a record that shows at least this fraction of the fitted steady ratio is read:
#: shorter ones would extrapolate more than they measure (None, "not reached")
APPROACH_MIN_SEEN = 0.5
#: t_bo: the time the fitted approach reaches this fraction of the steady ratio
APPROACH_LEVEL = 0.95


def _first_time(t, condition):
    idx = np.flatnonzero(condition)
    return float(t[idx[0]]) if idx.size else None


def trailing_mean(t, values, window):
    """Mean of ``values`` over [t - window, t] at every sample time t (trapezoidal integral of
    the samples); nan where the record does not reach a whole window back. window 0: unchanged."""
    t = np.asarray(t, dtype=float)
    v = np.asarray(values, dtype=float)
    if window <= 0 or t.size == 0:
        return v.copy()
    area = np.concatenate(([0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * np.diff(t))))
    start = t - window
    out = (area - np.interp(start, t, area)) / window
    out[start < t[0] - 1e-12] = np.nan
    return out


def first_sustained(t, condition, hold, t0=0.0):
    """First sample time t_i >= t0 from which ``condition`` holds at every sample up to
    t_i + hold, which must lie inside the record; None if there is none."""
    t = np.asarray(t, dtype=float)
    ok = np.asarray(condition, dtype=bool)
    if t.size == 0:
        return None
    # time of the first failing sample at or after each sample
    next_bad = np.minimum.accumulate(np.where(ok, np.inf, t)[::-1])[::-1]
    start = ok & (t >= t0) & (next_bad > t + hold) & (t + hold <= t[-1] + 1e-12)
    return _first_time(t, start)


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


def inner_race_spinup_time(t, rotor_speed, inner_race_speed, journal_radius, bore_radius, band=SPINUP_BAND,
                           hold=SPINUP_HOLD_S, window=SPEED_WINDOW_S):
    """Inner-race spin-up time t_bi (s after the cut, t = 0): the first time from which the race's
    surface speed R_b w_bi stays within ``band`` of the journal's R_r w for ``hold`` seconds,
    both speeds averaged over the trailing ``window`` (pass window=0 for speeds that already are
    such means, e.g. the stripe sensors'). None if that does not happen within the record."""
    t = np.asarray(t, dtype=float)
    journal = journal_radius * trailing_mean(t, rotor_speed, window)
    race = bore_radius * trailing_mean(t, inner_race_speed, window)
    with np.errstate(invalid="ignore"):
        inside = np.abs(journal - race) <= band * np.abs(journal)
    return first_sustained(t, inside, hold)


@dataclass(frozen=True)
class Approach:
    """The intermediate race's approach to its steady speed ratio, q(t) = w_bo / w_bi fitted with
    q_inf (1 - exp(-(t - t0) / tau)) (see :func:`intermediate_race_approach`)."""
    t_level: float           # t_bo: q reaches ``level`` q_inf (s after the cut)
    steady_ratio: float      # q_inf
    time_constant: float     # tau (s)
    start: float             # t0 (s after the cut)
    residual: float          # RMS of q - fit over the fitted stretch
    level: float


def _approach_curve(t, steady_ratio, time_constant, start):
    return steady_ratio * (1.0 - np.exp(-(t - start) / time_constant))


def intermediate_race_approach(t, inner_race_speed, mid_race_speed, fit_from=APPROACH_FIT_FROM_S,
                               level=APPROACH_LEVEL, grid=APPROACH_GRID_S) -> Approach | None:
    """t_bo and the steady speed ratio, independent of how long the record is.

    Eq. 17's intermediate race, J_bo dw_bo/dt = 2 T_i(w_bi - w_bo) - T_o(w_bo), is driven by the
    two 61801s' drag and braked by the 61805's; with w_bi held by the journal (after t_bi) it
    relaxes to the ratio q_inf where the torques balance, at a rate set by the torques' slopes:
    near q_inf, tau = J_bo / (2 dT_i/dw_rel + dT_o/dw_bo) (eq. 21's viscous part grows as
    n^(2/3), so dT/dw = 2 T_v / (3 w)). That first-order approach is fitted to q(t) over
    [fit_from (or the first sample, if later), end of record] on a ``grid`` s grid (least squares, scipy.optimize.curve_fit), and
    t_bo = t0 + tau ln(1 / (1 - level)). None if w_bo does not turn, the stretch is shorter than
    APPROACH_MIN_SPAN_S, the fit fails, or the record shows less than APPROACH_MIN_SEEN of q_inf.

    (A level of the *last* stretch's mean, this function's predecessor, read ~0.76 of the record
    length for any record shorter than the approach: 0.23 s in 0.3 s, 0.39 s in 0.5 s, 0.65 s in
    1 s of the same drop; this reads 0.67-0.73 s from all three.)
    """
    t = np.asarray(t, dtype=float)
    inner = np.asarray(inner_race_speed, dtype=float)
    mid = np.asarray(mid_race_speed, dtype=float)
    if t.size < 2:
        return None
    fit_from = max(fit_from, float(t[0]))    # a record that starts later (no estimate before) starts the fit
    if not np.any(mid[t >= 0] != 0.0) or t[-1] - fit_from < APPROACH_MIN_SPAN_S:
        return None
    g = np.arange(fit_from, t[-1], grid)
    w_bi = np.interp(g, t, inner)
    if np.any(w_bi == 0.0):
        return None
    q = np.interp(g, t, mid) / w_bi
    q_seen = float(np.mean(q[g >= g[-1] - 10 * grid]))
    if not q_seen > 0.0:
        return None
    try:
        (q_inf, tau, t0), _ = curve_fit(_approach_curve, g, q, p0=(1.2 * q_seen, (g[-1] - fit_from) / 2, 0.0),
                                        bounds=((0.0, 1e-4, -1.0), (1.0, 1e3, float(g[0]))))
    except (RuntimeError, ValueError):
        return None
    if q_seen < APPROACH_MIN_SEEN * q_inf:
        return None
    residual = float(np.sqrt(np.mean((q - _approach_curve(g, q_inf, tau, t0)) ** 2)))
    return Approach(float(t0 + tau * math.log(1.0 / (1.0 - level))), float(q_inf), float(tau), float(t0),
                    residual, level)


def intermediate_spinup_time_and_ratio(t, inner_race_speed, mid_race_speed):
    """(t_bo, steady w_bo / w_bi) of :func:`intermediate_race_approach`; (None, None) when it
    cannot tell (no intermediate race turns, a record too short)."""
    fit = intermediate_race_approach(t, inner_race_speed, mid_race_speed)
    return (None, None) if fit is None else (fit.t_level, fit.steady_ratio)


def value_at(t, values, when):
    """Linear interpolation of values at time ``when`` (None outside the record)."""
    if t.size == 0 or when < t[0] or when > t[-1]:
        return None
    return float(np.interp(when, t, values))


def energy_since_cut(t, energy, when):
    """E(when) - E(0): the heat made since this cut (t = 0), not since the plant session started
    (the heat states E_r, E_b of eq. 23 run on through restores and earlier drops). None when the
    record does not hold both instants."""
    e1, e0 = value_at(t, energy, when), value_at(t, energy, 0.0)
    return None if e1 is None or e0 is None else e1 - e0


def drop_summary(t_rel, truth, params, catcher, cb="left"):
    """The physics keys of amb-drop's JSON summary, for one catcher bearing (default left).

    ``t_rel``: times after the cut (s); ``truth``: rows of TRUTH_COLUMNS (rows before the cut
    are used where a definition looks back: the speed window of t_bi, E at the cut).
    """
    t_all = np.asarray(t_rel, dtype=float)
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
        "t_inner_race_spinup_s": inner_race_spinup_time(t_all, truth[:, COLUMN["rotor_speed"]],
                                                        truth[:, COLUMN[f"{cb}_inner_race_speed"]],
                                                        params.rotor.journal_radius, params.contact.bore_radius),
        "t_intermediate_race_spinup_s": t_bo,
        "intermediate_to_inner_speed_ratio": ratio,
        f"rub_heat_{cb}_J_0p2s": energy_since_cut(t_all, truth[:, COLUMN[f"{cb}_rub_heat"]], 0.2),
        f"bearing_heat_{cb}_J_0p2s": energy_since_cut(t_all, truth[:, COLUMN[f"{cb}_bearing_heat"]], 0.2),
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

"""The drop metrics of docs/model.md §10, from plain arrays (ROS-free, no bag access).

Every function takes time histories (s, SI) and the power-cut time ``t_cut``; times in results
are relative to the cut. ``amb-analyze`` feeds them with what it read from a bag; the lead's
``amb-drop`` can feed them with a :class:`amb_plant.scenario.DropResult` (``drop_metrics``).

The analysis of a cut ends at the first restore or the next cut after it, or at the end of the
record (:func:`analysis_end`): a record that goes on levitated, or into another drop, is not
part of this drop. A metric whose window the analysed record does not cover is nan, with the
reason in the result's ``not_covered`` entry.

Definitions (the paper's, made precise here):

- peak contact force: max normal force F_n of the CB over 0-0.2 s after the cut;
- peak journal radius: max |journal centre| at the CB plane from 10 ms after the cut to the end
  of the analysis ("vibration");
- orbit angular range: the smallest arc holding every journal angle atan2(y, x) at which the
  journal touches the CB (F_n > 0) in 0-0.2 s = 360 deg minus the largest empty gap;
- inner-race spin-up time t_bi: the first time from which the inner race's surface speed
  R_b w_bi stays within 10 % of the journal's R_r w for 20 ms, both speeds averaged over the
  stripe sensors' 5 ms window - the truth's speeds are averaged here, the sensors' already are
  (``amb_plant.metrics.SPINUP_BAND``, ``SPINUP_HOLD_S``, ``SPEED_WINDOW_S`` say why);
- intermediate-race spin-up time t_bo and speed ratio: from the first-order approach
  q_inf (1 - exp(-(t - t0) / tau)) fitted to w_bo / w_bi from 50 ms after the cut to the end of
  the analysis: t_bo = t0 + tau ln 20 (95 % of q_inf), ratio = q_inf; the same on any record
  that shows at least half of the approach (``amb_plant.metrics.intermediate_race_approach``);
- rub and bearing heat at 0.2 s: E(t_cut + 0.2 s) - E(t_cut) of E_r = 1/2 int H_r and
  E_b = int H_b (eq. 23): the heat of this drop (the states run on through earlier drops);
- max temperature rise: max T - T(t_cut) of the inner race over the analysis.
"""
from __future__ import annotations

import math
from typing import Mapping

import numpy as np

from amb_plant import metrics as plant_metrics
from amb_plant.metrics import PAPER  # noqa: F401  (the paper's values: one definition)
from amb_plant.metrics import SPEED_WINDOW_S, SPINUP_BAND, SPINUP_HOLD_S

# The computations are amb_plant.metrics' (one implementation for amb-drop and amb-analyze);
# this module only adapts them to absolute times with a cut time, to the analysis window and to
# nan for "not there".

END_OF_RECORD = "end of the record"


def _nan(v):
    return math.nan if v is None else float(v)


def _rel(t, t_cut):
    return np.asarray(t, dtype=float) - t_cut


def analysis_end(events, t_cut, record_end) -> tuple[float, str]:
    """(end time, reason) of the analysis of the cut at ``t_cut``: the first ``restore`` or the
    next ``power_cut`` event after it, else the end of the record (all sim time, s)."""
    for e in sorted(events, key=lambda e: float(e.get("t", math.inf))):
        t = float(e.get("t", math.nan))
        if e.get("kind") in ("restore", "power_cut") and t > t_cut and t < record_end:
            return t, ("restore" if e["kind"] == "restore" else "next power cut")
    return float(record_end), END_OF_RECORD


class Coverage:
    """What an analysed record [t_first, t_end] covers of the windows after the cut."""

    def __init__(self, t_first, t_cut, t_end, end_reason=END_OF_RECORD):
        self.t_first, self.t_cut, self.t_end, self.end_reason = float(t_first), float(t_cut), float(t_end), end_reason

    @property
    def length(self) -> float:
        """Analysed time after the cut (s)."""
        return self.t_end - self.t_cut

    def ends(self) -> str:
        return f"analysis ends {self.length:.3f} s after the cut ({self.end_reason})"

    def window(self, start, stop) -> str | None:
        """None if [t_cut + start, t_cut + stop] is inside the analysed record, else why not."""
        if self.t_first > self.t_cut + start + 1e-9:
            return f"record starts {self.t_first - self.t_cut:.3f} s after the cut; window {start:g}-{stop:g} s"
        if self.t_end < self.t_cut + stop - 1e-9:
            return f"{self.ends()}; window {start:g}-{stop:g} s"
        return None


def _clip(t, t_end, *series):
    """The samples at or before t_end."""
    t = np.asarray(t, dtype=float)
    keep = t <= t_end + 1e-12
    return (t[keep],) + tuple(np.asarray(s, dtype=float)[keep] for s in series)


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


def inner_race_spin_up_time(t, rotor_speed, inner_speed, t_cut, journal_radius, bore_radius,
                            window=SPEED_WINDOW_S, band=SPINUP_BAND, hold=SPINUP_HOLD_S):
    """t_bi (s after the cut): R_b w_bi within ``band`` of R_r w for ``hold`` s, on speeds
    averaged over the trailing ``window`` (0 for speeds that are such means: the stripe
    sensors'); nan if it does not happen within the record."""
    return _nan(plant_metrics.inner_race_spinup_time(_rel(t, t_cut), np.asarray(rotor_speed, dtype=float),
                                                     np.asarray(inner_speed, dtype=float), journal_radius,
                                                     bore_radius, band, hold, window))


def intermediate_race_spin_up_time(t, intermediate_speed, t_cut, inner_speed):
    """t_bo (s after the cut): the fitted approach of w_bo / w_bi reaches 95 % of its steady
    ratio (:func:`amb_plant.metrics.intermediate_race_approach`); nan if it does not turn (SDCB)
    or the record is too short to tell."""
    t_up, _ = plant_metrics.intermediate_spinup_time_and_ratio(
        _rel(t, t_cut), np.asarray(inner_speed, dtype=float), np.asarray(intermediate_speed, dtype=float))
    return _nan(t_up)


def speed_ratio(t, numerator_speed, denominator_speed, t_cut):
    """The steady ratio numerator / denominator of the fitted approach (the intermediate race's
    to the inner race's speed); nan if the numerator does not turn or the record is too short."""
    _, ratio = plant_metrics.intermediate_spinup_time_and_ratio(
        _rel(t, t_cut), np.asarray(denominator_speed, dtype=float), np.asarray(numerator_speed, dtype=float))
    return _nan(ratio)


#: the stretch after the cut the fit of t_bo and the speed ratio needs at the least (s)
APPROACH_NEEDS_S = plant_metrics.APPROACH_FIT_FROM_S + plant_metrics.APPROACH_MIN_SPAN_S


def heat_since_cut(t, energy, t_cut, at=0.2):
    """E(t_cut + at) - E(t_cut) (J): the heat of this drop; nan if the record misses an end."""
    return _nan(plant_metrics.energy_since_cut(_rel(t, t_cut), np.asarray(energy, dtype=float), at))


def value_at(t, values, t_cut, at=0.2):
    """values interpolated at t_cut + at (nan if the record ends before)."""
    return _nan(plant_metrics.value_at(_rel(t, t_cut), np.asarray(values, dtype=float), at))


def max_temperature_rise(t, temperature, t_cut):
    """max T - T(t_cut) after the cut (K)."""
    return _nan(plant_metrics.temperature_rise(_rel(t, t_cut), np.asarray(temperature, dtype=float)))


def _reasons(values: dict, needs: dict, cov: Coverage, why_nan: dict) -> dict:
    """Blank the values whose window is not covered; give every nan its reason."""
    out = {}
    for key, (start, stop) in needs.items():
        reason = cov.window(start, stop)
        if reason is not None:
            values[key] = math.nan
            out[key] = reason
    for key, v in values.items():
        if isinstance(v, float) and math.isnan(v) and key not in out and key in why_nan:
            out[key] = why_nan[key]
    return out


def drop_metrics(t, col: Mapping[str, np.ndarray], t_cut, journal_radius, bore_radius, cb="left",
                 force_window=0.2, heat_at=0.2, t_end=None, end_reason=END_OF_RECORD,
                 speed_window=SPEED_WINDOW_S) -> dict:
    """All metrics of one CB from truth columns (names of amb_plant.truth.TRUTH_COLUMNS), over
    the record up to ``t_end`` (default its end). ``not_covered``: {metric: why it is nan}."""
    t = np.asarray(t, dtype=float)
    t_end = float(t[-1]) if t_end is None else min(float(t_end), float(t[-1]))
    cov = Coverage(t[0], t_cut, t_end, end_reason)
    names = ["rotor_speed"] + [f"{cb}_{n}" for n in (
        "normal_force", "journal_x", "journal_y", "inner_race_speed", "intermediate_race_speed", "rub_heat",
        "bearing_heat", "inner_race_temperature")]
    tc, *cols = _clip(t, t_end, *(col[n] for n in names))
    c = dict(zip(names, cols))

    def g(name):
        return c[f"{cb}_{name}"]
    f_peak, f_time = peak_contact_force(tc, g("normal_force"), t_cut, (0.0, force_window))
    values = {
        "peak_contact_force_N": f_peak,
        "peak_contact_force_time_s": f_time,
        "peak_journal_radius_m": peak_journal_radius(tc, g("journal_x"), g("journal_y"), t_cut),
        "orbit_angular_range_deg": orbit_angular_range(tc, g("journal_x"), g("journal_y"),
                                                       g("normal_force"), t_cut, (0.0, force_window)),
        "inner_race_spin_up_s": inner_race_spin_up_time(tc, c["rotor_speed"], g("inner_race_speed"), t_cut,
                                                        journal_radius, bore_radius, window=speed_window),
        "intermediate_race_spin_up_s": intermediate_race_spin_up_time(
            tc, g("intermediate_race_speed"), t_cut, g("inner_race_speed")),
        "intermediate_to_inner_speed_ratio": speed_ratio(tc, g("intermediate_race_speed"), g("inner_race_speed"),
                                                         t_cut),
        "rub_heat_0_2s_J": heat_since_cut(tc, g("rub_heat"), t_cut, heat_at),
        "bearing_heat_0_2s_J": heat_since_cut(tc, g("bearing_heat"), t_cut, heat_at),
        "max_temperature_rise_K": max_temperature_rise(tc, g("inner_race_temperature"), t_cut),
    }
    needs = {"peak_contact_force_N": (0.0, force_window), "peak_contact_force_time_s": (0.0, force_window),
             "orbit_angular_range_deg": (0.0, force_window), "peak_journal_radius_m": (0.0, 0.01),
             "intermediate_race_spin_up_s": (0.0, APPROACH_NEEDS_S),
             "intermediate_to_inner_speed_ratio": (0.0, APPROACH_NEEDS_S),
             "rub_heat_0_2s_J": (0.0, heat_at), "bearing_heat_0_2s_J": (0.0, heat_at),
             "max_temperature_rise_K": (0.0, 0.0)}
    turns = bool(np.any(g("intermediate_race_speed")[tc >= t_cut] != 0.0))
    why = {"inner_race_spin_up_s": spin_up_reason(cov),
           "intermediate_race_spin_up_s": "no intermediate race turns (SDCB)" if not turns else
           "not reached", "intermediate_to_inner_speed_ratio": "no intermediate race turns (SDCB)" if not turns else
           "not reached"}
    values["not_covered"] = _reasons(values, needs, cov, why)
    values.update(_record(t, t_cut, cov))
    return values


def spin_up_reason(cov: Coverage) -> str:
    return (f"the speeds do not stay within {SPINUP_BAND:.0%} for {SPINUP_HOLD_S * 1e3:g} ms within the "
            f"{cov.length:.3f} s analysed ({cov.end_reason})")


def _record(t, t_cut, cov: Coverage) -> dict:
    return {"record_after_cut_s": float(np.asarray(t)[-1] - t_cut), "analysed_after_cut_s": cov.length,
            "analysis_end_reason": cov.end_reason}


def _estimated(t, *speeds):
    """The samples where every one of ``speeds`` holds an estimate (not NaN)."""
    keep = np.all([np.isfinite(s) for s in speeds], axis=0)
    return (t[keep],) + tuple(s[keep] for s in speeds)


def _after_first_estimate(t, t_cut, *speeds):
    """The samples where every one of ``speeds`` holds an estimate, from the cut on - or, when a
    sensor had none for a while after the cut (a race starting from rest: NaN until its second
    edge), from the first estimate after that, so nothing is interpolated across the gap."""
    gap = (t >= t_cut) & ~np.all([np.isfinite(s) for s in speeds], axis=0)
    start = t_cut
    if np.any(gap):
        later = np.flatnonzero((t > t[np.flatnonzero(gap)[0]]) & ~gap)
        start = t[later[0]] if later.size else math.inf
    return _estimated(t[t >= start], *(s[t >= start] for s in speeds))


def instrument_metrics(t_cut, t_end, end_reason=END_OF_RECORD, speed=None, temperature=None, cb_plane=None,
                       journal_radius=None, bore_radius=None, cb="left") -> dict:
    """The metrics the emulated instruments give, over the record up to ``t_end``.

    ``speed``: (t, {joint name: /daq/speed velocity}) - means over the stripe window already, NaN
    where a sensor has no estimate (those samples are left out of its metrics);
    ``temperature``: (t, degC) of the IR thermometer on the inner race; ``cb_plane``: (t, x, y)
    of the journal at the CB plane from the probes. Absent inputs give absent keys."""
    out, not_covered = {}, {}
    if speed is not None and len(speed[0]):
        st, w = speed
        inner, mid = w[f"cb_{cb}_inner_race"], w.get(f"cb_{cb}_intermediate_race")
        ts_all, rotor, inner_all = _clip(st, t_end, w["rotor"], inner)
        cov = Coverage(ts_all[0], t_cut, min(t_end, ts_all[-1]), end_reason)
        # NaN: the stripe sensor has no estimate yet (first edges after a standstill); left out
        ts, rotor, inner = _estimated(ts_all, rotor, inner_all)
        out["inner_race_spin_up_s"] = inner_race_spin_up_time(ts, rotor, inner, t_cut, journal_radius, bore_radius,
                                                              window=0.0)
        if math.isnan(out["inner_race_spin_up_s"]):
            not_covered["inner_race_spin_up_s"] = spin_up_reason(cov)
        if mid is not None:
            _, mid = _clip(st, t_end, mid)
            ts, mid, inner = _after_first_estimate(ts_all, t_cut, mid, inner_all)
            out["intermediate_race_spin_up_s"] = intermediate_race_spin_up_time(ts, mid, t_cut, inner)
            out["intermediate_to_inner_speed_ratio"] = speed_ratio(ts, mid, inner, t_cut)
            reason = cov.window(0.0, APPROACH_NEEDS_S) or ("no intermediate race turns (SDCB)"
                                               if not np.any(mid[ts >= t_cut] != 0.0) else None)
            for key in ("intermediate_race_spin_up_s", "intermediate_to_inner_speed_ratio"):
                if reason and math.isnan(out[key]):
                    not_covered[key] = reason
        else:
            for key in ("intermediate_race_spin_up_s", "intermediate_to_inner_speed_ratio"):
                out[key] = math.nan
                not_covered[key] = f"no stripe sensor on cb_{cb}_intermediate_race"
    if temperature is not None and len(temperature[0]):
        tt, temp = _clip(temperature[0], t_end, temperature[1])
        cov = Coverage(tt[0], t_cut, min(t_end, tt[-1]), end_reason)
        reason = cov.window(0.0, 0.0)
        out["max_temperature_rise_K"] = math.nan if reason else max_temperature_rise(tt, temp, t_cut)
        if reason:
            not_covered["max_temperature_rise_K"] = reason
    if cb_plane is not None and len(cb_plane[0]):
        tp, x, y = _clip(cb_plane[0], t_end, cb_plane[1], cb_plane[2])
        cov = Coverage(tp[0], t_cut, min(t_end, tp[-1]), end_reason)
        reason = cov.window(0.0, 0.01)
        out["peak_journal_radius_m"] = math.nan if reason else peak_journal_radius(tp, x, y, t_cut)
        if reason:
            not_covered["peak_journal_radius_m"] = reason
    out["not_covered"] = not_covered
    return out


RATIO_KEYS = {
    "peak_contact_force_N": "ratio_peak_contact_force",
    "peak_journal_radius_m": "ratio_peak_journal_radius",
    "rub_heat_0_2s_J": "ratio_rub_heat_0_2s",
    "max_temperature_rise_K": "ratio_max_temperature_rise",
    "orbit_angular_range_deg": "ratio_orbit_angular_range",
    "inner_race_spin_up_s": "ratio_inner_race_spin_up",
}


def ddcb_sdcb_ratios(ddcb: Mapping, sdcb: Mapping) -> dict:
    """DDCB / SDCB ratios of the metrics the paper compares."""
    out = {}
    for k, name in RATIO_KEYS.items():
        a, b = ddcb.get(k, math.nan), sdcb.get(k, math.nan)
        out[name] = float(a / b) if b not in (0, 0.0) and not math.isnan(b) and not math.isnan(a) else math.nan
    return out

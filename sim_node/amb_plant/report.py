"""Ensemble report: DDCB beside SDCB beside the paper, and a sensitivity table (Markdown).

The drop is chaotic, so every figure is an ensemble median with its range over seeds (initial
cage angles and drop phase). The sensitivity table re-runs the ensembles with each named
assumption of docs/model.md §9 switched to its alternative reading, and with the stated inputs
that the orbit angular range hinges on (unbalance, friction) varied.
"""
from __future__ import annotations

import json
import platform
import time
from pathlib import Path

import numpy as np

from .campaign.ensemble import run_ensembles
from .metrics import PAPER

#: (metric key, label, unit scale, unit, paper DDCB, paper SDCB, paper DDCB/SDCB ratio)
PAPER_ROWS = (
    ("orbit_angular_range_left_deg", "orbit angular range (left journal, 0-0.2 s)", 1.0, "deg",
     PAPER["orbit_angular_range_deg"]["ddcb"], PAPER["orbit_angular_range_deg"]["sdcb"],
     PAPER["orbit_angular_range_deg"]["ddcb"] / PAPER["orbit_angular_range_deg"]["sdcb"]),
    ("peak_journal_radius_left_m", "peak journal radius after 10 ms", 1e6, "um", None, None,
     PAPER["ratio_peak_journal_radius"]),
    ("peak_contact_force_left_N", "peak contact force (left, 0-0.2 s)", 1.0, "N", None, None,
     "%g-%g" % PAPER["ratio_peak_contact_force"]),
    ("t_inner_race_spinup_s", "inner-race spin-up time t_bi", 1.0, "s", PAPER["inner_race_spin_up_s"]["sim"],
     None, None),
    ("t_intermediate_race_spinup_s", "intermediate-race spin-up time t_bo", 1.0, "s",
     PAPER["intermediate_race_spin_up_s"]["sim"], None, None),
    ("intermediate_to_inner_speed_ratio", "intermediate / inner race speed", 1.0, "",
     PAPER["intermediate_to_inner_speed_ratio"], None, None),
    ("rub_heat_left_J_0p2s", "rub heat in the left CB at 0.2 s (eq. 23)", 1.0, "J", None, None,
     PAPER["ratio_rub_heat_0_2s"]),
    ("bearing_heat_left_J_0p2s", "bearing drag heat in the left CB at 0.2 s", 1.0, "J", None, None, None),
    ("_max_temperature_rise_K", "max inner-race temperature rise (assumed thermal network)", 1.0, "K",
     None, None, PAPER["ratio_max_temperature_rise"]),
    ("rotor_speed_end_hz", "rotor speed at the end", 1.0, "Hz", None, None, None),
)

#: Named assumptions (docs/model.md §9) and their alternative readings.
SENSITIVITY = (
    ("contact damping 0.12 per mm/s (120 s/m)", {"contact.damping_factor_s_per_m": 120.0}),
    ("clearances read as radial (not diametral/2)", {"catcher_bearing.clearance_is_diametral": False}),
    ("looser grooves f = 0.53 / 0.54", {"catcher_bearing.inner_bearing.groove_conformity_inner": 0.53,
                                        "catcher_bearing.inner_bearing.groove_conformity_outer": 0.54,
                                        "catcher_bearing.outer_bearing.groove_conformity_inner": 0.53,
                                        "catcher_bearing.outer_bearing.groove_conformity_outer": 0.54}),
    ("Palmgren load = ball-load resultant", {"catcher_bearing.palmgren_load": "ball_load"}),
    ("bias current I0 = 0.8 A", {"amb.bias_current_A": 0.8}),
    ("bias current I0 = 1.2 A", {"amb.bias_current_A": 1.2}),
    ("cut at the barycentre's lowest point (mass_centre)", {"controller.cut_reference": "mass_centre"}),
)

#: Stated inputs of the paper (not assumptions) that the orbit angular range hinges on, varied to
#: show why that figure differs from the paper: with e_r = 8 um the unbalance force m_r e_r w^2
#: (27 N at 200 Hz) exceeds the rotor's weight (21 N), so the range is a threshold figure.
INPUT_PROBES = (
    ("[paper input] unbalance e_r = 4 um (half)", {"rotor.unbalance_eccentricity_mm": 0.004}),
    ("[paper input] unbalance e_r = 6 um", {"rotor.unbalance_eccentricity_mm": 0.006}),
    ("[paper input] friction mu_d / mu_s = 0.2 / 0.3 (doubled)", {"contact.mu_dynamic": 0.2,
                                                                 "contact.mu_static": 0.3}),
)


def _fmt(v, scale=1.0):
    if v is None:
        return "-"
    if isinstance(v, str):
        return v
    v = v * scale
    if v == 0:
        return "0"
    if abs(v) >= 100:
        return f"{v:.0f}"
    if abs(v) >= 1:
        return f"{v:.3g}"
    return f"{v:.3g}"


def _median(summaries, key):
    vals = [s.get(key) for s in summaries]
    vals = [v for v in vals if v is not None]
    if not vals:
        return None, None, None
    return float(np.median(vals)), float(np.min(vals)), float(np.max(vals))


def _cell(summaries, key, scale):
    med, lo, hi = _median(summaries, key)
    if med is None:
        return "-"
    return f"{_fmt(med, scale)} [{_fmt(lo, scale)}, {_fmt(hi, scale)}]"


def _ratio(dd, sd, key):
    a, _, _ = _median(dd, key)
    b, _, _ = _median(sd, key)
    if a is None or b is None or b == 0:
        return None
    return a / b


def write_report(path, params_file, overrides, seeds, after_drop, rtol=None, method=None, processes=None,
                 sensitivity=False, progress=True):
    """Run the ensembles and write the Markdown report (and a JSON beside it).

    All drops (baseline and every variant, both catchers) go to the campaign engine at once, so
    the workers stay busy across ensembles."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    t0 = time.time()
    seeds = list(seeds)
    cases = [("baseline", None, dict(overrides or {}))]
    if sensitivity:
        for label, extra in SENSITIVITY + INPUT_PROBES:
            cases.append((label, extra, {**(overrides or {}), **extra}))
    jobs = [(f"{label} {cb}", params_file, merged, cb, seeds, after_drop, rtol, method)
            for label, _, merged in cases for cb in ("ddcb", "sdcb")]
    results = iter(run_ensembles(jobs, processes, progress))
    by_case = [{cb: next(results) for cb in ("ddcb", "sdcb")} for _ in cases]
    base = by_case[0]
    variants = [(label, extra, res) for (label, extra, _), res in zip(cases[1:], by_case[1:])]
    lines = [
        "# Rotor drop at 200 Hz: DDCB vs SDCB, ensemble medians beside the paper",
        "",
        f"Ensembles of {len(seeds)} seeds (initial cage angles and drop phase), {after_drop:g} s after the "
        f"power cut, parameters {'paper.yaml' if params_file is None else params_file}"
        f"{' with ' + json.dumps(overrides) if overrides else ''}. Cells: median [min, max]. "
        "Paper values from docs/model.md §10 (simulation unless marked exp.). "
        f"Generated by `amb-drop --report` in {time.time() - t0:.0f} s on {platform.node()}.",
        "",
        "| quantity | DDCB | SDCB | DDCB/SDCB | paper DDCB | paper SDCB | paper ratio |",
        "|---|---|---|---|---|---|---|",
    ]
    for key, label, scale, unit, p_dd, p_sd, p_ratio in PAPER_ROWS:
        ratio = _ratio(base["ddcb"], base["sdcb"], key)
        lines.append(
            f"| {label}{' (' + unit + ')' if unit else ''} | {_cell(base['ddcb'], key, scale)} | "
            f"{_cell(base['sdcb'], key, scale)} | {_fmt(ratio)} | {_fmt(p_dd)} | {_fmt(p_sd)} | "
            f"{_fmt(p_ratio)} |")
    lines += ["", "Paper, experiment: t_bi = 0.04 s, t_bo = 0.15 s; DDCB max temperature rise = 50 % of SDCB's.", ""]
    if variants:
        keys = ("peak_contact_force_left_N", "peak_journal_radius_left_m", "orbit_angular_range_left_deg",
                "t_inner_race_spinup_s", "intermediate_to_inner_speed_ratio", "rub_heat_left_J_0p2s")
        short = ("F_max", "r_max", "angle", "t_bi", "w_bo/w_bi", "E_r(0.2)")
        lines += [
            "## Sensitivity to the named assumptions (docs/model.md §9)",
            "",
            "Medians; each cell DDCB / SDCB (ratio). Units: N, um, deg, s, -, J. Rows marked [paper input] "
            "vary a value the paper states (not an assumption) to show what the orbit angular range hinges on.",
            "",
            "| assumption | " + " | ".join(short) + " |",
            "|---|" + "---|" * len(short),
        ]
        rows = [("baseline (paper.yaml)", base)] + [(label, res) for label, _, res in variants]
        for label, res in rows:
            cells = []
            for key in keys:
                scale = 1e6 if key.endswith("_m") else 1.0
                a, _, _ = _median(res["ddcb"], key)
                b, _, _ = _median(res["sdcb"], key)
                r = _ratio(res["ddcb"], res["sdcb"], key)
                cells.append(f"{_fmt(a, scale)} / {_fmt(b, scale)} ({_fmt(r)})")
            lines.append(f"| {label} | " + " | ".join(cells) + " |")
        lines.append("")
    path.write_text("\n".join(lines) + "\n")
    raw = {"seeds": seeds, "after_drop": after_drop, "baseline": base,
           "sensitivity": [{"label": label, "overrides": extra, "runs": res} for label, extra, res in variants]}
    path.with_suffix(".json").write_text(json.dumps(raw, indent=1, default=float))
    return path

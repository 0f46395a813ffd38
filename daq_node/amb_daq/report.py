"""amb-analyze: the post-analysis report of one or two bags, in the paper's style.

    amb-analyze bags/<run> [--compare bags/<other>] [--out DIR]

Reads the bags with rosbags (AnyReader, Jazzy typestore; :mod:`amb_daq.bagread`), computes the
metrics of docs/model.md §10 with :mod:`amb_daq.metrics` from the bag's messages - the plant's
truth batches (``/amb/truth/signals``, the simulation's values) and the instruments (``/daq/*``,
what the rig would have measured) - and writes PNG figures and ``summary.md`` / ``summary.json``
into DIR (default ``<first bag>/report``):

- ``orbit.png`` journal orbit at the left CB with the clearance circle (Figs 5 / 11), truth and
  the probes' rigid-rotor extrapolation;
- ``contact_force.png`` contact force vs time (Fig 6);
- ``speeds.png`` rotor, inner-race and intermediate-race speeds, truth and stripe sensors
  (Figs 7 / 12);
- ``heat.png`` rub and bearing heat energy of the left CB (Fig 8);
- ``temperature.png`` inner-race temperature, thermal model and IR thermometer (Fig 13).

With two runs (one DDCB, one SDCB) the summary puts DDCB beside SDCB, their ratio and the
paper's value.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np
from rosbags.highlevel import AnyReaderError

from amb_params import cli_types, load_parameters
from amb_params.paths import unwritable

from . import metrics as M
from .bagcheck import unreadable_reason
from .bagread import load_run, window_coverage

CB = "left"


def _geometry(run):
    """(journal radius, bore radius) in m, from the bag's custom data or the plant parameters."""
    c = run.custom
    if "journal_radius_m" in c and "bore_radius_m" in c:
        return float(c["journal_radius_m"]), float(c["bore_radius_m"])
    p = load_parameters()
    return p.rotor.journal_radius, p.contact.bore_radius


def _cb_extrapolation(run):
    """Journal centre at the CB planes from the DAQ's probe displacements (t, xl, yl, xr, yr)."""
    if run.displacement is None:
        return None
    c = run.custom
    if "sensor_offset_m" in c and "cb_offset_m" in c:
        ls, lb = float(c["sensor_offset_m"]), float(c["cb_offset_m"])
    else:
        p = load_parameters()
        ls, lb = p.rotor.sensor_offset, p.rotor.cb_offset
    d = run.displacement
    r = lb / ls
    x1, y1, x2, y2 = d[:, 1], d[:, 2], d[:, 3], d[:, 4]
    xm, ym, dx, dy = 0.5 * (x1 + x2), 0.5 * (y1 + y2), 0.5 * (x2 - x1), 0.5 * (y2 - y1)
    return d[:, 0], xm - r * dx, ym - r * dy, xm + r * dx, ym + r * dy


def _speed_window(run) -> float:
    """The stripe sensors' counting window (s) the bag was recorded with: the truth's speeds are
    averaged over the same window for t_bi (one definition for truth and sensors)."""
    try:
        return float(json.loads(run.custom["instruments"])["stripe_sensors.window_ms"]) * 1e-3
    except (KeyError, TypeError, ValueError):
        return M.SPEED_WINDOW_S


def analysis_window(run) -> tuple[float, float, str]:
    """(t_cut, end of the analysis, why it ends there): the first restore or next cut after the
    cut, or the end of the truth record (sim time, s)."""
    t_cut = run.t_origin
    ends = [run.col("t")[-1]] if run.truth is not None and run.truth.shape[0] else []
    if run.speed_t is not None and len(run.speed_t):
        ends.append(run.speed_t[-1])
    record_end = max(ends) if ends else t_cut
    if math.isnan(run.t_cut):                       # no cut: the whole levitated record
        return t_cut, record_end, M.END_OF_RECORD
    t_end, reason = M.analysis_end(run.events, t_cut, record_end)
    return t_cut, t_end, reason


def levitated_record(run) -> dict:
    """What a recording without a power cut shows (truth rows): its span, the journal orbit at the
    left catcher bearing (largest and mean radius, and as a share of the radial clearance), the
    rotor speed and whether a journal touched a catcher bearing."""
    rr, rb = _geometry(run)
    t0, t1 = run.span
    radius = np.hypot(run.col(f"{CB}_journal_x"), run.col(f"{CB}_journal_y"))
    touched = {side: bool(np.any(run.col(f"{side}_normal_force") > 0)) for side in ("left", "right")
               if f"{side}_normal_force" in run.truth_columns}
    return {"record_s": [t0, t1], "trigger": run.custom.get("trigger", "unknown"),
            "max_journal_radius_m": float(np.max(radius)), "mean_journal_radius_m": float(np.mean(radius)),
            "max_journal_radius_fraction_of_clearance": float(np.max(radius) / (rb - rr)),
            "rotor_speed_hz": float(np.mean(run.col("rotor_speed")) / (2 * math.pi)),
            "touched_catcher_bearing": touched}


def run_metrics(run) -> dict:
    """Simulation metrics (truth) and instrument metrics (DAQ) of one run, over the analysis
    window (cut to first restore / next cut / end of record)."""
    rr, rb = _geometry(run)
    t_cut = run.t_cut
    out = {"name": run.name, "bag": run.path, "catcher": run.catcher, "t_cut_s": t_cut}
    if math.isnan(t_cut):
        out.update(sim={}, daq={}, loop=loop_record(run), levitated=levitated_record(run))
        return out
    _, t_end, reason = analysis_window(run)
    out.update(analysis_end_s=t_end, analysis_end_reason=reason)
    if run.truth is not None and run.truth.shape[0]:
        out["sim"] = M.drop_metrics(run.col("t"), run.columns, t_cut, rr, rb, cb=CB, t_end=t_end,
                                    end_reason=reason, speed_window=_speed_window(run))
        out["record_after_cut_s"] = out["sim"]["record_after_cut_s"]
        out["analysed_after_cut_s"] = out["sim"]["analysed_after_cut_s"]
    else:
        out["sim"] = {}
    speed = None
    if run.speed is not None and run.speed.shape[0]:
        speed = (run.speed_t, {n: run.speed[:, i] for i, n in enumerate(run.speed_names)})
    ext = _cb_extrapolation(run)
    out["daq"] = M.instrument_metrics(t_cut, t_end, reason, speed=speed,
                                      temperature=run.temperature.get(f"cb_{CB}_inner_race"),
                                      cb_plane=None if ext is None else ext[:3], journal_radius=rr,
                                      bore_radius=rb, cb=CB)
    out["loop"] = loop_record(run)
    return out


def loop_record(run) -> dict:
    """What the bag holds of the control loop (/amb/truth/loop): samples, k range, whether every k
    in between is there once (``contiguous``), whether the truth and loop rows cover the bag's
    window [t_cut - pre, t_cut + post] (``complete``, ``window_s``, ``covered_s``:
    :func:`amb_daq.bagread.window_coverage`), and when the amplifier switches went off."""
    if run.loop is None or not run.loop.shape[0]:
        return {"samples": 0, "complete": False}
    k = run.loop_col("k")
    zeta = run.loop[:, [run.loop_columns.index(f"zeta_{a}") for a in ("x1", "y1", "x2", "y2")]]
    off = np.flatnonzero(np.any(zeta == 0.0, axis=1))
    cov = window_coverage(run)
    covered = [(cov[key]["covered_from_s"], cov[key]["covered_to_s"]) for key in ("truth", "loop") if key in cov]
    return {"samples": int(k.size), "k_first": int(k[0]), "k_last": int(k[-1]),
            "contiguous": bool(np.array_equal(k, np.arange(k[0], k[0] + k.size))),
            "complete": cov["complete"], "window_s": cov["window_s"],
            "covered_s": ([max(a for a, _ in covered), min(b for _, b in covered)]
                          if covered and all(a is not None for a, _ in covered) else None),
            "power_off_from_s": float(run.loop_col("t")[off[0]]) if off.size else None}


# -------------------------------------------------------------------------------- figures
def _plt():
    # lazy: matplotlib (~1 s) only when a figure is drawn, and its Agg backend chosen before pyplot loads
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt        # after use("Agg")
    return plt


def _rel(run, t):
    return np.asarray(t) - run.t_origin


def _time_label(runs) -> str:
    if all(math.isnan(r.t_cut) for r in runs):
        return "time from the record's start (s; no power cut)"
    if any(math.isnan(r.t_cut) for r in runs):
        return "time after power cut (s; a run without a cut: from its record's start)"
    return "time after power cut (s)"


def _mark_end(ax, run):
    """A vertical line where the analysis of the cut ends, when that is before the record's end."""
    t_cut, t_end, reason = analysis_window(run)
    if reason != M.END_OF_RECORD:
        ax.axvline(t_end - t_cut, color="0.4", ls=":", lw=1)
        ax.annotate(f"{run.catcher.upper()} analysis ends ({reason})", (t_end - t_cut, 0.98), rotation=90,
                    xycoords=("data", "axes fraction"), va="top", ha="right", fontsize=6, color="0.3")


def fig_orbit(runs, out: Path):
    plt = _plt()
    fig, axes = plt.subplots(1, len(runs), figsize=(5.2 * len(runs), 5), squeeze=False)
    for ax, run in zip(axes[0], runs):
        rr, rb = _geometry(run)
        c_um = (rb - rr) * 1e6
        th = np.linspace(0, 2 * np.pi, 361)
        ax.plot(c_um * np.cos(th), c_um * np.sin(th), "k--", lw=1, label=f"clearance {c_um:.0f} um")
        t_cut, t_end, _ = analysis_window(run)
        tr = _rel(run, run.col("t"))
        window = t_end - t_cut if math.isnan(run.t_cut) else min(0.2, t_end - t_cut)
        m = (tr >= 0) & (tr <= window)
        ax.plot(run.col(f"{CB}_journal_x")[m] * 1e6, run.col(f"{CB}_journal_y")[m] * 1e6, lw=0.6,
                label="journal (truth)")
        ext = _cb_extrapolation(run)
        if ext is not None:
            te = _rel(run, ext[0])
            me = (te >= 0) & (te <= window)
            ax.plot(ext[1][me] * 1e6, ext[2][me] * 1e6, lw=0.4, alpha=0.7, label="from probes (DAQ)")
        ax.set_aspect("equal")
        lim = 1.25 * c_um
        ax.set_xlim(-lim, lim)
        ax.set_ylim(-lim, lim)
        ax.set_xlabel("x (um)")
        ax.set_ylabel("y (um)")
        if math.isnan(run.t_cut):
            ax.set_title(f"{run.catcher.upper()}: levitated journal orbit (no power cut), {CB} CB, whole record")
        else:
            ax.set_title(f"{run.catcher.upper()}: journal orbit, {CB} CB, 0-{min(0.2, t_end - t_cut):.3g} s")
        ax.legend(loc="upper right", fontsize=7)
    fig.tight_layout()
    fig.savefig(out, dpi=120)
    plt.close(fig)


def _overlay(runs, out: Path, series, ylabel, title, t_end=None, scale=1.0):
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7.5, 4.2))
    for run in runs:
        for label, t, y, style in series(run):
            tr = _rel(run, t)
            m = tr >= -0.005 if t_end is None else (tr >= -0.005) & (tr <= t_end)
            ax.plot(tr[m], np.asarray(y)[m] * scale, style, lw=0.9, label=f"{run.catcher.upper()} {label}")
        _mark_end(ax, run)
    ax.set_xlabel(_time_label(runs))
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out, dpi=120)
    plt.close(fig)


def fig_force(runs, out):
    _overlay(runs, out, lambda r: [("contact force (truth)", r.col("t"), r.col(f"{CB}_normal_force"), "-")],
             "contact force F_n (N)", f"Contact force, {CB} CB", t_end=0.2)


def fig_speeds(runs, out):
    plt = _plt()
    fig, axes = plt.subplots(len(runs), 1, figsize=(7.5, 3.6 * len(runs)), squeeze=False)
    for ax, run in zip(axes[:, 0], runs):
        tr = _rel(run, run.col("t"))
        m = tr >= -0.005
        for col, lab in (("rotor_speed", "rotor"), (f"{CB}_inner_race_speed", "inner race"),
                         (f"{CB}_intermediate_race_speed", "intermediate race")):
            ax.plot(tr[m], run.col(col)[m], lw=1.0, label=f"{lab} (truth)")
        if run.speed is not None and run.speed.shape[0]:
            ts = _rel(run, run.speed_t)
            ms = ts >= -0.005
            for name, lab in (("rotor", "rotor"), (f"cb_{CB}_inner_race", "inner race"),
                              (f"cb_{CB}_intermediate_race", "intermediate race")):
                if name not in run.speed_names:
                    continue
                i = run.speed_names.index(name)
                ax.plot(ts[ms], run.speed[ms, i], ".", ms=1.5, label=f"{lab} (stripe sensor)")
        _mark_end(ax, run)
        ax.set_xlabel(_time_label(runs))
        ax.set_ylabel("speed (rad/s)")
        ax.set_title(f"{run.catcher.upper()}: speeds, {CB} CB")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    fig.savefig(out, dpi=120)
    plt.close(fig)


def fig_heat(runs, out):
    _overlay(runs, out, lambda r: [("rub heat E_r", r.col("t"), r.col(f"{CB}_rub_heat"), "-"),
                                   ("bearing heat E_b", r.col("t"), r.col(f"{CB}_bearing_heat"), "--")],
             "heat energy (J)", f"Rub and bearing heat, {CB} CB")


def fig_temperature(runs, out):
    def series(r):
        s = [("inner race (thermal model)", r.col("t"), r.col(f"{CB}_inner_race_temperature"), "-")]
        key = f"cb_{CB}_inner_race"
        if key in r.temperature:
            s.append(("inner race (IR thermometer)", r.temperature[key][0], r.temperature[key][1], "--"))
        return s
    _overlay(runs, out, series, "temperature (degC)", f"Inner-race temperature, {CB} CB")


FIGURES = {"orbit.png": fig_orbit, "contact_force.png": fig_force, "speeds.png": fig_speeds,
           "heat.png": fig_heat, "temperature.png": fig_temperature}


# -------------------------------------------------------------------------------- summary
ROWS = [                 # where the instruments measure a metric, their row follows the truth's
    ("peak_contact_force_N", "peak contact force 0-0.2 s (N)", "sim"),
    ("peak_journal_radius_m", "peak journal radius after 10 ms (um)", "sim"),
    ("peak_journal_radius_m", "peak journal radius, probes extrapolated (um)", "daq"),
    ("orbit_angular_range_deg", "orbit angular range in contact 0-0.2 s (deg)", "sim"),
    ("inner_race_spin_up_s", "inner-race spin-up t_bi (s)", "sim"),
    ("inner_race_spin_up_s", "inner-race spin-up t_bi, stripe sensors (s)", "daq"),
    ("intermediate_race_spin_up_s", "intermediate-race spin-up t_bo (s)", "sim"),
    ("intermediate_race_spin_up_s", "intermediate-race spin-up t_bo, stripe sensors (s)", "daq"),
    ("intermediate_to_inner_speed_ratio", "intermediate / inner speed, steady (fitted approach)", "sim"),
    ("intermediate_to_inner_speed_ratio", "intermediate / inner speed, stripe sensors", "daq"),
    ("rub_heat_0_2s_J", "rub heat at 0.2 s (J)", "sim"),
    ("bearing_heat_0_2s_J", "bearing heat at 0.2 s (J)", "sim"),
    ("max_temperature_rise_K", "max inner-race temperature rise (K)", "sim"),
    ("max_temperature_rise_K", "max temperature rise, IR thermometer (K)", "daq"),
]

#: The paper's value beside each row (docs/model.md §10): DDCB/SDCB ratio or DDCB value.
PAPER_TEXT = {
    ("peak_contact_force_N", "sim"): "ratio 0.70-0.80",
    ("peak_journal_radius_m", "sim"): "ratio ~0.70",
    ("orbit_angular_range_deg", "sim"): "DDCB ~120, SDCB ~270 (ratio ~0.44)",
    ("inner_race_spin_up_s", "sim"): "DDCB ~0.06",
    ("inner_race_spin_up_s", "daq"): "DDCB ~0.04 (experiment)",
    ("intermediate_race_spin_up_s", "sim"): "DDCB ~0.2",
    ("intermediate_race_spin_up_s", "daq"): "DDCB ~0.15 (experiment)",
    ("intermediate_to_inner_speed_ratio", "sim"): "DDCB ~0.17",
    ("rub_heat_0_2s_J", "sim"): "ratio ~0.75",
    ("max_temperature_rise_K", "sim"): "ratio ~0.50 (experiment)",
    ("max_temperature_rise_K", "daq"): "ratio ~0.50 (experiment)",
}


def _fmt(key, v, reason=None):
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return f"n/a ({reason})" if reason else "n/a"
    if key.endswith("_m"):
        return f"{v * 1e6:.1f}"
    return f"{v:.4g}"


def _cell(result, src, key):
    if "levitated" in result:
        return "n/a (no power cut)"
    part = result.get(src) or {}
    return _fmt(key, part.get(key), (part.get("not_covered") or {}).get(key))


def _record_text(r) -> str:
    """How much of the drop a run's bag holds and how much is analysed."""
    if "record_after_cut_s" not in r:
        return "no truth record after the cut"
    text = f"record {r['record_after_cut_s']:.3f} s after the cut"
    if r.get("analysis_end_reason", M.END_OF_RECORD) != M.END_OF_RECORD:
        text += (f", analysed to {r['analysed_after_cut_s']:.3f} s ({r['analysis_end_reason']} at "
                 f"t = {r['analysis_end_s']:.4f} s)")
    return text


def summary_markdown(results, pair) -> str:
    lines = ["# Rotor-drop report", ""]
    for r in results:
        loop = r.get("loop") or {}
        held = (f"; control loop: {loop['samples']} samples k {loop['k_first']}..{loop['k_last']}"
                f"{'' if loop['complete'] else ' (INCOMPLETE: rows do not cover the whole window)'}"
                f"{'' if loop['contiguous'] else ' (GAPS)'}") if loop.get("samples") else ""
        lev = r.get("levitated")
        if lev:
            touched = [side for side, yes in lev["touched_catcher_bearing"].items() if yes]
            lines.append(f"- **{r['name']}** ({r['catcher'].upper()}), bag `{r['bag']}`: NO POWER CUT in this "
                         f"recording (trigger: {lev['trigger']}; t = {lev['record_s'][0]:.4f} .. "
                         f"{lev['record_s'][1]:.4f} s, sim time): the levitated rotor at "
                         f"{lev['rotor_speed_hz']:.4g} Hz, journal orbit at the {CB} CB up to "
                         f"{lev['max_journal_radius_m'] * 1e6:.1f} um "
                         f"({lev['max_journal_radius_fraction_of_clearance']:.3f} x clearance), "
                         + (f"touching the {' and '.join(touched)} catcher bearing" if touched
                            else "no catcher-bearing contact") + f"; no drop metrics{held}")
            continue
        lines.append(f"- **{r['name']}** ({r['catcher'].upper()}), bag `{r['bag']}`, power cut at "
                     f"t = {r['t_cut_s']:.4f} s (sim time); {_record_text(r)}{held}")
    lines += ["", "Metrics of the left catcher bearing, times after the power cut, over the analysed record "
              "(up to the first restore or next cut). *sim*: the plant's truth topic; *daq*: the emulated "
              "instruments (stripe sensors, IR thermometer, probes). n/a: the analysed record does not "
              "cover the metric's window, or the quantity does not occur (reason given).", ""]
    if pair:
        d, s = pair
        lines += ["| metric | source | DDCB | SDCB | DDCB/SDCB | paper |",
                  "|---|---|---|---|---|---|"]
        for key, label, src in ROWS:
            a, b = d[src].get(key), s[src].get(key)
            ratio = (a / b) if (a is not None and b not in (None, 0) and not math.isnan(a) and not math.isnan(b)) \
                else math.nan
            paper = PAPER_TEXT.get((key, src), "")
            lines.append(f"| {label} | {src} | {_cell(d, src, key)} | {_cell(s, src, key)} | "
                         f"{'n/a' if math.isnan(ratio) else f'{ratio:.3f}'} | {paper} |")
    else:
        cols = " | ".join(r["name"] for r in results)
        lines += [f"| metric | source | {cols} | paper |", "|---|---|" + "---|" * len(results) + "---|"]
        for key, label, src in ROWS:
            vals = " | ".join(_cell(r, src, key) for r in results)
            paper = PAPER_TEXT.get((key, src), "")
            lines.append(f"| {label} | {src} | {vals} | {paper} |")
    lines += ["", "t_bi: the first time from which R_b w_bi stays within "
              f"{M.SPINUP_BAND:.0%} of R_r w for {M.SPINUP_HOLD_S * 1e3:g} ms, both averaged over the stripe "
              "sensors' window (the truth's speeds averaged the same way). t_bo and the speed ratio: the "
              "approach q_inf (1 - exp(-(t - t0)/tau)) fitted to w_bo/w_bi from 0.05 s after the cut; t_bo = "
              "t0 + tau ln 20 (95 % of q_inf), ratio = q_inf. Heat at 0.2 s: E(t_cut + 0.2 s) - "
              "E(t_cut).", "", "Figures: " + ", ".join(f"[{f}]({f})" for f in FIGURES), ""]
    return "\n".join(lines)


def _clean(o):
    if isinstance(o, float) and (math.isnan(o) or math.isinf(o)):
        return None
    if isinstance(o, dict):
        return {k: _clean(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_clean(v) for v in o]
    return o


def report_dir(bags, out=None) -> Path:
    """The report directory: ``out``, else ``<first bag>/report`` (``report_vs_<second>`` for two)."""
    bags = [Path(b) for b in bags]
    return Path(out) if out else bags[0] / ("report" if len(bags) == 1 else f"report_vs_{bags[1].name}")


def refusal(bags, out=None) -> str | None:
    """The one line refusing the command before anything is read or written, or None."""
    for option, b in zip(("bag", "--compare"), bags):
        why = unreadable_reason(b)
        if why:
            return f"{option} {str(b)!r}: {why}"
    target = report_dir(bags, out)
    why = unwritable(target, kind="dir")
    if why:
        return f"--out {str(target)!r}: the report cannot be written: {why}"
    return None


def analyze(bags, out=None, progress=print) -> dict:
    """Load the bags, compute the metrics, write figures and summaries; returns the summary."""
    bags = [Path(b) for b in bags]
    out = report_dir(bags, out)
    runs = []
    for b in bags:
        progress(f"amb-analyze: reading {b}")
        run = load_run(b, keep_raw=False)
        if run.truth is None:
            raise ValueError(f"{b}: no /amb/truth/signals messages: the report needs the truth topic")
        runs.append(run)
    out.mkdir(parents=True, exist_ok=True)      # only once every bag has been read
    results = [run_metrics(r) for r in runs]
    pair = None
    by = {r["catcher"]: r for r in results}
    if len(results) == 2 and set(by) == {"ddcb", "sdcb"}:
        pair = (by["ddcb"], by["sdcb"])
    for name, fn in FIGURES.items():
        progress(f"amb-analyze: drawing {out / name}")
        fn(runs, out / name)
    summary = {"runs": results, "figures": [str(out / f) for f in FIGURES], "paper": M.PAPER}
    if pair:
        summary["comparison"] = {"ddcb": pair[0]["name"], "sdcb": pair[1]["name"],
                                 "ratios_sim": M.ddcb_sdcb_ratios(pair[0]["sim"], pair[1]["sim"])}
    (out / "summary.json").write_text(json.dumps(_clean(summary), indent=2))
    (out / "summary.md").write_text(summary_markdown(results, pair))
    summary["out"] = str(out)
    return summary


def main(argv=None) -> int:
    ap = cli_types.ArgumentParser(prog="amb-analyze", description=__doc__.split("\n\n")[0])
    ap.add_argument("bag", help="bag directory bags/<run>")
    ap.add_argument("--compare", help="second bag (e.g. the SDCB run beside a DDCB run)")
    ap.add_argument("--out", help="output directory (default <bag>/report)")
    args = ap.parse_args(argv)
    bags = [args.bag] + ([args.compare] if args.compare else [])
    why = refusal(bags, args.out)
    if why:
        print(f"amb-analyze: {why}", file=sys.stderr)
        return 2
    try:
        s = analyze(bags, args.out)
    except (OSError, ValueError, KeyError, AnyReaderError) as exc:
        print(f"amb-analyze: {exc}", file=sys.stderr)
        return 1
    for r in s["runs"]:
        if "levitated" in r:
            print(f"amb-analyze: {r['bag']}: no power cut in this recording: levitated figures, no drop metrics")
    print(f"amb-analyze: report in {s['out']} (summary.md, summary.json, {len(FIGURES)} figures)")
    return 0


if __name__ == "__main__":
    sys.exit(main())

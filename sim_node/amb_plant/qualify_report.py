"""The qualification report: Markdown and figures of one or two :class:`~amb_plant.qualify.QualifyResult`.

Figures: Bode magnitude and phase of G_s per axis with the ISO 14839-3 zone limits, the Nyquist
plot of G_o with the circles |1 + G_o| = 1/3, 1/4, 1/5 (the same limits: G_s = 1/(1 + G_o)), the
levitated orbit with the ISO 14839-2 circles (0.3, 0.4, 0.5 c_min) and the clearance, and the
lift-off / restore transients of the linear and the nonlinear magnet.
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402  (after the backend is chosen)
import numpy as np  # noqa: E402

from .qualify import ORBIT_ZONES, SENSITIVITY_ZONES, QualifyResult  # noqa: E402

_STYLES = ("-", "--")


def _db(x):
    return 20.0 * np.log10(np.maximum(np.abs(x), 1e-300))


def bode_figure(results, labels, path):
    axes_names = sorted({a for r in results for a in r.sensitivity}, key="x1y1x2y2".index)
    fig, ax = plt.subplots(2, 1, figsize=(9, 7), sharex=True)
    for r, label, style in zip(results, labels, _STYLES):
        for axis in axes_names:
            ch = r.sensitivity.get(axis)
            if ch is None or not ch.stable or ch.f_hz.size == 0:
                continue
            ax[0].semilogx(ch.f_hz, _db(ch.g_s), style, lw=1.2, label=f"{label} {axis}")
            ax[1].semilogx(ch.f_hz, np.degrees(np.unwrap(np.angle(ch.g_s))), style, lw=1.0, label=f"{label} {axis}")
    for zone, limit in SENSITIVITY_ZONES:
        ax[0].axhline(_db(limit), color="grey", lw=0.8, ls=":")
        ax[0].text(ax[0].get_xlim()[0] if ax[0].lines else 10, _db(limit) + 0.2, f"{zone}/{chr(ord(zone) + 1)} "
                   f"|G_s| = {limit:g} ({_db(limit):.1f} dB)", fontsize=7, color="grey")
    ax[0].set_ylabel("|G_s| (dB)")
    ax[0].set_title("Sensitivity G_s = V'/E per axis (ISO 14839-3), other axes closed")
    ax[0].grid(True, which="both", alpha=0.3)
    ax[0].legend(fontsize=7, ncol=2)
    ax[1].set_ylabel("phase (deg)")
    ax[1].set_xlabel("frequency (Hz)")
    ax[1].grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def nyquist_figure(results, labels, path):
    fig, ax = plt.subplots(figsize=(7, 7))
    for r, label, style in zip(results, labels, _STYLES):
        for axis, ch in r.sensitivity.items():
            if not ch.stable or ch.f_hz.size == 0:
                continue
            ax.plot(ch.g_o.real, ch.g_o.imag, style, lw=1.0, label=f"{label} {axis}")
    th = np.linspace(0, 2 * np.pi, 200)
    for zone, limit in SENSITIVITY_ZONES:
        ax.plot(-1 + np.cos(th) / limit, np.sin(th) / limit, ":", color="grey", lw=0.8)
        ax.text(-1 + 1 / limit / math.sqrt(2), 1 / limit / math.sqrt(2), f"|G_s| = {limit:g}", fontsize=7, color="grey")
    ax.plot([-1], [0], "k+", ms=10)
    ax.set_xlim(-4, 2)
    ax.set_ylim(-3, 3)
    ax.set_aspect("equal")
    ax.grid(True, alpha=0.3)
    ax.set_xlabel("Re G_o")
    ax.set_ylabel("Im G_o")
    ax.set_title("Open loop G_o = -V/V' (circles: ISO 14839-3 zone limits around -1)")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def orbit_figure(results, labels, path):
    fig, axs = plt.subplots(1, 2, figsize=(10, 5))
    c = results[0].clearance_m * 1e6
    th = np.linspace(0, 2 * np.pi, 200)
    for plane, ax in enumerate(axs):
        for r, label, style in zip(results, labels, _STYLES):
            d = r.orbit_xy
            if d.size:
                ax.plot(d[:, 2 * plane] * 1e6, d[:, 2 * plane + 1] * 1e6, style, lw=0.8, label=label)
        for zone, share in ORBIT_ZONES:
            ax.plot(share * c * np.cos(th), share * c * np.sin(th), ":", color="grey", lw=0.8)
            ax.text(share * c / math.sqrt(2), share * c / math.sqrt(2), f"{zone}/{chr(ord(zone) + 1)}", fontsize=7,
                    color="grey")
        ax.plot(c * np.cos(th), c * np.sin(th), "k-", lw=1.0)
        ax.set_aspect("equal")
        ax.set_xlim(-1.1 * c, 1.1 * c)
        ax.set_ylim(-1.1 * c, 1.1 * c)
        ax.set_xlabel("x (um)")
        ax.set_ylabel("y (um)")
        ax.set_title(f"probe plane {plane + 1}: levitated orbit, ISO 14839-2 zones, clearance")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def transient_figure(results, labels, path):
    fig, axs = plt.subplots(2, 2, figsize=(11, 7), sharex="col")
    c = results[0].clearance_m * 1e6
    for col, kind in enumerate(("liftoff", "restore")):
        for r, label, style in zip(results, labels, _STYLES):
            for tr in r.transients:
                if tr.kind != kind:
                    continue
                name = f"{label} {tr.model}" if len(results) > 1 else tr.model
                axs[0, col].plot(tr.t * 1e3, tr.radius_m * 1e6, style, lw=1.0, label=name)
                axs[1, col].plot(tr.t * 1e3, tr.current_A, style, lw=1.0, label=name)
        axs[0, col].axhline(c, color="k", lw=0.8)
        axs[0, col].set_ylabel("probe-plane radius (um)")
        axs[0, col].set_title("lift-off from rest" if kind == "liftoff" else "restore at speed")
        axs[1, col].set_ylabel("largest |i_c| (A)")
        axs[1, col].set_xlabel("time after power on (ms)")
        for a in axs[:, col]:
            a.grid(True, alpha=0.3)
            if a.lines:
                a.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _fmt(v, spec=".3f"):
    return "–" if v is None else format(v, spec)


def markdown(results, labels) -> str:
    r0 = results[0]
    lines = ["# Controller qualification (ISO 14839-3 sensitivity, ISO 14839-2 orbit, lift-off)", ""]
    for r, label in zip(results, labels):
        lines.append(f"- **{label}**: {r.controller}; controller stability: {r.stability}")
    o = r0.options
    lines += ["", f"Embedded placement, {o.catcher.upper()}, running speed "
              f"{r0.orbit.get('speed_hz', float('nan')):g} Hz, catcher clearance c_min = {r0.clearance_m * 1e6:.0f} um. "
              f"Excitation: multisine at the probe injection point of each axis (the others closed), lines "
              f"{o.f_min_hz:g}-{o.f_max_hz:g} Hz every {o.resolution_hz:g} Hz (rounded to divide the running speed), "
              f"the running speed's harmonics included (the unbalance response, measured without excitation, "
              f"subtracted), {o.settle_periods} settling + {o.periods} measured periods; the peak refined by a "
              f"zoomed multisine around the largest line.", ""]
    for r, label in zip(results, labels):
        for axis, ch in r.sensitivity.items():
            if ch.stable and ch.g_s.size and ch.resolution_hz:
                lines.append(f"- {label} {axis}: {ch.describe_peak()}")
    for r, label in zip(results, labels):
        for note in r.notes:
            lines.append(f"- {label}: {note}")
    lines += ["", "## Sensitivity G_s (ISO 14839-3: A < 3 (9.5 dB), B < 4 (12 dB), C < 5 (14 dB), D above)", "",
              "| axis | " + " | ".join(f"{label} peak \\|G_s\\| | dB | at Hz | zone" for label in labels) + " |",
              "|---|" + "---|---|---|---|" * len(results)]
    for axis in [a for a in ("x1", "y1", "x2", "y2") if any(a in r.sensitivity for r in results)]:
        cells = []
        for r in results:
            ch = r.sensitivity.get(axis)
            if ch is None:
                cells += ["", "", "", ""]
            elif not ch.stable:
                cells += ["unstable", "–", "–", "D"]
            else:
                cells += [f"{ch.peak:.3f}", f"{20 * math.log10(ch.peak):.2f}", f"{ch.peak_hz:g}", ch.zone]
        lines.append(f"| {axis} | " + " | ".join(cells) + " |")
    lines.append("| **worst** | " + " | ".join(f"| | | **{r.zone}**" for r in results) + " |")
    for r, label in zip(results, labels):
        for axis, ch in r.sensitivity.items():
            if not ch.stable:
                lines.append(f"\n{label} {axis}: {ch.reason}.")
    lines += ["", "![Bode of G_s](bode_gs.png)", "", "![Nyquist of G_o](nyquist_go.png)", "",
              "## Levitated orbit (ISO 14839-2: A <= 0.3, B <= 0.4, C <= 0.5 c_min, D above)", "",
              "| controller | largest radius at the probe planes | share of c_min | zone |", "|---|---|---|---|"]
    for r, label in zip(results, labels):
        rad = r.orbit.get("radius_m")
        lines.append(f"| {label} | {_fmt(None if rad is None else rad * 1e6, '.1f')} um | "
                     f"{_fmt(r.orbit.get('fraction_of_clearance'))} | {r.orbit.get('zone')} |")
    lines += ["", "![orbit](orbit.png)", "", "## Lift-off from rest and restore at speed", "",
              "Lift-off: rotor at rest on both catcher bearings, power off, then on with the law pre-loaded; "
              "restore: power cut at speed; the rotor falls onto the catcher bearings and rubs for "
              f"{o.rub_s * 1e3:g} ms from its first contact, then the power comes back (worst of "
              f"{o.restore_phases} cut phases over a revolution; state at power-on in the JSON). Lift-off time: both journals free from then on; "
              f"settled: probe-plane radius within 0.1 c_min of its final value from then on. Magnets: linear = "
              f"eq. 2 (the paper); nonlinear = the differential pair with flux saturation and a voltage-limited "
              f"amplifier (amb_plant.qualify.NONLINEAR_VARIANT, unless paper.yaml already sets them).", "",
              "| controller | test | magnet | lifted off | t_liftoff (ms) | t_settle (ms) | peak \\|i_c\\| (A) | note |",
              "|---|---|---|---|---|---|---|---|"]
    for r, label in zip(results, labels):
        for tr in r.transients:
            j = tr.as_json()
            lines.append(f"| {label} | {tr.kind} | {tr.model} | {'yes' if tr.lifted else 'NO'} | "
                         f"{_fmt(None if tr.t_liftoff_s is None else tr.t_liftoff_s * 1e3, '.2f')} | "
                         f"{_fmt(None if tr.t_settle_s is None else tr.t_settle_s * 1e3, '.2f')} | "
                         f"{_fmt(j['peak_current_A'], '.3f')} | {tr.reason or tr.note} |")
    lines += ["", "![lift-off and restore](transients.png)", ""]
    for r, label in zip(results, labels):
        lines.append(f"{label}: {r.samples} control samples in {r.wall_s:.1f} s wall.")
    return "\n".join(lines) + "\n"


def write_report(results: list[QualifyResult], labels: list[str], out_dir) -> Path:
    """Markdown (``qualification.md``), figures and ``qualification.json`` in ``out_dir``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    bode_figure(results, labels, out / "bode_gs.png")
    nyquist_figure(results, labels, out / "nyquist_go.png")
    orbit_figure(results, labels, out / "orbit.png")
    transient_figure(results, labels, out / "transients.png")
    md = out / "qualification.md"
    md.write_text(markdown(results, labels))
    data = {label: r.as_json() for r, label in zip(results, labels)}
    (out / "qualification.json").write_text(json.dumps(data, indent=1))
    return md

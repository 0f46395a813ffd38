"""DIR/calibration.json and DIR/calibration.md with the figures: recording vs fitted model.

Figures (left catcher bearing, DAQ channels on both sides): ``orbit.png`` the journal centre at
the CB plane from the probes, ``speeds.png`` the stripe speeds of the rotor and the races,
``temperature.png`` the IR thermometer; the model's seeds at the fitted values as thin lines,
the recording (a bag source) in black.
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")       # files only: the report runs on servers without a display
import matplotlib.pyplot as plt  # noqa: E402  (after the backend choice)

from .figures import FIGURES  # noqa: E402

SPEED_LINES = (("speed_rotor", "rotor"), ("speed_cb_left_inner_race", "inner race"),
               ("speed_cb_left_intermediate_race", "intermediate race"))


def _save(fig, ax, title: str, path: Path, legend_columns: int = 1) -> str:
    """Title, grid and legend of one report figure; written to ``path`` and closed. Its file name."""
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, ncol=legend_columns)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path.name


def figures(result, recording, out: Path) -> list[str]:
    model = result["_model_traces"]
    names = []
    fig, ax = plt.subplots(figsize=(5, 5))
    for i, tr in enumerate(model):
        if "orbit_x" in tr:
            ax.plot(tr["orbit_x"] * 1e6, tr["orbit_y"] * 1e6, lw=0.5, alpha=0.6, label="model (seeds)" if i == 0 else None)
    if recording and "orbit_x" in recording:
        ax.plot(recording["orbit_x"] * 1e6, recording["orbit_y"] * 1e6, "k", lw=0.7, label="recording")
    ax.set_aspect("equal")
    ax.set_xlabel("x at the CB (um, probes)")
    ax.set_ylabel("y at the CB (um, probes)")
    names.append(_save(fig, ax, "orbit, left CB", out / "orbit.png"))

    fig, ax = plt.subplots(figsize=(7.5, 4))
    colours = ("tab:blue", "tab:orange", "tab:green")
    for (key, label), c in zip(SPEED_LINES, colours):
        for i, tr in enumerate(model):
            if key in tr:
                ax.plot(tr["speed_t"], tr[key], color=c, lw=0.6, alpha=0.5,
                        label=f"{label} (model)" if i == 0 else None)
        if recording and key in recording:
            ax.plot(recording["speed_t"], recording[key], color=c, lw=1.4, ls="--", label=f"{label} (recording)")
    ax.set_xlabel("time after power cut (s)")
    ax.set_ylabel("stripe speed (rad/s)")
    names.append(_save(fig, ax, "race speeds, left CB", out / "speeds.png", legend_columns=2))

    fig, ax = plt.subplots(figsize=(7.5, 3.6))
    for i, tr in enumerate(model):
        if "temperature_t" in tr:
            ax.plot(tr["temperature_t"], tr["temperature_C"], color="tab:red", lw=0.6, alpha=0.5,
                    label="model (seeds)" if i == 0 else None)
    if recording and "temperature_t" in recording:
        ax.plot(recording["temperature_t"], recording["temperature_C"], "k--", lw=1.2, label="recording")
    ax.set_xlabel("time after power cut (s)")
    ax.set_ylabel("inner race, IR thermometer (degC)")
    names.append(_save(fig, ax, "temperature, left CB", out / "temperature.png"))
    return names


def _fmt(name, v):
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    scale = FIGURES[name][3]
    return f"{v * scale:.4g}"


def markdown(result, figure_files) -> str:
    lines = [f"# Calibration of the model to `{result['source']}`", "",
             f"Source: {'a recorded drop (bag), its DAQ channels' if result['source_kind'] == 'bag' else 'target figures'}; "
             f"catcher {result['catcher'].upper()}; {len(result['seeds'])} seeds per point "
             f"({', '.join(map(str, result['seeds']))}); drops {result['after_drop_s']:g} s after the cut; "
             f"{result['drops']} drops in {result['wall_s']:.0f} s on {result['workers']} workers "
             f"({result['drops_per_hour']:.0f} drops/hour).", "",
             "## Fitted values", "", "| key | search range | fitted | 95 % interval |", "|---|---|---|---|"]
    for key, f in result["fitted"].items():
        lo, hi = result["search"][key]
        lines.append(f"| `{key}` | {lo:g} .. {hi:g} | {f['value']:.4g} | {f['ci95'][0]:.4g} .. {f['ci95'][1]:.4g} |")
    lines += ["", "Interval: 2.5-97.5 % of the minima of "
              f"{result['bootstrap']['resamples']} bootstrap resamples (seeds drawn with replacement, targets "
              "drawn from their uncertainty).", "",
              "## Misfit per figure (an ensemble of drops at the fitted values)", "",
              "| figure | unit | target | sigma | model median | seeds | z |", "|---|---|---|---|---|---|---|"]
    for name, m in result["misfit"].items():
        unit = FIGURES[name][2]
        seeds = ", ".join(_fmt(name, v) for v in m["model_seeds"])
        z = "-" if m["z"] is None else f"{m['z']:+.2f}"
        lines.append(f"| {FIGURES[name][1]} | {unit} | {_fmt(name, m['target'])} | {_fmt(name, m['sigma'])} | "
                     f"{_fmt(name, m['model_median'])} | {seeds} | {z} |")
    lines += ["", f"chi^2 = {result['chi2']:.3g} over {len(result['misfit'])} figures." if result["chi2"] is not None
              else "", "", "## Rounds", "", "| round | fitted | 95 % interval |", "|---|---|---|"]
    for r in result["rounds"]:
        lines.append(f"| {r['round']} | " + ", ".join(f"{k} = {v:.4g}" for k, v in r["fitted"].items()) + " | "
                     + ", ".join(f"{a:.4g} .. {b:.4g}" for a, b in r["ci95"].values()) + " |")
    lines += ["", "## Recording vs fitted model (DAQ channels, left CB)", ""]
    lines += [f"![{f}]({f})" for f in figure_files]
    return "\n".join(lines) + "\n"


def write(result, recording, out: Path) -> Path:
    out.mkdir(parents=True, exist_ok=True)
    files = figures(result, recording, out)
    public = {k: v for k, v in result.items() if not k.startswith("_")}
    (out / "calibration.json").write_text(json.dumps(public, indent=1))
    (out / "calibration.md").write_text(markdown(result, files))
    return out / "calibration.json"

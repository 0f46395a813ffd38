"""``amb-campaign report DIR``: what a study found, as Markdown with figures.

From ``DIR/results.parquet`` (and parts not yet compacted):

1. **Distributions per grid point**: box plots over seeds of each metric, DDCB and SDCB side by
   side (``fig_<metric>.png``), and tables of the medians with their 95 % bootstrap confidence
   intervals (percentile method, seeds resampled with replacement within each catcher).
2. **DDCB vs SDCB**: the ratio of the medians with its bootstrap interval (the two samples
   resampled independently), so "DDCB 30 % lower" comes with its uncertainty.
3. **Whirl map** over two grid keys (``whirl_map.png``): per cell the share of drops whose class
   is backward whirl and the most frequent class (criterion: :mod:`amb_plant.whirl`).
4. **Sensitivities** of each metric to each varied key (``sensitivity.png``): Spearman's rank
   correlation over all drops (robust to the chaos of single drops) and the elasticity
   d ln(median) / d ln(key) of a least-squares line through the per-level medians.
5. **Sobol indices** when the spec samples with ``method: sobol``: first-order S1 and total ST
   per metric, key and catcher, with their 95 % bootstrap half-widths
   (:mod:`amb_plant.campaign.sobol`, SALib).
"""
from __future__ import annotations

import json
import math
import platform
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")       # files only: the report runs on servers without a display
import matplotlib.pyplot as plt  # noqa: E402  (after the backend choice)
import numpy as np  # noqa: E402
from scipy import stats  # noqa: E402

from ..whirl import BACKWARD, WHIRL_CLASSES, WHIRL_CONTACT, WHIRL_RATIO_MIN  # noqa: E402
from .sobol import sobol_indices, sobol_spec  # noqa: E402

#: (column, label, scale, unit) of the metrics the report shows when present
METRICS = (
    ("peak_contact_force_left_N", "peak contact force, left (0-0.2 s)", 1.0, "N"),
    ("peak_journal_radius_left_m", "peak journal radius, left", 1e6, "um"),
    ("orbit_angular_range_left_deg", "orbit angular range in contact, left (0-0.2 s)", 1.0, "deg"),
    ("t_inner_race_spinup_s", "inner-race spin-up time t_bi", 1.0, "s"),
    ("rub_heat_left_J_0p2s", "rub heat, left, at 0.2 s", 1.0, "J"),
    ("max_contact_stress_left_inner_bearing_inner_GPa", "max Hertz stress, left 61801 inner contact", 1.0, "GPa"),
    ("max_contact_stress_left_inner_bearing_outer_GPa", "max Hertz stress, left 61801 outer contact", 1.0, "GPa"),
    ("max_contact_stress_left_outer_bearing_inner_GPa", "max Hertz stress, left 61805 inner contact", 1.0, "GPa"),
    ("inner_race_temperature_rise_left_K", "max inner-race temperature rise, left", 1.0, "K"),
    ("backward_whirl_s_left", "time in backward whirl, left", 1.0, "s"),
    ("impacts_left", "impacts (contact onsets), left", 1.0, ""),
    ("rotor_speed_end_hz", "rotor speed at the end", 1.0, "Hz"),
    ("t_until_hz_s", "coast-down time to until_hz", 1.0, "s"),
)
CONFIDENCE = 0.95


def _fmt(v, scale=1.0):
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    v = v * scale
    if v == 0:
        return "0"
    a = abs(v)
    if a >= 100:
        return f"{v:.0f}"
    return f"{v:.3g}"


def _ci_text(est, ci, scale=1.0):
    if est is None:
        return "-"
    if ci is None:
        return _fmt(est, scale)
    return f"{_fmt(est, scale)} [{_fmt(ci[0], scale)}, {_fmt(ci[1], scale)}]"


def median_ci(x, n_boot, rng):
    """Median of ``x`` and its percentile bootstrap interval (None with fewer than 2 values)."""
    x = np.asarray(x, dtype=float)
    if x.size == 0:
        return None, None
    est = float(np.median(x))
    if x.size < 2:
        return est, None
    if np.all(x == x[0]):
        return est, (est, est)
    res = stats.bootstrap((x,), np.median, n_resamples=n_boot, method="percentile", vectorized=True,
                          confidence_level=CONFIDENCE, rng=rng)
    return est, (float(res.confidence_interval.low), float(res.confidence_interval.high))


def ratio_ci(a, b, n_boot, rng):
    """median(a) / median(b) and its bootstrap interval, a and b resampled independently."""
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    if a.size == 0 or b.size == 0 or np.median(b) == 0:
        return None, None
    est = float(np.median(a) / np.median(b))
    if a.size < 2 or b.size < 2:
        return est, None

    def stat(x, y, axis):
        return np.median(x, axis=axis) / np.median(y, axis=axis)
    if np.all(a == a[0]) and np.all(b == b[0]):
        return est, (est, est)
    with np.errstate(divide="ignore", invalid="ignore"):
        res = stats.bootstrap((a, b), stat, n_resamples=n_boot, method="percentile", vectorized=True,
                              paired=False, confidence_level=CONFIDENCE, rng=rng)
    lo, hi = float(res.confidence_interval.low), float(res.confidence_interval.high)
    return est, (lo, hi)


def _numeric(values):
    return all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values)


class _Data:
    """Columns of the results table as lists, with the grouping helpers the report needs."""

    def __init__(self, table, coordinates):
        self.cols = table.to_pydict()
        self.n = table.num_rows
        self.coords = [c for c in coordinates if c in self.cols]
        self.catchers = [cb for cb in ("ddcb", "sdcb") if cb in set(self.cols["cb"])]
        points = []
        for i in range(self.n):
            p = tuple(self.cols[c][i] for c in self.coords)
            if p not in points:
                points.append(p)
        self.points = sorted(points, key=lambda p: tuple((0, v) if _numeric([v]) else (1, str(v)) for v in p))

    def point_of(self, i):
        return tuple(self.cols[c][i] for c in self.coords)

    def values(self, metric, point=None, cb=None):
        col = self.cols.get(metric)
        if col is None:
            return np.zeros(0)
        out = [col[i] for i in range(self.n)
               if col[i] is not None and (cb is None or self.cols["cb"][i] == cb)
               and (point is None or self.point_of(i) == point)]
        return np.array(out, dtype=float)

    def label(self, point):
        if not self.coords:
            return "all drops"
        return ", ".join(f"{k.split('.')[-1]}={_fmt(v) if _numeric([v]) else v}" for k, v in zip(self.coords, point))


def write_campaign_report(store, out_dir, whirl_keys=None, n_boot=2000) -> Path:
    """Write ``REPORT.md`` and its figures into ``out_dir``; returns the Markdown path."""
    t0 = time.time()
    table = store.read_table()
    info = json.loads(store.campaign.read_text()) if store.campaign.exists() else {}
    coordinates = info.get("coordinates") or [c for c in table.column_names if "." in c]
    data = _Data(table, coordinates)
    _whirl_keys(data, whirl_keys)           # refused before any figure is written
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(20240601)
    metrics = [m for m in METRICS if data.values(m[0]).size]
    seeds_per = {cb: sorted({data.cols["seed"][i] for i in range(data.n) if data.cols["cb"][i] == cb})
                 for cb in data.catchers}
    versions = sorted(set(data.cols.get("code_version", [])))
    lines = [
        "# Drop campaign report",
        "",
        f"{data.n} drops from `{store.dir}`: {len(data.points)} grid point(s) over "
        f"{', '.join(f'`{c}`' for c in data.coords) or 'no varied key'}; catchers "
        f"{', '.join(cb.upper() for cb in data.catchers)}; seeds per cell: "
        + "; ".join(f"{cb.upper()} {len(s)}" for cb, s in seeds_per.items()) + ". "
        f"Medians with {CONFIDENCE:.0%} percentile-bootstrap intervals ({n_boot} resamples; seeds resampled "
        "within each catcher, the two catchers independently for the ratio). Code: "
        + ", ".join(f"`{v}`" for v in versions) + ".",
        "",
    ]
    if info.get("spec"):
        lines += ["Spec:", "", "```yaml", info["spec"].rstrip(), "```", ""]

    # 1 + 2: per grid point, each metric
    lines += ["## DDCB vs SDCB per grid point" if len(data.catchers) == 2 else "## Medians per grid point", ""]
    for key, label, scale, unit in metrics:
        fig = _box_figure(data, key, label, scale, unit, out / f"fig_{key}.png")
        u = f" ({unit})" if unit else ""
        lines += [f"### {label}{u}", "", f"![{label}]({fig.name})", ""]
        header = "| grid point | " + " | ".join(f"{cb.upper()} median [CI]" for cb in data.catchers)
        rule = "|---|" + "---|" * len(data.catchers)
        if len(data.catchers) == 2:
            header += " | DDCB/SDCB [CI]"
            rule += "---|"
        lines += [header + " |", rule]
        for point in data.points:
            cells = []
            samples = {}
            for cb in data.catchers:
                x = data.values(key, point, cb)
                samples[cb] = x
                est, ci = median_ci(x, n_boot, rng)
                cells.append(f"{_ci_text(est, ci, scale)} (n={x.size})")
            if len(data.catchers) == 2:
                est, ci = ratio_ci(samples["ddcb"], samples["sdcb"], n_boot, rng)
                cells.append(_ci_text(est, ci))
            lines.append(f"| {data.label(point)} | " + " | ".join(cells) + " |")
        lines.append("")
    if any(k == "max_contact_stress_left_inner_bearing_inner_GPa" for k, *_ in metrics):
        limit = data.values("iso76_static_limit_GPa")
        worst = max((float(np.max(data.values(c))) for c in data.cols
                     if c.startswith("max_contact_stress_") and data.values(c).size), default=float("nan"))
        lines += [f"ISO 76 static limit for ball bearings: {_fmt(float(limit[0]) if limit.size else 4.2)} GPa; "
                  f"the largest Hertz stress of any ball contact in this campaign: {_fmt(worst)} GPa.", ""]

    # 3: whirl map
    lines += ["## Whirl map", ""]
    lines += _whirl_section(data, whirl_keys, out)

    # 4: sensitivities
    lines += ["## Sensitivities", ""]
    lines += _sensitivity_section(data, metrics, out)

    # 5: Sobol indices
    sobol = sobol_spec(info)
    if sobol is not None:
        lines += ["## Sobol indices", ""]
        lines += _sobol_section(data, metrics, sobol, n_boot)

    lines += [f"Generated by `amb-campaign report` in {time.time() - t0:.1f} s on {platform.node()}.", ""]
    path = out / "REPORT.md"
    path.write_text("\n".join(lines) + "\n")
    return path


def _box_figure(data, key, label, scale, unit, path):
    n = len(data.points)
    fig, ax = plt.subplots(figsize=(max(5.0, 1.1 * n * len(data.catchers)), 3.8))
    width = 0.8 / max(len(data.catchers), 1)
    colours = {"ddcb": "tab:blue", "sdcb": "tab:orange"}
    for j, cb in enumerate(data.catchers):
        series = [data.values(key, p, cb) * scale for p in data.points]
        pos = [i + (j - (len(data.catchers) - 1) / 2) * width for i in range(n)]
        keep = [(s, q) for s, q in zip(series, pos) if s.size]
        if not keep:
            continue
        bp = ax.boxplot([s for s, _ in keep], positions=[q for _, q in keep], widths=width * 0.9,
                        patch_artist=True, manage_ticks=False, medianprops={"color": "black"},
                        showfliers=False)
        for box in bp["boxes"]:
            box.set_facecolor(colours[cb])
            box.set_alpha(0.5)
        for s, q in keep:       # every drop, so that a few seeds are seen as they are
            ax.plot(np.full(s.size, q), s, "o", ms=3, color=colours[cb], alpha=0.9)
        ax.plot([], [], color=colours[cb], lw=6, alpha=0.6, label=cb.upper())
    ax.set_xticks(range(n))
    ax.set_xticklabels([data.label(p) for p in data.points], rotation=30 if n > 3 else 0, ha="right" if n > 3 else "center",
                       fontsize=8)
    ax.set_ylabel(f"{label}{' (' + unit + ')' if unit else ''}", fontsize=8)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _whirl_keys(data, whirl_keys) -> list:
    """The whirl map's two grid keys (default: the first two varied); ValueError naming a wrong one."""
    keys = list(whirl_keys) if whirl_keys else data.coords[:2]
    for k in keys:
        if k not in data.coords:
            raise ValueError(f"--whirl-keys: {k!r} is not a varied key of this campaign "
                             f"(varied: {', '.join(data.coords) or 'none'})")
    return keys


def _whirl_section(data, whirl_keys, out):
    keys = _whirl_keys(data, whirl_keys)
    lines = []
    classes = {cb: {} for cb in data.catchers}
    for i in range(data.n):
        cb = data.cols["cb"][i]
        cell = tuple(data.cols[k][i] for k in keys)
        classes[cb].setdefault(cell, []).append(data.cols.get("whirl_class_left", [None] * data.n)[i])
    if len(keys) < 2:
        lines += ["A whirl map needs two varied keys; class counts of the left journal per catcher "
                  f"{'and ' + keys[0] if keys else ''}:", ""]
    else:
        fig, axes = plt.subplots(1, len(data.catchers), figsize=(5.2 * len(data.catchers), 4.2), squeeze=False)
        for ax, cb in zip(axes[0], data.catchers):
            xs = sorted({c[0] for c in classes[cb]})
            ys = sorted({c[1] for c in classes[cb]})
            share = np.full((len(ys), len(xs)), np.nan)
            for (x, y), cls in classes[cb].items():
                share[ys.index(y), xs.index(x)] = np.mean([c == BACKWARD for c in cls])
            im = ax.imshow(share, origin="lower", vmin=0, vmax=1, cmap="magma_r", aspect="auto")
            for (x, y), cls in classes[cb].items():
                top = max(WHIRL_CLASSES, key=lambda k: sum(c == k for c in cls))
                ax.text(xs.index(x), ys.index(y), top.replace(" ", "\n"), ha="center", va="center", fontsize=7,
                        color="tab:green")
            ax.set_xticks(range(len(xs)))
            ax.set_xticklabels([_fmt(v) for v in xs], fontsize=8)
            ax.set_yticks(range(len(ys)))
            ax.set_yticklabels([_fmt(v) for v in ys], fontsize=8)
            ax.set_xlabel(keys[0], fontsize=8)
            ax.set_ylabel(keys[1], fontsize=8)
            ax.set_title(f"{cb.upper()}: share of drops in backward whirl", fontsize=9)
            fig.colorbar(im, ax=ax, fraction=0.046)
        fig.tight_layout()
        fig.savefig(out / "whirl_map.png", dpi=110)
        plt.close(fig)
        lines += [f"Over `{keys[0]}` (x) and `{keys[1]}` (y), left journal; colour = share of drops classified "
                  "backward whirl, text = the most frequent class (criterion in `amb_plant/whirl.py`: a window "
                  f"of two revolutions is a whirl when the journal touches for >= {100 * WHIRL_CONTACT:.0f} % of it "
                  f"(brief separations allowed) and the orbit travels >= {WHIRL_RATIO_MIN:g} of the rotor's angle, "
                  "backward when against the spin; a drop is a whirl when it "
                  "whirls >= 10 % of the time after its first contact).", "", "![whirl map](whirl_map.png)", ""]
    header = "| " + " | ".join(keys) + " | catcher | " + " | ".join(WHIRL_CLASSES) + " |"
    lines += [header, "|" + "---|" * (len(keys) + 1 + len(WHIRL_CLASSES))]
    for cb in data.catchers:
        for cell, cls in sorted(classes[cb].items(), key=lambda kv: tuple(str(v) for v in kv[0])):
            lines.append("| " + " | ".join(_fmt(v) if _numeric([v]) else str(v) for v in cell) + f" | {cb.upper()} | "
                         + " | ".join(str(sum(c == k for c in cls)) for k in WHIRL_CLASSES) + " |")
    lines.append("")
    return lines


def _elasticity(xs, medians):
    """d ln(median) / d ln(x) of the least-squares line through (x, median), at the means."""
    xs = np.asarray(xs, dtype=float)
    med = np.asarray(medians, dtype=float)
    ok = np.isfinite(med)
    xs, med = xs[ok], med[ok]
    if xs.size < 2 or np.ptp(xs) == 0 or np.mean(med) == 0:
        return None
    slope = np.polyfit(xs, med, 1)[0]
    return float(slope * np.mean(xs) / np.mean(med))


def _sensitivity_section(data, metrics, out):
    keys = [k for k in data.coords if _numeric(data.cols[k]) and len(set(data.cols[k])) > 1]
    if not keys:
        return ["No numeric key varies in this campaign: no sensitivities.", ""]
    lines = ["Per metric and key: Spearman's rho over all drops of a catcher (p-value), and the elasticity "
             "S = d ln(median)/d ln(key) of the least-squares line through the medians at each level of the "
             "key (other keys and seeds pooled). |rho| near 1: the metric follows the key monotonically; "
             "S = 1: +1 % in the key gives +1 % in the median.", ""]
    rho_map = {cb: np.full((len(metrics), len(keys)), np.nan) for cb in data.catchers}
    lines += ["| metric | catcher | " + " | ".join(f"`{k}`" for k in keys) + " |",
              "|---|---|" + "---|" * len(keys)]
    for m, (metric, label, _, _) in enumerate(metrics):
        for cb in data.catchers:
            cells = []
            for j, k in enumerate(keys):
                idx = [i for i in range(data.n) if data.cols["cb"][i] == cb and data.cols[metric][i] is not None]
                x = np.array([data.cols[k][i] for i in idx], dtype=float)
                y = np.array([data.cols[metric][i] for i in idx], dtype=float)
                if x.size < 3 or np.ptp(x) == 0 or np.ptp(y) == 0:
                    cells.append("-")
                    continue
                res = stats.spearmanr(x, y)
                rho_map[cb][m, j] = res.statistic
                levels = sorted(set(x))
                s = _elasticity(levels, [np.median(y[x == v]) for v in levels])
                cells.append(f"{res.statistic:+.2f} (p={res.pvalue:.2g}), S={'-' if s is None else f'{s:+.2f}'}")
            lines.append(f"| {label} | {cb.upper()} | " + " | ".join(cells) + " |")
    lines.append("")
    fig, axes = plt.subplots(1, len(data.catchers), figsize=(2.2 + 1.3 * len(keys) * len(data.catchers) + 4,
                                                             0.35 * len(metrics) + 1.5), squeeze=False)
    for ax, cb in zip(axes[0], data.catchers):
        im = ax.imshow(rho_map[cb], vmin=-1, vmax=1, cmap="coolwarm", aspect="auto")
        ax.set_xticks(range(len(keys)))
        ax.set_xticklabels([k.split(".")[-1] for k in keys], fontsize=7, rotation=20)
        ax.set_yticks(range(len(metrics)))
        ax.set_yticklabels([m[0] for m in metrics] if ax is axes[0][0] else [], fontsize=7)
        ax.set_title(f"{cb.upper()}: Spearman rho", fontsize=9)
        fig.colorbar(im, ax=ax, fraction=0.046)
    fig.tight_layout()
    fig.savefig(out / "sensitivity.png", dpi=110)
    plt.close(fig)
    lines += ["![sensitivities](sensitivity.png)", ""]
    return lines


def _sobol_section(data, metrics, sobol, n_boot):
    ranges, n, seed = sobol
    keys = list(ranges)
    lines = [f"Saltelli-Sobol design of base N = {n} over {', '.join(f'`{k}`' for k in keys)} ({n * (len(keys) + 2)} "
             "points); per point the median over seeds. S1: the share of the metric's variance the key explains "
             "alone; ST: alone and with the other keys (ST - S1: its interactions). +- the 95 % bootstrap "
             "half-width (SALib). Few points give wide intervals, and S1 can come out below 0 then.", "",
             "| metric | catcher | " + " | ".join(f"`{k}` S1 | `{k}` ST" for k in keys) + " |",
             "|---|---|" + "---|---|" * len(keys)]
    coords = [c for c in data.coords if c in keys]
    if coords != keys:
        return lines[:2] + [f"The results lack the sampled keys ({', '.join(k for k in keys if k not in coords)}).", ""]
    notes = []
    for metric, label, _, _ in metrics:
        for cb in data.catchers:
            by_point = {}
            for i in range(data.n):
                if data.cols["cb"][i] == cb:
                    by_point.setdefault(tuple(float(data.cols[k][i]) for k in keys), []).append(data.cols[metric][i])
            idx, why = sobol_indices(lambda p: by_point.get(p, []), ranges, n, seed, metric, n_boot=min(n_boot, 1000))
            if idx is None:
                notes.append(f"- {label}, {cb.upper()}: {why}")
                continue
            cells = []
            for k in keys:
                r = idx[k]
                cells += [f"{_fmt(r['S1'])} +- {_fmt(r['S1_conf'])}", f"{_fmt(r['ST'])} +- {_fmt(r['ST_conf'])}"]
            lines.append(f"| {label} | {cb.upper()} | " + " | ".join(cells) + " |")
    lines.append("")
    if notes:
        lines += ["Left out:", ""] + notes + [""]
    return lines

"""What holds the integrator's step on a real drop (issue 11, item 1). Prints what it measured.

For DDCB drops (seeds 1-3, 0.5 s after the cut) the stepper writes a trace of every attempted
step (size, error norm, the state component that dominated the error estimate, contact modes,
state). Along the drop of each seed at the default rtol the Jacobian df/dy (central differences
of the compiled right-hand side, modes fixed) is taken at ~1500 accepted steps; its largest
|lambda| gives |h lambda|, and the method's stability function R(z) tells how close the step is
to the stability boundary (max |R(h lambda_i)| over the eigenvalues: near 1 = stability-bound).
Each step is put in a phase (priority stick > impact > rolling > flight):

* flight: both catcher bearings free;
* impact: a catcher bearing in slipping contact within ``IMPACT_S`` of its contact onset;
* rolling: slipping contact for longer than that;
* stick: a catcher bearing in stick.

The drops are repeated at rtol 1e-5 / 1e-6 / 1e-7: a step set by the error estimate of a pair of
order q shrinks like rtol^(1/(q+1)) (0.2 per decade for DOPRI5), a stability-held step does not.

Usage: python bench/step_analysis.py [--quick] [--method DOPRI5] [--figure docs/step_analysis.png]
"""
from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import numpy as np

from amb_plant import load_parameters
from amb_plant.integrate import stepper as S
from amb_plant.integrate.jacobian import fd_jacobian
from amb_plant.integrate.tableaus import method_id, tableau
from amb_plant.model import layout as L
from amb_plant.model.plant import state_scales
from amb_plant.scenario import cut_at_lowest_point, levitate, prepare_levitated

from bench_physics import _pin_one_core  # sibling benchmark script (bench/ is the script's directory)

SEEDS = (1, 2, 3)
RTOLS = (1e-5, 1e-6, 1e-7)
IMPACT_S = 2e-4          # a Hertz impact of the journal on the inner race lasts ~0.1 ms
PHASES = ("flight", "impact", "rolling", "stick")
JACOBIAN_SAMPLES = 1500
ROOT = Path(__file__).resolve().parents[1]


def state_names():
    names = ["x", "y", "tilt_x", "tilt_y", "vx", "vy", "tilt_rate_x", "tilt_rate_y", "spin_angle", "spin_speed"]
    cb = ["inner_x", "inner_y", "inner_vx", "inner_vy", "inner_angle", "inner_speed", "mid_x", "mid_y",
          "mid_vx", "mid_vy", "mid_angle", "mid_speed", "cage_inner", "cage_outer", "rub_heat",
          "bearing_heat", "temp_inner", "temp_mid", "temp_housing"]
    for side in ("left", "right"):
        names += [f"{side}_{n}" for n in cb]
    assert len(names) == L.N_STATE
    return names


def stability_function(method):
    """R(z) = 1 + z b^T (I - z A)^-1 1 of an explicit pair's propagated solution."""
    c, a, b, e, order, dense = tableau(method_id(method))
    s = len(c) - 1                       # FSAL: the last row of a is b, its stage is not used
    a, b = a[:s, :s], b[:s]
    one = np.ones(s)

    def r(z):
        return 1.0 + z * (b @ np.linalg.solve(np.eye(s) - z * a, one))
    return r


def stability_radius(r, angle):
    """Radius of the boundary |R(rho e^{i angle})| = 1 along a ray (bisection from inside)."""
    lo, hi = 1e-3, 1e-3
    while abs(r(hi * np.exp(1j * angle))) <= 1.0 and hi < 100:
        lo, hi = hi, hi * 1.25
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if abs(r(mid * np.exp(1j * angle))) <= 1.0:
            lo = mid
        else:
            hi = mid
    return lo


class StabilityRegion:
    """Boundary radius of |R(z)| <= 1 on a grid of ray angles in [pi/2, pi] (left half plane)."""

    def __init__(self, r, n=91):
        self.angles = np.linspace(math.pi / 2, math.pi, n)
        self.radii = np.array([stability_radius(r, a) for a in self.angles])

    def usage(self, z):
        """|z| / boundary radius along arg z: 1 = on the stability boundary (nan: right half plane)."""
        ang = abs(np.angle(z))
        if ang < math.pi / 2:
            return math.nan
        return abs(z) / float(np.interp(ang, self.angles, self.radii))


def drop_with_trace(params, seed, rtol, duration, method):
    """Levitate, cut at the lowest point, integrate ``duration`` s with the step trace on."""
    plant, ctrl = prepare_levitated(params, "ddcb", seed, rtol, method)
    levitate(plant, ctrl, params.simulation.levitation)
    cut_at_lowest_point(plant, ctrl)
    n_events = len(plant.events)
    plant.trace = np.zeros((int(duration * 1.2e6) + 1000, S.TRACE_WIDTH))
    plant.stats[S.STAT_TRACE] = 0
    stats0 = plant.stats.copy()
    t_cut = plant.t
    w = time.perf_counter()
    plant.advance(t_cut + duration)
    wall = time.perf_counter() - w
    tr = plant.trace[:plant.stats[S.STAT_TRACE]].copy()
    d = plant.stats - stats0
    return dict(plant=plant, t_cut=t_cut, trace=tr, events=plant.events[n_events:], wall=wall,
                rhs=int(d[S.STAT_RHS]), accepted=int(d[S.STAT_ACCEPTED]), rejected=int(d[S.STAT_REJECTED]))


def classify(run):
    """Phase index (into PHASES) of every trace row."""
    tr = run["trace"]
    t = tr[:, S.TRACE_T]
    phase = np.zeros(len(t), dtype=int)
    impact = np.zeros(len(t), dtype=bool)
    rolling = np.zeros(len(t), dtype=bool)
    stick = np.zeros(len(t), dtype=bool)
    for k in range(L.N_CB):
        mode = tr[:, S.TRACE_MODE + k].astype(int)
        onsets = np.array([e.t for e in run["events"] if e.kind == "contact" and e.cb == k] + [-1.0])
        onsets.sort()
        last = onsets[np.searchsorted(onsets, t, side="right") - 1]
        slipping = (mode == L.MODE_SLIP_POS) | (mode == L.MODE_SLIP_NEG)
        fresh = (last >= 0) & (t - last < IMPACT_S)
        impact |= slipping & fresh
        rolling |= slipping & ~fresh
        stick |= mode == L.MODE_STICK
    phase[rolling] = 2
    phase[impact] = 1
    phase[stick] = 3
    return phase


def contact_durations(run):
    out = []
    for k in range(L.N_CB):
        start = None
        for e in run["events"]:
            if e.cb != k:
                continue
            if e.kind == "contact":
                start = e.t
            elif e.kind == "separation" and start is not None:
                out.append(e.t - start)
                start = None
    return np.array(out)


def jacobian_samples(run, params, method, n_samples=JACOBIAN_SAMPLES):
    """(t, h, max |lambda|, lambda of largest modulus, stability usage, phase) at sampled accepted
    steps. The usage is max over the eigenvalues (|lambda| > 1e3 1/s, left half plane) of
    |h lambda| / the boundary radius of the method's stability region along arg lambda: a step held
    by stability sits at ~1 (the error estimator cuts it where the mode starts to grow)."""
    tr = run["trace"]
    plant = run["plant"]
    region = StabilityRegion(stability_function(method))
    acc = np.flatnonzero(tr[:, S.TRACE_ACCEPTED] > 0.5)
    pick = acc[:: max(1, len(acc) // n_samples)]
    phase = classify(run)
    delta = 1e-7 * state_scales(params)
    jac = np.empty((L.N_STATE, L.N_STATE))
    rows = []
    for i in pick:
        y = tr[i, S.TRACE_Y:S.TRACE_Y + L.N_STATE]
        mode = tr[i, S.TRACE_MODE:S.TRACE_MODE + L.N_CB].astype(np.int64)
        fd_jacobian(tr[i, S.TRACE_T], y, plant.p, plant.u, mode, delta, jac)
        lam = np.linalg.eigvals(jac)
        h = tr[i, S.TRACE_H]
        big = lam[np.argmax(np.abs(lam))]
        use = [region.usage(h * z) for z in lam if abs(z) > 1e3]
        use = [x for x in use if math.isfinite(x)]
        amp = max(use) if use else 0.0
        rows.append((tr[i, S.TRACE_T] - run["t_cut"], h, abs(big), big, amp, phase[i]))
    return rows


def phase_table(run, names):
    tr = run["trace"]
    phase = classify(run)
    acc = tr[:, S.TRACE_ACCEPTED] > 0.5
    h = tr[:, S.TRACE_H]
    out = {}
    for p, pname in enumerate(PHASES):
        m = phase == p
        ma = m & acc
        if not ma.any():
            out[pname] = None
            continue
        dom = tr[m & acc, S.TRACE_DOMINANT].astype(int)
        counts = np.bincount(dom, minlength=L.N_STATE)
        top = [(names[i], counts[i] / len(dom)) for i in np.argsort(counts)[::-1][:3] if counts[i]]
        out[pname] = dict(sim_time=float(h[ma].sum()), accepted=int(ma.sum()), rejected=int((m & ~acc).sum()),
                          mean_h=float(h[ma].sum() / ma.sum()), median_h=float(np.median(h[ma])), top=top)
    return out


def rejection_places(run):
    """Rejected steps: how many come right after an event restart (within the next 3 attempts)."""
    tr = run["trace"]
    t = tr[:, S.TRACE_T]
    rej = np.flatnonzero(tr[:, S.TRACE_ACCEPTED] < 0.5)
    ev_t = np.array(sorted(e.t for e in run["events"]))
    after_event = 0
    for i in rej:
        j = np.searchsorted(ev_t, t[i], side="right") - 1
        if j >= 0:
            # attempts since the event restart
            k = np.searchsorted(t, ev_t[j], side="left")
            if i - k < 3:
                after_event += 1
    return len(rej), after_event


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="0.1 s drops, seed 1 only")
    ap.add_argument("--method", default=None, help="stepper method (default: the parameter file's)")
    ap.add_argument("--figure", default=str(ROOT / "docs" / "step_analysis.png"))
    ap.add_argument("--json", default=None, help="write the numbers to this file")
    args = ap.parse_args(argv)
    _pin_one_core()
    params = load_parameters()
    method = (args.method or params.simulation.method).upper()
    duration = 0.1 if args.quick else 0.5
    seeds = SEEDS[:1] if args.quick else SEEDS
    names = state_names()
    r = stability_function(method)
    print(f"== step_analysis: {method}, DDCB, {duration} s after the cut, seeds {list(seeds)} ==")
    print(f"{method} stability boundary |R(z)| = 1: real axis {stability_radius(r, math.pi):.2f}, "
          f"imaginary axis {stability_radius(r, math.pi / 2):.2f}, damping ratio 0.18 "
          f"{stability_radius(r, math.pi - math.acos(0.18)):.2f}")
    runs = {}
    for rtol in RTOLS:
        for seed in seeds:
            runs[rtol, seed] = drop_with_trace(params, seed, rtol, duration, method)
            x = runs[rtol, seed]
            print(f"rtol {rtol:.0e} seed {seed}: {x['accepted']} accepted, {x['rejected']} rejected, "
                  f"{x['rhs']} rhs evals, {len(x['events'])} events, {x['wall']:.2f} s wall", flush=True)
    base = params.simulation.rtol
    report = {"method": method, "duration_s": duration, "seeds": list(seeds), "phases": {}, "jacobian": {}}
    dur = np.concatenate([contact_durations(runs[base, s]) for s in seeds])
    print(f"contact durations (onset to separation): median {np.median(dur) * 1e3:.3f} ms, "
          f"10-90 % {np.percentile(dur, 10) * 1e3:.3f}-{np.percentile(dur, 90) * 1e3:.3f} ms, n = {len(dur)}")

    # per phase: share of the time, steps, mean step, response to rtol, dominant error components
    print(f"\nper phase at rtol {base:.0e} (seeds pooled), mean accepted step vs rtol, and the slope "
          f"d log h / d log rtol (accuracy-bound {method}: 1/(q+1); stability-bound: ~0):")
    tables = {key: phase_table(run, names) for key, run in runs.items()}
    for pname in PHASES:
        rows = [tables[base, s][pname] for s in seeds if tables[base, s][pname]]
        if not rows:
            print(f"  {pname:8s}: not visited")
            continue
        sim = sum(x["sim_time"] for x in rows)
        acc = sum(x["accepted"] for x in rows)
        rej = sum(x["rejected"] for x in rows)
        mean_h = {}
        for rtol in RTOLS:
            rr = [tables[rtol, s][pname] for s in seeds if tables[rtol, s][pname]]
            mean_h[rtol] = sum(x["sim_time"] for x in rr) / max(1, sum(x["accepted"] for x in rr))
        slope = math.log(mean_h[RTOLS[0]] / mean_h[RTOLS[-1]]) / math.log(RTOLS[0] / RTOLS[-1])
        tops = {}
        for x in rows:
            for n_, f_ in x["top"]:
                tops[n_] = tops.get(n_, 0.0) + f_ * x["accepted"] / acc
        top = sorted(tops.items(), key=lambda kv: -kv[1])[:3]
        report["phases"][pname] = dict(share_of_time=sim / (duration * len(seeds)), accepted=acc, rejected=rej,
                                       share_of_steps=acc / sum(runs[base, s]["accepted"] for s in seeds),
                                       mean_h_s={f"{k:.0e}": v for k, v in mean_h.items()}, slope=slope,
                                       dominant=top)
        total = sum(runs[base, s]["accepted"] for s in seeds)
        print(f"  {pname:8s}: {sim / (duration * len(seeds)) * 100:5.1f} % of the time, {acc:6d} steps "
              f"({acc / total * 100:4.1f} %),"
              f" {rej:5d} rejected; mean h "
              + " / ".join(f"{mean_h[k] * 1e6:.2f}" for k in RTOLS) + f" us at rtol {' / '.join(f'{k:.0e}' for k in RTOLS)};"
              f" slope {slope:.3f}; error set by " + ", ".join(f"{n_} {f_ * 100:.0f} %" for n_, f_ in top))
    for rtol in RTOLS:
        tot = sum(runs[rtol, s]["accepted"] for s in seeds)
        print(f"  all phases, rtol {rtol:.0e}: {tot} accepted steps ({tot / len(seeds):.0f} per seed)")
    n_rej, after = 0, 0
    for s in seeds:
        a, b = rejection_places(runs[base, s])
        n_rej += a
        after += b
    print(f"rejected steps at rtol {base:.0e}: {n_rej}, of which {after} ({after / max(1, n_rej) * 100:.0f} %) within "
          f"3 attempts of an event restart")

    # stiffness along the drop
    samples = []
    for s in seeds:
        samples += [(s,) + row for row in jacobian_samples(runs[base, s], params, method)]
    print(f"\nJacobian along the drop (rtol {base:.0e}, {len(samples)} samples): per phase, median of "
          f"max|lambda|, |h lambda|, stability usage u = |h lambda| / boundary along arg lambda ({method}, max over "
          f"the modes), damping ratio of the largest mode")
    for p, pname in enumerate(PHASES):
        sel = [x for x in samples if x[6] == p]
        if not sel:
            continue
        lam = np.array([x[3] for x in sel])
        hl = np.array([x[2] * x[3] for x in sel])
        amp = np.array([x[5] for x in sel])
        big = np.array([x[4] for x in sel])
        zeta = -big.real / np.abs(big)
        report["jacobian"][pname] = dict(n=len(sel), max_abs_lambda_median=float(np.median(lam)),
                                         h_lambda_median=float(np.median(hl)),
                                         h_lambda_p90=float(np.percentile(hl, 90)),
                                         stability_usage_median=float(np.median(amp)),
                                         frac_usage_above_0p8=float(np.mean(amp > 0.8)),
                                         damping_ratio_median=float(np.median(zeta)),
                                         freq_khz_median=float(np.median(np.abs(big.imag)) / 2e3 / math.pi))
        print(f"  {pname:8s}: n {len(sel):4d}, max|lambda| {np.median(lam):.3g} 1/s "
              f"({np.median(np.abs(big.imag)) / 2e3 / math.pi:.1f} kHz, zeta {np.median(zeta):.2f}), "
              f"|h lambda| {np.median(hl):.2f} (90 %: {np.percentile(hl, 90):.2f}), usage u {np.median(amp):.2f}, "
              f"{np.mean(amp > 0.8) * 100:.0f} % of the steps with u > 0.8")
    if args.json:
        Path(args.json).write_text(json.dumps(report, indent=1, default=str))
    if args.figure:
        figure(runs[base, seeds[0]], [x for x in samples if x[0] == seeds[0]], runs, tables, seeds, method,
               r, args.figure)
        print(f"figure: {args.figure}")


def figure(run, samples, runs, tables, seeds, method, r, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    tr = run["trace"]
    phase = classify(run)
    t = (tr[:, S.TRACE_T] - run["t_cut"]) * 1e3
    acc = tr[:, S.TRACE_ACCEPTED] > 0.5
    fig, ax = plt.subplots(3, 1, figsize=(10, 10))
    colors = {0: "tab:blue", 1: "tab:red", 2: "tab:green", 3: "tab:purple"}
    for p, pname in enumerate(PHASES):
        m = acc & (phase == p)
        ax[0].plot(t[m], tr[m, S.TRACE_H] * 1e6, ".", ms=1, color=colors[p], label=pname)
    ax[0].plot(t[~acc], tr[~acc, S.TRACE_H] * 1e6, "x", ms=3, color="k", label="rejected")
    ax[0].set_yscale("log")
    ax[0].set_ylabel("step h (us)")
    ax[0].set_xlabel("time after the cut (ms)")
    ax[0].legend(markerscale=6, ncol=5, fontsize=8)
    ax[0].set_title(f"{method}, DDCB seed {seeds[0]}, rtol {run['plant'].rtol:.0e}: accepted steps by phase")
    st = np.array([x[1] for x in samples]) * 1e3
    hl = np.array([x[2] * x[3] for x in samples])
    amp = np.array([x[5] for x in samples])
    sc = ax[1].scatter(st, amp, c=hl, s=4, cmap="viridis")
    fig.colorbar(sc, ax=ax[1], label="|h lambda|max")
    ax[1].axhline(1.0, color="r", lw=0.8, label=f"{method} stability boundary")
    ax[1].set_ylabel("stability usage u")
    ax[1].set_title("u = |h lambda| / boundary of the stability region along arg lambda (max over modes)")
    ax[1].set_xlabel("time after the cut (ms)")
    ax[1].legend(fontsize=8)
    for p, pname in enumerate(PHASES):
        ys = []
        for rtol in RTOLS:
            rr = [tables[rtol, s][pname] for s in seeds if tables[rtol, s][pname]]
            ys.append(sum(x["sim_time"] for x in rr) / max(1, sum(x["accepted"] for x in rr)) * 1e6)
        ax[2].loglog(RTOLS, ys, "o-", color=colors[p], label=pname)
    x0 = np.array(RTOLS)
    ax[2].loglog(x0, 5.0 * (x0 / 1e-6) ** 0.2, "k--", lw=0.8, label="accuracy-bound, rtol^(1/5)")
    ax[2].set_xlabel("rtol")
    ax[2].set_ylabel("mean accepted step (us)")
    ax[2].legend(fontsize=8)
    ax[2].set_title(f"mean step per phase, seeds {list(seeds)} pooled")
    fig.tight_layout()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)


if __name__ == "__main__":
    main()

"""Work-precision diagram of the integration methods on the real drop (issue 11, item 2).

Every run starts from the same state: the plant levitated at 200 Hz and cut at the lowest orbit
point (DDCB, seeds 1-3; levitation with the default method), then integrates the drop with one
method at one rtol. Two error measures, each against a tight reference (DOP853 at rtol 1e-10
from the same cut state):

* **metrics**: the drop's figures after 0.5 s (amb-drop's JSON keys) as the convergence criterion
  uses them (tests/physics/test_convergence.py): the median over the seeds; the error is the
  largest relative deviation over the smooth figures (spin-up times, speed ratio, heat energies,
  end speed). The chaotic figures (peak force, peak radius, orbit range) are printed too;
* **state at 10 ms**: RMS over the state of (y - y_ref) / scale at 10 ms after the cut (scales of
  the error test: clearance, 10 mm/s, 1 rad, 200 Hz...), median over the seeds. It covers the fall
  and the first impacts and is not yet blurred by the drop's chaos; scipy's Radau / BDF / LSODA
  (and RK45) run this window on the same compiled right-hand side (called from Python, so their
  wall time is not comparable; their evaluation counts include the difference Jacobians).

Cost: right-hand-side evaluations (load-independent) and wall seconds (one core; this machine is
shared, so wall figures move with the load: see the printed load average). Prints a table and the
cost of each method at the accuracy of today's default (DOPRI5, rtol 1e-6), relative to DOPRI5,
and writes the figure (default docs/work_precision.png) and the numbers (docs/work_precision.json).

Usage: python bench/work_precision.py [--quick] [--figure PATH] [--json PATH] [--no-scipy]
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path

import numpy as np

from amb_plant import Plant, Recorder, load_parameters
from amb_plant.integrate import stepper as S
from amb_plant.metrics import drop_summary
from amb_plant.model.plant import state_scales
from amb_plant.truth import truth_rows

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_physics import _pin_one_core, scipy_drive, state_at_cut  # noqa: E402  (sibling benchmark script)

ROOT = Path(__file__).resolve().parents[1]
SEEDS = (1, 2, 3)
DROP_S = 0.5
WINDOW_S = 0.01
REFERENCE = ("DOP853", 1e-10)
SMOOTH = ("t_inner_race_spinup_s", "t_intermediate_race_spinup_s", "intermediate_to_inner_speed_ratio",
          "rub_heat_left_J_0p2s", "bearing_heat_left_J_0p2s", "rotor_speed_end_hz")
CHAOTIC = ("peak_contact_force_left_N", "peak_journal_radius_left_m", "orbit_angular_range_left_deg")
RTOLS = {
    "DOPRI5": (1e-5, 1e-6, 1e-7, 1e-8),
    "BS3": (1e-5, 1e-6, 1e-7),
    "DOP853": (1e-5, 1e-6, 1e-7, 1e-8, 1e-9),
    "VERNER65": (1e-5, 1e-6, 1e-7, 1e-8),
    "ROS34PW2": (1e-4, 1e-5, 1e-6),
    "HYBRID": (1e-5, 1e-6, 1e-7),
}
SCIPY = {"RK45": (1e-5, 1e-6, 1e-7), "LSODA": (1e-5, 1e-6, 1e-7), "BDF": (1e-5, 1e-6), "Radau": (1e-5, 1e-6)}
BASELINE = ("DOPRI5", 1e-6)


def from_cut(cut, method, rtol, params=None):
    """A new plant with ``method``/``rtol`` in the cut plant's state (same modes, inputs, time);
    ``params``: other parameters for the new plant (default the cut plant's)."""
    twin = Plant(params or cut.params, cut.catcher, seed=cut.seed, rtol=rtol, method=method)
    twin.set_state(cut.y)
    twin.t, twin.h = cut.t, cut.h
    twin.mode[:] = cut.mode
    twin.set_input(cut.u[:4], cut.u[4:8])
    return twin


def drop_metrics(params, cut, method, rtol, duration=DROP_S, trace_rows=0):
    """Drop from ``cut`` with ``params``: amb-drop's physics figures and the cost. With
    ``trace_rows`` the stepper's trace of the first that many attempted steps is returned too."""
    plant = from_cut(cut, method, rtol, params)
    plant.trace = np.zeros((trace_rows, S.TRACE_WIDTH))
    rec = Recorder(1.0 / params.simulation.output_rate, plant.t)
    t_cut = plant.t
    stats0 = plant.stats.copy()
    w = time.perf_counter()
    while plant.t < t_cut + duration - 1e-12:
        plant.advance(min(plant.t + 0.01, t_cut + duration), rec)
    wall = time.perf_counter() - w
    t, y, aux = rec.arrays()
    modes = np.concatenate(rec.mode_chunks)
    truth = truth_rows(params, t, y, aux, modes)
    summary = drop_summary(t - t_cut, truth, params, "ddcb")
    d = plant.stats - stats0
    return dict(summary=summary, wall=wall, rhs=int(d[0]), accepted=int(d[1]), rejected=int(d[2]),
                trace=plant.trace[:plant.stats[S.STAT_TRACE]], events=plant.events, t_cut=t_cut)


def window_state(cut, method, rtol, duration=WINDOW_S):
    plant = from_cut(cut, method, rtol)
    stats0 = plant.stats.copy()
    w = time.perf_counter()
    plant.advance(plant.t + duration)
    wall = time.perf_counter() - w
    return plant.y.copy(), wall, int((plant.stats - stats0)[0])


def scipy_window(cut, method, rtol, duration=WINDOW_S):
    plant = from_cut(cut, "DOPRI5", rtol)
    w = time.perf_counter()
    _, evals, _ = scipy_drive(plant, duration, method)
    return plant.y.copy(), time.perf_counter() - w, evals


def metric_error(summaries, ref_summaries, keys):
    """Largest relative deviation over ``keys`` of the median over the seeds."""
    worst = 0.0
    for key in keys:
        vals = [s[key] for s in summaries if s[key] is not None]
        refs = [s[key] for s in ref_summaries if s[key] is not None]
        if not vals or not refs:
            continue
        worst = max(worst, abs(float(np.median(vals)) - float(np.median(refs))) / abs(float(np.median(refs))))
    return worst


def cost_at_accuracy(points, target):
    """Cost (log-log interpolation along rtol) at which a method's error falls to ``target``;
    None if its points never reach it. ``points``: [(error, cost)] in order of tightening rtol."""
    for (e0, c0), (e1, c1) in zip(points, points[1:]):
        if e0 >= target >= e1 and e0 > 0 and e1 > 0 and e0 != e1:
            f = (math.log(target) - math.log(e0)) / (math.log(e1) - math.log(e0))
            return math.exp(math.log(c0) + f * (math.log(c1) - math.log(c0)))
    if points and points[0][0] <= target:
        return points[0][1]
    return None


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="seed 1 only, 0.1 s drops, fewer tolerances")
    ap.add_argument("--no-scipy", action="store_true", help="skip solve_ivp's Radau/BDF/LSODA/RK45")
    ap.add_argument("--figure", default=str(ROOT / "docs" / "work_precision.png"))
    ap.add_argument("--json", default=str(ROOT / "docs" / "work_precision.json"))
    args = ap.parse_args(argv)
    _pin_one_core()
    seeds = SEEDS[:1] if args.quick else SEEDS
    drop_s = 0.1 if args.quick else DROP_S
    rtols = {m: (r[:2] if args.quick else r) for m, r in RTOLS.items()}
    params = load_parameters()
    print(f"== work_precision: DDCB seeds {list(seeds)}, {drop_s} s drops and the first {WINDOW_S * 1e3:.0f} ms; "
          f"reference {REFERENCE[0]} rtol {REFERENCE[1]:.0e}; load average {os.getloadavg()[0]:.1f} ==", flush=True)
    cuts = {s: state_at_cut(seed=s)[1] for s in seeds}
    for method in rtols:             # compile (or load from the cache) before anything is timed
        window_state(cuts[seeds[0]], method, 1e-4, duration=1e-4)
    scales = state_scales(params)

    ref_drop = {s: drop_metrics(params, cuts[s], *REFERENCE, duration=drop_s) for s in seeds}
    ref_state = {s: window_state(cuts[s], *REFERENCE)[0] for s in seeds}
    print("reference: " + ", ".join(f"seed {s} {ref_drop[s]['rhs']} rhs evals {ref_drop[s]['wall']:.1f} s"
                                    for s in seeds), flush=True)

    results = {}
    # interleaved: each seed runs every method and tolerance in turn (load drifts hit all alike)
    for s in seeds:
        for method, rts in rtols.items():
            for rtol in rts:
                d = drop_metrics(params, cuts[s], method, rtol, duration=drop_s)
                y, w_win, e_win = window_state(cuts[s], method, rtol)
                err_win = float(np.sqrt(np.mean(((y - ref_state[s]) / scales) ** 2)))
                results.setdefault((method, rtol), []).append(dict(d, window_error=err_win, window_rhs=e_win,
                                                                    window_wall=w_win))
            print(f"seed {s}: {method} done", flush=True)
    scipy_results = {}
    if not args.no_scipy:
        for s in seeds[:1] if args.quick else seeds:
            for method, rts in SCIPY.items():
                for rtol in rts[:1] if args.quick else rts:
                    try:
                        y, wall, evals = scipy_window(cuts[s], method, rtol)
                    except (RuntimeError, ValueError) as exc:
                        print(f"seed {s}: solve_ivp {method} rtol {rtol:.0e} failed: {exc}")
                        continue
                    err = float(np.sqrt(np.mean(((y - ref_state[s]) / scales) ** 2)))
                    scipy_results.setdefault((method, rtol), []).append(dict(window_error=err, window_rhs=evals,
                                                                              window_wall=wall))
                print(f"seed {s}: solve_ivp {method} done", flush=True)

    ref_summaries = [ref_drop[s]["summary"] for s in seeds]
    table = []
    for (method, rtol), runs in results.items():
        summaries = [r["summary"] for r in runs]
        table.append(dict(method=method, rtol=rtol,
                          smooth_error=metric_error(summaries, ref_summaries, SMOOTH),
                          chaotic_error=metric_error(summaries, ref_summaries, CHAOTIC),
                          rhs=float(np.median([r["rhs"] for r in runs])),
                          wall=float(np.median([r["wall"] for r in runs])),
                          accepted=float(np.median([r["accepted"] for r in runs])),
                          rejected=float(np.median([r["rejected"] for r in runs])),
                          window_error=float(np.median([r["window_error"] for r in runs])),
                          window_rhs=float(np.median([r["window_rhs"] for r in runs])),
                          window_wall=float(np.median([r["window_wall"] for r in runs])),
                          sim_per_wall=drop_s / float(np.median([r["wall"] for r in runs]))))
    scipy_table = [dict(method=m, rtol=r, window_error=float(np.median([x["window_error"] for x in runs])),
                        window_rhs=float(np.median([x["window_rhs"] for x in runs])),
                        window_wall=float(np.median([x["window_wall"] for x in runs])))
                   for (m, r), runs in scipy_results.items()]

    print(f"\n{'method':9s} {'rtol':>7s} {'smooth err':>10s} {'chaotic':>8s} {'rhs evals':>10s} {'steps':>7s} "
          f"{'rej':>6s} {'wall s':>7s} {'sim/wall':>8s} | {'10 ms err':>9s} {'rhs':>7s}")
    for row in table:
        print(f"{row['method']:9s} {row['rtol']:7.0e} {row['smooth_error']:10.2e} {row['chaotic_error']:8.3f} "
              f"{row['rhs']:10.0f} {row['accepted']:7.0f} {row['rejected']:6.0f} {row['wall']:7.2f} "
              f"{row['sim_per_wall']:8.2f} | {row['window_error']:9.2e} {row['window_rhs']:7.0f}")
    for row in scipy_table:
        print(f"{'sp.' + row['method']:9s} {row['rtol']:7.0e} {'':10s} {'':8s} {'':10s} {'':7s} {'':6s} {'':7s} "
              f"{'':8s} | {row['window_error']:9.2e} {row['window_rhs']:7.0f}")

    base = next(r for r in table if (r["method"], r["rtol"]) == BASELINE)
    print(f"\ncost at the accuracy of {BASELINE[0]} rtol {BASELINE[1]:.0e} (smooth-metric error "
          f"{base['smooth_error']:.2e}, 10 ms state error {base['window_error']:.2e}), relative to {BASELINE[0]}:")
    summary = {}
    for method in rtols:
        rows = [r for r in table if r["method"] == method]
        out = {}
        for err_key, cost_key, base_cost in (("smooth_error", "rhs", base["rhs"]), ("smooth_error", "wall", base["wall"]),
                                             ("window_error", "window_rhs", base["window_rhs"]),
                                             ("window_error", "window_wall", base["window_wall"])):
            c = cost_at_accuracy([(r[err_key], r[cost_key]) for r in rows], base[err_key])
            out[f"{err_key}:{cost_key}"] = None if c is None else c / base_cost
        summary[method] = out
        fmt = {k: ("not reached" if v is None else f"{v:.2f}x") for k, v in out.items()}
        print(f"  {method:9s} metrics: rhs evals {fmt['smooth_error:rhs']}, wall {fmt['smooth_error:wall']};   "
              f"10 ms state: rhs evals {fmt['window_error:window_rhs']}, wall {fmt['window_error:window_wall']}")
    Path(args.json).parent.mkdir(parents=True, exist_ok=True)
    Path(args.json).write_text(json.dumps(dict(seeds=list(seeds), drop_s=drop_s, window_s=WINDOW_S,
                                               reference=list(REFERENCE), load_average=os.getloadavg()[0],
                                               table=table, scipy=scipy_table, relative_cost=summary), indent=1))
    figure(table, scipy_table, base, seeds, drop_s, args.figure)
    print(f"figure: {args.figure}\nnumbers: {args.json}")


def figure(table, scipy_table, base, seeds, drop_s, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(1, 3, figsize=(16, 5.2))
    markers = dict(DOPRI5="o", BS3="s", DOP853="^", VERNER65="v", ROS34PW2="D", HYBRID="P")
    for method in markers:
        rows = [r for r in table if r["method"] == method]
        if not rows:
            continue
        for a, (cost, err) in zip(ax, (("rhs", "smooth_error"), ("wall", "smooth_error"),
                                       ("window_rhs", "window_error"))):
            a.loglog([r[cost] for r in rows], [max(r[err], 1e-9) for r in rows], marker=markers[method], label=method)
            for r in rows:
                a.annotate(f"{r['rtol']:.0e}", (r[cost], max(r[err], 1e-9)), fontsize=6, alpha=0.6)
    for m in sorted({r["method"] for r in scipy_table}):
        rows = [r for r in scipy_table if r["method"] == m]
        ax[2].loglog([r["window_rhs"] for r in rows], [r["window_error"] for r in rows], ls="--", marker="x",
                     label=f"solve_ivp {m}")
    ax[0].axhline(base["smooth_error"], color="grey", lw=0.7)
    ax[1].axhline(base["smooth_error"], color="grey", lw=0.7)
    ax[2].axhline(base["window_error"], color="grey", lw=0.7)
    ax[0].set(xlabel="rhs evaluations (median over seeds)", ylabel="max relative error of the smooth metrics",
              title=f"drop metrics after {drop_s} s (median of seeds {list(seeds)})")
    ax[1].set(xlabel="wall s (one core, shared machine)", ylabel="max relative error of the smooth metrics",
              title="same vs wall time")
    ax[2].set(xlabel="rhs evaluations", ylabel="RMS scaled state error",
              title=f"state at {WINDOW_S * 1e3:.0f} ms after the cut (median of seeds)")
    for a in ax:
        a.grid(True, which="both", alpha=0.3)
        a.legend(fontsize=7)
    fig.suptitle("work-precision, DDCB drop; grey line: accuracy of DOPRI5 at rtol 1e-6 (today's default)")
    fig.tight_layout()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)


if __name__ == "__main__":
    main()

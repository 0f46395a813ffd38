"""Does a lighter (quasi-massless) inner race make the plant faster? (issue 11). Prints what it measured.

The README said a massless inner race "removes the 55 kHz mode". This study measures what a
lighter one does instead. The inner-race mass m_i (paper.yaml ``catcher_bearing.inner_race_mass_g``,
3.6 g) is scaled by 1, 0.3, 0.1, 0.03, 0.01 through the parameter loader's overrides (as
``amb-drop --set`` does); its polar moment J_bi stays at the paper's value (the spin-up of the race
is unchanged), its heat capacity follows the mass (paper.yaml ties it to m_i; the temperatures are
outputs, no force depends on them). Every drop starts from the same state: the plant levitated at
200 Hz with the paper's parameters and cut at the lowest orbit point (DDCB, seeds 1-3; the helpers
of bench_physics.py / work_precision.py); only the drop runs with the scaled mass.

1. **Stiffness.** At four contact states of the scale-1 drop (seed 1, normal force at its 25/50/75/
   100 % quantiles) the Jacobian df/dy (central differences, step_analysis.py's helper) at each
   scale: its fastest eigenvalues, the eigenvalues of the race block alone (inner + intermediate
   race, rotor and housing held: the 2-DOF chain that ROS34PW2 treats implicitly), and the closed
   form below. Closed form: along a radial direction the inner race sits between the journal's
   Hertz contact (eq. 11, linearised: k_c = dF_n/d delta ~ (10/9) F_n / delta, c_c = c_f F_n) and
   its balls (radial stiffness k_b of the loaded balls, damping 2 c_bi = 500 N s/m) to the
   intermediate race. With the journal and the intermediate race held (rotor ~1000x heavier,
   intermediate race 8x)::

       m_i x'' + c x' + k x = 0,   c = c_c + 2 c_bi,  k = k_c + k_b
       lambda = (-c +- sqrt(c^2 - 4 m_i k)) / (2 m_i)

   For m_i above m* = c^2 / (4 k) a complex pair, |lambda| = sqrt(k / m_i) (1/s), damping ratio
   zeta = c / (2 sqrt(k m_i)): it grows like m_i^-1/2 as the race gets lighter. At m* the pair
   meets on the real axis at -2 k / c; below m* it splits into

       lambda_fast = -c / m_i (1 - m_i k / c^2 - ...)  -> -infinity like 1 / m_i,
       lambda_slow = -k / c   (1 + m_i k / c^2 + ...)  -> -k / c, the massless node's relaxation.

   An explicit method must keep h |lambda_fast| inside its stability region (DOPRI5: 3.3 on the
   negative real axis), so its step shrinks like m_i; an L-stable method with the race block
   implicit (ROS34PW2) damps both real modes whatever h. k and c are read from the scale-1
   Jacobian, K = -m_i d(a_i)/d(x_i), C = -m_i d(a_i)/d(v_i) (2 x 2, a_i the race's acceleration),
   projected on the principal directions of K (normal: stiffest, tangential: the other one).
2. **Cost.** For each (scale, method in DOPRI5 / ROS34PW2, the project's rtol): rhs evaluations,
   accepted/rejected steps, wall time, simulated s per wall s (one core; shared machine: the load
   average is printed), over the drop. What holds the step: the state component that dominated the
   error estimate (the stepper's trace, the first TRACE_ROWS attempted steps of each drop).
3. **Physics.** amb-drop's figures (metrics.drop_summary, as tests/physics/test_convergence.py and
   the ensemble report use them) vs the scale-1 DOPRI5 drop, per seed and in the median, beside the
   chaos floor: the seed-to-seed scatter at scale 1 and the allowance of test_convergence.py
   (2 % smooth / 10 % chaotic, or two standard errors of the difference of two medians).
4. **ROS34PW2's W.** Its block Jacobian (8 evaluations) is rebuilt after JACOBIAN_AGE_LIMIT (10)
   accepted steps, after a rejection and at every advance call. The lightest scale is rerun with
   the W rebuilt every step and with it kept until a rejection or a new call, to show what the
   rebuilds cost (the constant is set on amb_plant.model.plant for these runs only). Printed too:
   ROS34PW2's stability functions on the negative real axis, R(z) of the solution (L-stable,
   R(-inf) = 0) and R_hat(z) of the embedded solution (R_hat(-inf) = -0.48): the error estimate
   (R - R_hat) of a stiff component does not vanish with h lambda -> -inf.

Usage: python bench/race_mass_study.py [--quick] [--duration S] [--figure PATH] [--json PATH]
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
from pathlib import Path

import numpy as np

import amb_plant.model.plant as plant_module
from amb_plant import load_parameters
from amb_plant.integrate import stepper as S
from amb_plant.integrate.jacobian import fd_jacobian
from amb_plant.integrate.rosenbrock import race_block_indices
from amb_plant.integrate.tableaus import METHOD_ROS34PW2, rosenbrock_w
from amb_plant.model import layout as L
from amb_plant.model.plant import state_scales

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_physics import _pin_one_core, state_at_cut  # noqa: E402  (sibling benchmark scripts)
from step_analysis import stability_function, stability_radius, state_names  # noqa: E402
from work_precision import drop_metrics, from_cut  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SEEDS = (1, 2, 3)
SCALES = (1.0, 0.3, 0.1, 0.03, 0.01)
METHODS = ("DOPRI5", "ROS34PW2")
MASS_KEY = "catcher_bearing.inner_race_mass_g"
DROP_S = 0.5
TRACE_ROWS = 200_000
FIGURES = ("peak_contact_force_left_N", "peak_journal_radius_left_m", "t_inner_race_spinup_s",
           "rub_heat_left_J_0p2s", "orbit_angular_range_left_deg")
CHAOTIC = ("peak_contact_force_left_N", "peak_journal_radius_left_m", "orbit_angular_range_left_deg")
SHORT = {"peak_contact_force_left_N": "F_peak", "peak_journal_radius_left_m": "r_peak",
         "t_inner_race_spinup_s": "t_bi", "rub_heat_left_J_0p2s": "E_rub0.2", "orbit_angular_range_left_deg": "orbit"}
AGE_LIMITS = (1, 10 ** 9)      # W rebuilt every step / only after a rejection or at a new call
CONTACT_QUANTILES = (0.25, 0.5, 0.75, 1.0)


def scaled_parameters(scale):
    base_g = load_parameters().raw["catcher_bearing"]["inner_race_mass_g"]
    return load_parameters(overrides={MASS_KEY: base_g * scale})


# ---- 1. stiffness -------------------------------------------------------------------------------
def contact_states(run, cut, params):
    """(t, y, mode) of accepted traced steps of a drop with the left catcher bearing in contact, at
    the quantiles CONTACT_QUANTILES of the normal force."""
    tr = run["trace"]
    rows = tr[(tr[:, S.TRACE_ACCEPTED] > 0.5) & (tr[:, S.TRACE_MODE] != L.MODE_FREE)]
    twin = from_cut(cut, "DOPRI5", params.simulation.rtol, params)
    modes = rows[:, S.TRACE_MODE:S.TRACE_MODE + L.N_CB].astype(np.int64)
    ys = np.ascontiguousarray(rows[:, S.TRACE_Y:S.TRACE_Y + L.N_STATE])
    aux = np.empty((len(rows), L.N_AUX))
    S.evaluate_batch(np.ascontiguousarray(rows[:, S.TRACE_T]), ys, twin.p, twin.u, modes, aux)
    force = aux[:, L.AUX_NORMAL_FORCE]
    order = np.flatnonzero(force > 1.0)[np.argsort(force[force > 1.0])]
    pick = [order[min(len(order) - 1, int(q * len(order)))] for q in CONTACT_QUANTILES]
    return [(rows[i, S.TRACE_T], ys[i].copy(), modes[i].copy(), float(force[i])) for i in pick]


def jacobian(params, cut, state):
    t, y, mode, _ = state
    twin = from_cut(cut, "DOPRI5", params.simulation.rtol, params)
    jac = np.empty((L.N_STATE, L.N_STATE))
    fd_jacobian(t, y, twin.p, twin.u, mode, 1e-7 * state_scales(params), jac)
    return jac


def chain_coefficients(jac, mass):
    """(k, c) along the normal and the tangential principal direction of the left inner race's
    stiffness K = -m d(a)/d(x), c = d^T C d with C = -m d(a)/d(v) (see the docstring)."""
    ix = [L.cb_index(0, L.CB_INNER_X), L.cb_index(0, L.CB_INNER_Y)]
    iv = [L.cb_index(0, L.CB_INNER_VX), L.cb_index(0, L.CB_INNER_VY)]
    k_mat = -mass * jac[np.ix_(iv, ix)]
    c_mat = -mass * jac[np.ix_(iv, iv)]
    w, v = np.linalg.eigh(0.5 * (k_mat + k_mat.T))
    return [(float(w[j]), float(v[:, j] @ c_mat @ v[:, j])) for j in (1, 0)]     # normal, tangential


def closed_form(k, c, mass):
    disc = complex(c * c - 4.0 * mass * k)
    root = disc ** 0.5
    return [(-c + root) / (2 * mass), (-c - root) / (2 * mass)]


def rosenbrock_stability(z):
    """(R(z), R_hat(z)) of ROS34PW2's solution and embedded solution for y' = lambda y, z = h lambda:
    R = 1 + z b^T (I - z beta)^-1 1, beta = alpha + gamma_ij + gamma I (the stages of rosenbrock.py)."""
    m = rosenbrock_w(METHOD_ROS34PW2)
    beta = m.alpha + m.gammas + m.gamma * np.eye(len(m.b))
    k = z * np.linalg.solve(np.eye(len(m.b)) - z * beta, np.ones(len(m.b)))
    return float(1.0 + m.b @ k), float(1.0 + m.b_hat @ k)


def mode_label(jac, lam, names, scales):
    """Name of the state dominating the eigenvector of ``lam`` (components in the error test's scales)."""
    w, v = np.linalg.eig(jac)
    j = int(np.argmin(np.abs(w - lam)))
    return names[int(np.argmax(np.abs(v[:, j]) / scales))]


def fmt(z):
    return f"{z.real:10.3e}{z.imag:+.2e}i"


def described(z, name):
    """|lambda| (1/s), the state of its mode and, for a complex one, its frequency."""
    freq = "" if abs(z.imag) < 1e-6 * abs(z) else f" {abs(z.imag) / 2e3 / math.pi:.0f} kHz"
    return f"{abs(z):.2e} ({name}{freq})"


def stiffness_study(params_by_scale, cut, states, names):
    mass1 = params_by_scale[1.0].cb.inner_race_mass
    block = race_block_indices()[0]
    r_real = stability_radius(stability_function("DOPRI5"), math.pi)
    out = []
    for si, state in enumerate(states):
        jac1 = jacobian(params_by_scale[1.0], cut, state)
        coeff = chain_coefficients(jac1, mass1)
        m_star = [c * c / max(4 * k, 1e-30) for k, c in coeff]          # critical masses (kg)
        print(f"\ncontact state {si + 1}: t = {(state[0] - cut.t) * 1e3:.2f} ms after the cut, F_n = {state[3]:.0f} N, "
              f"mode {state[2].tolist()}; inner race along the normal k = {coeff[0][0]:.3g} N/m, c = {coeff[0][1]:.0f} "
              f"N s/m (m* = c^2/4k = {m_star[0] * 1e3:.3f} g), tangential k = "
              f"{coeff[1][0]:.3g} N/m, c = {coeff[1][1]:.0f} N s/m (m* = {m_star[1] * 1e3:.3f} g)")
        print(f"  {'scale':>5s} {'m_i g':>7s} | normal pair: closed form | full Jacobian nearest | race block nearest | "
              f"tangential fast root: closed form / Jacobian | fastest 3 of the full Jacobian (state of the mode) | "
              f"DOPRI5 h bound 3.3/|lambda|max")
        rows = []
        for scale, params in params_by_scale.items():
            mass = params.cb.inner_race_mass
            jac = jacobian(params, cut, state)
            lam = np.linalg.eigvals(jac)
            lam_block = np.linalg.eigvals(jac[np.ix_(block, block)])
            pred = closed_form(*coeff[0], mass) + closed_form(*coeff[1], mass)
            near = [complex(lam[np.argmin(np.abs(lam - z))]) for z in pred]
            near_block = [complex(lam_block[np.argmin(np.abs(lam_block - z))]) for z in pred]
            fastest = sorted(lam, key=lambda z: -abs(z))
            top = []
            for z in fastest:
                if top and abs(z - np.conj(top[-1][0])) < 1e-9 * abs(z):
                    continue                     # the conjugate of the previous one
                top.append((complex(z), mode_label(jac, z, names, state_scales(params))))
                if len(top) == 3:
                    break
            h_bound = r_real / abs(fastest[0])
            rows.append(dict(scale=scale, mass_g=mass * 1e3, closed_form=[[z.real, z.imag] for z in pred],
                             jacobian_nearest=[[z.real, z.imag] for z in near],
                             race_block_nearest=[[z.real, z.imag] for z in near_block],
                             fastest=[[z.real, z.imag, n] for z, n in top], dopri5_h_bound_s=h_bound))

            print(f"  {scale:5.2f} {mass * 1e3:7.3f} | {fmt(pred[0])} {fmt(pred[1])} | {fmt(near[0])} {fmt(near[1])} | "
                  f"{fmt(near_block[0])} {fmt(near_block[1])} | {fmt(pred[3])} / {fmt(near[3])} | "
                  + ", ".join(described(z, n) for z, n in top)
                  + f" | {h_bound * 1e6:.3f} us")
        out.append(dict(t_after_cut_s=state[0] - cut.t, normal_force_N=state[3], mode=state[2].tolist(),
                        normal_k_N_per_m=coeff[0][0], normal_c_N_s_per_m=coeff[0][1],
                        tangential_k_N_per_m=coeff[1][0], tangential_c_N_s_per_m=coeff[1][1], scales=rows))
    return out


# ---- 2./3. drops ------------------------------------------------------------------------------
def step_holders(run, names):
    """Shares of the accepted traced steps whose error estimate a state component dominated (top 3),
    the traced span of the drop and the median accepted step in contact / in flight."""
    tr = run["trace"]
    acc = tr[tr[:, S.TRACE_ACCEPTED] > 0.5]
    if not len(acc):
        return dict(top=[], traced_s=0.0, median_h_contact_s=None, median_h_flight_s=None)
    counts = np.bincount(acc[:, S.TRACE_DOMINANT].astype(int), minlength=L.N_STATE)
    top = [(names[i], float(counts[i] / len(acc))) for i in np.argsort(counts)[::-1][:3] if counts[i]]
    contact = np.any(acc[:, S.TRACE_MODE:S.TRACE_MODE + L.N_CB] != L.MODE_FREE, axis=1)
    h = acc[:, S.TRACE_H]
    return dict(top=top, traced_s=float(tr[-1, S.TRACE_T] - run["t_cut"]),
                median_h_contact_s=float(np.median(h[contact])) if contact.any() else None,
                median_h_flight_s=float(np.median(h[~contact])) if (~contact).any() else None)


def median_standard_error(values):
    """Standard error of a median of n samples, 1.253 sigma / sqrt(n) (as test_convergence.py)."""
    v = np.asarray(values, dtype=float)
    return 1.253 * float(np.std(v, ddof=1)) / math.sqrt(len(v)) if len(v) > 1 else 0.0


def compare(runs, ref_runs, key):
    vals = [r["summary"][key] for r in runs]
    refs = [r["summary"][key] for r in ref_runs]
    if any(v is None for v in vals + refs):
        return None
    med, med_ref = float(np.median(vals)), float(np.median(refs))
    se = math.hypot(median_standard_error(vals), median_standard_error(refs))
    floor = (0.10 if key in CHAOTIC else 0.02) * abs(med_ref)
    return dict(median=med, median_change=(med - med_ref) / med_ref,
                per_seed_change=[(v - r) / r for v, r in zip(vals, refs)],
                allowance=max(floor, 2 * se) / abs(med_ref), within=abs(med - med_ref) <= max(floor, 2 * se))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="seed 1, 0.05 s drops, scales 1 and 0.01")
    ap.add_argument("--duration", type=float, default=None, help=f"drop seconds after the cut (default {DROP_S})")
    ap.add_argument("--figure", default=str(ROOT / "docs" / "race_mass_study.png"))
    ap.add_argument("--json", default=str(ROOT / "docs" / "race_mass_study.json"))
    args = ap.parse_args(argv)
    _pin_one_core()
    seeds = SEEDS[:1] if args.quick else SEEDS
    scales = (SCALES[0], SCALES[-1]) if args.quick else SCALES
    duration = args.duration or (0.05 if args.quick else DROP_S)
    params_by_scale = {s: scaled_parameters(s) for s in scales}
    rtol = params_by_scale[1.0].simulation.rtol
    names = state_names()
    print(f"== race_mass_study: DDCB seeds {list(seeds)}, {duration} s after the cut, inner-race mass scales "
          f"{list(scales)} (J_bi unchanged), methods {list(METHODS)} at rtol {rtol:.0e}; load average "
          f"{os.getloadavg()[0]:.1f} ==", flush=True)
    cuts = {s: state_at_cut(seed=s)[1] for s in seeds}
    for method in METHODS:             # compile (or load from the cache) before anything is timed
        drop_metrics(params_by_scale[1.0], cuts[seeds[0]], method, rtol, duration=1e-3)

    runs = {}
    for seed in seeds:                 # interleaved: load drifts hit every scale and method alike
        for scale in scales:
            for method in METHODS:
                r = drop_metrics(params_by_scale[scale], cuts[seed], method, rtol, duration, TRACE_ROWS)
                r["holders"] = step_holders(r, names)
                if seed == seeds[0] and scale == 1.0 and method == "DOPRI5":
                    states = contact_states(r, cuts[seed], params_by_scale[1.0])
                r["trace"] = None
                runs[scale, method, seed] = r
                print(f"seed {seed} scale {scale:5.2f} {method:8s}: {r['rhs']:9d} rhs evals, {r['accepted']:8d} "
                      f"accepted, {r['rejected']:7d} rejected, {r['wall']:6.2f} s wall, {duration / r['wall']:5.2f} "
                      f"sim s/wall s; error set by "
                      + ", ".join(f"{n} {f * 100:.0f} %" for n, f in r["holders"]["top"])
                      + f" (first {r['holders']['traced_s'] * 1e3:.0f} ms; median step in contact "
                      f"{(r['holders']['median_h_contact_s'] or math.nan) * 1e6:.3f} us)", flush=True)

    print(f"\n== 1. stiffness at contact states of the scale-1 DOPRI5 drop, seed {seeds[0]} (eigenvalues in 1/s) ==")
    stiffness = stiffness_study(params_by_scale, cuts[seeds[0]], states, names)

    print(f"\n== 2./3. median over seeds {list(seeds)}: cost, and the figures vs the scale-1 DOPRI5 drop ==")
    ref = [runs[1.0, "DOPRI5", s] for s in seeds]
    for key in FIGURES:
        vals = [r["summary"][key] for r in ref]
        if None in vals or len(vals) < 2:
            print(f"chaos floor {SHORT[key]:8s}: scale-1 DOPRI5 seeds {vals} (no scatter: undefined or one seed)")
            continue
        print(f"chaos floor {SHORT[key]:8s}: scale-1 DOPRI5 seeds " + " / ".join(f"{v:.4g}" for v in vals)
              + f", scatter (sample std / median) {np.std(vals, ddof=1) / abs(np.median(vals)) * 100:.1f} %")
    print("\nevals x, speed x: relative to scale-1 DOPRI5 (same run, drops interleaved); figures: median change vs "
          "scale-1 DOPRI5, in brackets the allowance (test_convergence.py's rule)")
    print(f"{'scale':>5s} {'method':8s} {'rhs evals':>10s} {'accepted':>9s} {'rej':>7s} {'wall s':>7s} {'sim/wall':>8s} "
          f"{'evals x':>7s} {'speed x':>7s} | "
          + " ".join(f"{SHORT[k]:>15s}" for k in FIGURES) + "  (median change, * = outside the allowance)")
    table = []
    for scale in scales:
        for method in METHODS:
            rr = [runs[scale, method, s] for s in seeds]
            walls = [r["wall"] for r in rr]
            row = dict(scale=scale, mass_g=params_by_scale[scale].cb.inner_race_mass * 1e3, method=method,
                       rhs=float(np.median([r["rhs"] for r in rr])),
                       accepted=float(np.median([r["accepted"] for r in rr])),
                       rejected=float(np.median([r["rejected"] for r in rr])),
                       wall=float(np.median(walls)), sim_per_wall=duration / float(np.median(walls)),
                       sim_per_wall_seeds=[duration / w for w in walls],
                       holders=[r["holders"] for r in rr],
                       figures={k: compare(rr, ref, k) for k in FIGURES},
                       summaries=[r["summary"] for r in rr])
            base = table[0] if table else row          # scale 1, DOPRI5 comes first
            row.update(rhs_vs_reference=row["rhs"] / base["rhs"],
                       speed_vs_reference=row["sim_per_wall"] / base["sim_per_wall"])
            table.append(row)

            def cell(c):
                if c is None:
                    return f"{'n/a':>15s}"
                return f"{c['median_change'] * 100:+6.1f}%{'*' if not c['within'] else ' '}(±{c['allowance'] * 100:4.1f})"
            print(f"{scale:5.2f} {method:8s} {row['rhs']:10.0f} {row['accepted']:9.0f} {row['rejected']:7.0f} "
                  f"{row['wall']:7.2f} {row['sim_per_wall']:8.2f} {row['rhs_vs_reference']:7.2f} "
                  f"{row['speed_vs_reference']:7.2f} | " + " ".join(cell(row["figures"][k]) for k in FIGURES))
    print("per-seed changes of the figures (seeds " + ", ".join(map(str, seeds)) + "):")
    for row in table:
        print(f"  {row['scale']:5.2f} {row['method']:8s}: " + "; ".join(
            f"{SHORT[k]} " + "/".join(f"{x * 100:+.0f}" for x in row["figures"][k]["per_seed_change"]) + " %"
            for k in FIGURES if row["figures"][k]))

    print(f"\n== 4. ROS34PW2's W (race block Jacobian, 8 rhs evals), scale {scales[-1]} ==")
    stab = {z: rosenbrock_stability(z) for z in (-1.0, -10.0, -100.0, -1e6)}
    print("  ROS34PW2 on y' = lambda y: solution R / embedded R_hat at h lambda = "
          + ", ".join(f"{z:g}: {r:+.3f} / {rh:+.3f}" for z, (r, rh) in stab.items())
          + " (a stiff component is damped by the solution but enters the error estimate R - R_hat at ~0.48 of "
            "its size)")
    default_age = plant_module.JACOBIAN_AGE_LIMIT
    ages = {default_age: [runs[scales[-1], "ROS34PW2", s] for s in seeds]}
    try:
        for age in AGE_LIMITS:
            plant_module.JACOBIAN_AGE_LIMIT = age
            ages[age] = [drop_metrics(params_by_scale[scales[-1]], cuts[s], "ROS34PW2", rtol, duration) for s in seeds]
    finally:
        plant_module.JACOBIAN_AGE_LIMIT = default_age
    age_rows = []
    for age in sorted(ages):
        rr = ages[age]
        per_step = float(np.median([r["rhs"] / r["accepted"] for r in rr]))
        wall = float(np.median([r["wall"] for r in rr]))
        age_rows.append(dict(age_limit=age, rhs=float(np.median([r["rhs"] for r in rr])), rhs_per_accepted=per_step,
                             accepted=float(np.median([r["accepted"] for r in rr])),
                             rejected=float(np.median([r["rejected"] for r in rr])), wall=wall,
                             sim_per_wall=duration / wall))
        label = {1: "1 step (rebuilt every step)", default_age: f"{default_age} steps (default)"}.get(
            age, "until a rejection / new call")
        print(f"  W kept {label:28s}: {age_rows[-1]['rhs']:9.0f} rhs evals, {per_step:.2f} per accepted step "
              f"(4 of them the stages and f(y1)), {age_rows[-1]['rejected']:6.0f} rejected, {wall:6.2f} s wall, "
              f"{duration / wall:.2f} sim s/wall s")

    Path(args.json).parent.mkdir(parents=True, exist_ok=True)
    Path(args.json).write_text(json.dumps(dict(
        seeds=list(seeds), drop_s=duration, scales=list(scales), methods=list(METHODS), rtol=rtol,
        polar_moment_unchanged=True, load_average=os.getloadavg()[0], stiffness=stiffness, table=table,
        ros34pw2_stability={str(z): list(v) for z, v in stab.items()},
        jacobian_age=age_rows), indent=1, default=float))
    figure(stiffness, table, scales, seeds, duration, args.figure)
    print(f"figure: {args.figure}\nnumbers: {args.json}")


def figure(stiffness, table, scales, seeds, duration, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(2, 2, figsize=(14, 10))
    ax = axes.ravel()
    st = stiffness[len(stiffness) // 2]
    mass1 = st["scales"][0]["mass_g"] * 1e-3 / st["scales"][0]["scale"]
    grid = np.logspace(math.log10(min(scales)) - 0.3, 0.3, 200)
    for (k, c), color, name in (((st["normal_k_N_per_m"], st["normal_c_N_s_per_m"]), "tab:blue", "normal"),
                                ((st["tangential_k_N_per_m"], st["tangential_c_N_s_per_m"]), "tab:green", "tangential")):
        roots = np.array([closed_form(k, c, g * mass1) for g in grid])
        for j, ls in ((0, "-"), (1, "--")):
            ax[0].loglog(grid, np.abs(roots[:, j]), ls, color=color, lw=1,
                         label=f"closed form, {name} ({'slow/pair' if j == 0 else 'fast'} root)")
    for row in st["scales"]:
        jn = np.abs(np.array([complex(*z) for z in row["jacobian_nearest"]]))
        ax[0].loglog([row["scale"]] * len(jn), jn, "k.", ms=6)
    ax[0].plot([], [], "k.", label="full Jacobian (nearest eigenvalue)")
    ax[0].set(xlabel="inner-race mass scale", ylabel="|lambda| (1/s)",
              title=f"inner-race modes at F_n = {st['normal_force_N']:.0f} N: the pair splits below m*")
    for method, mk in zip(METHODS, ("o", "D")):
        rows = [r for r in table if r["method"] == method]
        ax[1].loglog([r["scale"] for r in rows], [r["rhs"] for r in rows], marker=mk, label=f"{method} rhs evals")
        ax[2].loglog([r["scale"] for r in rows], [r["sim_per_wall"] for r in rows], marker=mk, label=method)
        for r in rows:
            ax[2].loglog([r["scale"]] * len(r["sim_per_wall_seeds"]), r["sim_per_wall_seeds"], mk, ms=3,
                           alpha=0.4, color=ax[2].lines[-1].get_color())
    ax[2].axhline(3.0, color="r", lw=0.8, label="target 3x")
    ax[1].set(xlabel="inner-race mass scale", ylabel=f"rhs evaluations per {duration} s drop (median)",
              title=f"cost, seeds {list(seeds)}")
    ax[2].set(xlabel="inner-race mass scale", ylabel="simulated s per wall s (one core)",
              title="speed (line: median; dots: seeds; shared machine)")
    for method, ls in zip(METHODS, ("-", "--")):
        rows = [r for r in table if r["method"] == method]
        for j, key in enumerate(FIGURES):
            pts = [(r["scale"], r["figures"][key]["median_change"] / r["figures"][key]["allowance"])
                   for r in rows if r["figures"][key]]
            if pts:
                ax[3].semilogx(*zip(*pts), ls=ls, marker="o", ms=3, color=f"C{j}", label=f"{SHORT[key]} {method}")
    for y in (-1.0, 1.0):
        ax[3].axhline(y, color="r", lw=0.8)
    ax[3].set(xlabel="inner-race mass scale", ylabel="median change / allowance",
              title="figures vs scale-1 DOPRI5 (|y| <= 1: inside the allowance)")
    for a in ax:
        a.grid(True, which="both", alpha=0.3)
        a.legend(fontsize=7)
    fig.suptitle(f"DDCB drop, {duration} s after the cut, inner-race mass scaled (J_bi kept)")
    fig.tight_layout()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)


if __name__ == "__main__":
    main()

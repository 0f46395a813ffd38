"""Linearly implicit stepper: a Rosenbrock-W method with the races' radial dynamics implicit.

The stiff modes of the model live in the catcher bearings' races (issue 11, ``bench/
step_analysis.py``): the viscous ball damping 2 c_bi between inner and intermediate race (an
overdamped mode at lambda ~ -c_bi' / m_reduced = -1.6e5 1/s, on which DOPRI5 sits at its stability
limit in flight) and, in contact, the inner race ringing at 55-65 kHz between the journal's Hertz
contact and its balls. Both are motions of the races, so the method is made implicit in the
*race block* only: per catcher bearing the 8 states (x, y, vx, vy) of the inner and the
intermediate race. The matrix W that replaces the Jacobian is df/dy restricted to that block
(two 8 x 8 blocks, forward differences of the compiled right-hand side with the left and right
columns perturbed together: 8 evaluations), zero elsewhere. A W-method (Hairer & Wanner IV.7)
keeps its classical order with any W, so the approximation costs no accuracy, only stability
where the block misses a stiff mode (none measured). W is refreshed after ``jac_age_limit``
accepted steps, after a rejection and at every call (contact modes change between calls).

Stages (autonomous form), for i = 1..s::

    (I - h gamma W) k_i = h f(y + sum_j alpha_ij k_j) + h W sum_j gamma_ij k_j
    y1 = y + sum_i b_i k_i,      err = sum_i (b_i - b_hat_i) k_i

Outside the block (I - h gamma W) is the identity, so a stage costs one evaluation and two 8 x 8
solves. The evaluation at y1 (needed for the event functions) is the next step's first stage:
ROS34PW2 costs 4 evaluations per step plus 8 per W. Dense output and events: cubic Hermite on
(y0, f0, y1, f1), the events located on it as in :mod:`.stepper`. Error norm and step-size law as
in :mod:`.stepper`.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..model import layout as L
from ..model.rhs import WORK_SIZE, derivative, event_values
from .stepper import (DENSE_HERMITE, MAX_FACTOR, MIN_FACTOR, SAFETY, STAT_ACCEPTED, STAT_EVENTS, STAT_REJECTED,
                      STAT_RHS, STATUS_EVENT, STATUS_MAX_STEPS, STATUS_NONFINITE, STATUS_OUTPUT_FULL,
                      STATUS_REACHED, STATUS_STEP_UNDERFLOW, interpolate, _trace_step, error_norm, locate_events,
                      write_outputs)

#: Offsets (in a catcher-bearing block) of the implicit states: inner race x, y, vx, vy, then the
#: intermediate race's.
RACE_BLOCK_OFFSETS = (L.CB_INNER_X, L.CB_INNER_Y, L.CB_INNER_VX, L.CB_INNER_VY,
                      L.CB_MID_X, L.CB_MID_Y, L.CB_MID_VX, L.CB_MID_VY)
BLOCK = len(RACE_BLOCK_OFFSETS)


def race_block_indices() -> np.ndarray:
    """(N_CB, 8) indices in y of the implicit states of each catcher bearing."""
    return np.array([[L.cb_index(k, off) for off in RACE_BLOCK_OFFSETS] for k in range(L.N_CB)], dtype=np.int64)


@njit(cache=True, error_model="numpy")
def block_jacobian(t, y, f0, p, u, mode, block, delta, jac, ytmp, ftmp, aux, work):
    """jac[k] = d f[block[k]] / d y[block[k]] by forward differences (column j of both catcher
    bearings perturbed together: they couple only through the rotor). Returns evaluations."""
    nb = block.shape[1]
    for i in range(y.shape[0]):
        ytmp[i] = y[i]
    for j in range(nb):
        for k in range(block.shape[0]):
            ytmp[block[k, j]] = y[block[k, j]] + delta[block[k, j]]
        derivative(t, ytmp, p, u, mode, ftmp, aux, work)
        for k in range(block.shape[0]):
            col = block[k, j]
            ytmp[col] = y[col]
            inv = 1.0 / delta[col]
            for i in range(nb):
                row = block[k, i]
                jac[k, i, j] = (ftmp[row] - f0[row]) * inv
    return nb


@njit(cache=True, error_model="numpy")
def lu_factor(m, piv):
    """In-place LU with partial pivoting of a small square matrix (piv: row permutation)."""
    n = m.shape[0]
    for i in range(n):
        piv[i] = i
    for col in range(n):
        best = col
        big = abs(m[col, col])
        for r in range(col + 1, n):
            if abs(m[r, col]) > big:
                big = abs(m[r, col])
                best = r
        if best != col:
            for j in range(n):
                tmp = m[col, j]
                m[col, j] = m[best, j]
                m[best, j] = tmp
            tmp_i = piv[col]
            piv[col] = piv[best]
            piv[best] = tmp_i
        d = m[col, col]
        if d == 0.0:
            continue
        for r in range(col + 1, n):
            f = m[r, col] / d
            m[r, col] = f
            if f != 0.0:
                for j in range(col + 1, n):
                    m[r, j] -= f * m[col, j]


@njit(cache=True, error_model="numpy")
def lu_solve(m, piv, rhs, out):
    """Solve (P^T L U) x = rhs after :func:`lu_factor`."""
    n = m.shape[0]
    for i in range(n):
        out[i] = rhs[piv[i]]
    for i in range(n):
        s = out[i]
        for j in range(i):
            s -= m[i, j] * out[j]
        out[i] = s
    for i in range(n - 1, -1, -1):
        s = out[i]
        for j in range(i + 1, n):
            s -= m[i, j] * out[j]
        out[i] = s / m[i, i]


@njit(cache=True, error_model="numpy")
def integrate_rosw(t, t_end, y, h, p, u, mode, rtol, atol, gamma, alpha, gammas, b, b_hat, err_order, block,
                   delta, jac_age_limit, f0, aux0, fsal_valid, h_max, out_dt, out_next, out_t, out_y, out_n,
                   stats, max_steps, trace):
    """Advance y (in place) from t towards t_end with a Rosenbrock-W method (module docstring).

    Arguments and return value as :func:`amb_plant.integrate.stepper.integrate`; ``gamma``,
    ``alpha``, ``gammas``, ``b``, ``b_hat``: the method; ``block`` (N_CB, 8) implicit state indices;
    ``delta``: difference increments per state."""
    n = y.shape[0]
    s_count = b.shape[0]
    ncb = block.shape[0]
    nb = block.shape[1]
    k = np.empty((s_count, n))
    kh = np.empty((2, n))            # f0, f1 for the Hermite interpolant
    ystage = np.empty(n)
    ynew = np.empty(n)
    fnew = np.empty(n)
    ftmp = np.empty(n)
    rhs = np.empty(n)
    acc = np.empty(n)
    auxnew = np.empty(aux0.shape[0])
    auxtmp = np.empty(aux0.shape[0])
    ytmp = np.empty(n)
    errvec = np.empty(n)
    g0 = np.empty(L.N_EVENT)
    g1 = np.empty(L.N_EVENT)
    gtmp = np.empty(L.N_EVENT)
    work = np.zeros(WORK_SIZE)
    jac = np.zeros((ncb, nb, nb))
    wmat = np.empty((ncb, nb, nb))
    piv = np.empty((ncb, nb), dtype=np.int64)
    bvec = np.empty(nb)
    xvec = np.empty(nb)
    no_dense = np.zeros((0, 4))
    no_fd = np.zeros((0, n))
    wts = np.empty(4)                # the Hermite interpolant's weights (locate_events)
    out_cap = out_t.shape[0]

    if not fsal_valid:
        derivative(t, y, p, u, mode, f0, aux0, work)
        stats[STAT_RHS] += 1
    for i in range(n):
        if not (math.isfinite(y[i]) and math.isfinite(f0[i])):
            return STATUS_NONFINITE, t, h, -1, out_n, out_next
    event_values(y, p, mode, aux0, g0)

    jac_age = jac_age_limit          # stale: build W at the first step
    h_factored = -1.0
    rejected_last = False
    nonfinite_last = False
    steps = 0
    while t < t_end:
        if out_dt > 0.0 and out_n >= out_cap and out_next <= t_end:
            return STATUS_OUTPUT_FULL, t, h, -1, out_n, out_next
        if steps >= max_steps:
            return STATUS_MAX_STEPS, t, h, -1, out_n, out_next
        h_min = 16.0 * np.finfo(np.float64).eps * max(abs(t), 1e-3)
        if h > h_max:
            h = h_max
        remaining = t_end - t
        last = False
        h_natural = h
        if h >= remaining:
            h = remaining
            last = True
        if h < h_min and not last:
            status = STATUS_NONFINITE if nonfinite_last else STATUS_STEP_UNDERFLOW
            return status, t, h, -1, out_n, out_next

        if jac_age >= jac_age_limit:
            stats[STAT_RHS] += block_jacobian(t, y, f0, p, u, mode, block, delta, jac, ytmp, ftmp, auxtmp, work)
            jac_age = 0
            h_factored = -1.0
        if h != h_factored:
            for c in range(ncb):
                for i in range(nb):
                    for j in range(nb):
                        wmat[c, i, j] = -h * gamma * jac[c, i, j]
                    wmat[c, i, i] += 1.0
                lu_factor(wmat[c], piv[c])
            h_factored = h

        # stages
        for st in range(s_count):
            if st == 0:
                for i in range(n):
                    ftmp[i] = f0[i]
            else:
                csum = 0.0
                for i in range(n):
                    ystage[i] = y[i]
                for j in range(st):
                    aij = alpha[st, j]
                    csum += aij
                    if aij != 0.0:
                        for i in range(n):
                            ystage[i] += aij * k[j, i]
                derivative(t + csum * h, ystage, p, u, mode, ftmp, auxtmp, work)
            for i in range(n):
                rhs[i] = h * ftmp[i]
            if st > 0:
                # + h W sum_j gamma_ij k_j, W nonzero on the race blocks only
                for i in range(n):
                    acc[i] = 0.0
                for j in range(st):
                    gij = gammas[st, j]
                    if gij != 0.0:
                        for i in range(n):
                            acc[i] += gij * k[j, i]
                for c in range(ncb):
                    for i in range(nb):
                        sacc = 0.0
                        for j in range(nb):
                            sacc += jac[c, i, j] * acc[block[c, j]]
                        rhs[block[c, i]] += h * sacc
            for i in range(n):
                k[st, i] = rhs[i]
            for c in range(ncb):
                for i in range(nb):
                    bvec[i] = rhs[block[c, i]]
                lu_solve(wmat[c], piv[c], bvec, xvec)
                for i in range(nb):
                    k[st, block[c, i]] = xvec[i]
        stats[STAT_RHS] += s_count - 1

        for i in range(n):
            ynew[i] = y[i]
            errvec[i] = 0.0
        for st in range(s_count):
            bs = b[st]
            es = b[st] - b_hat[st]
            for i in range(n):
                ynew[i] += bs * k[st, i]
                errvec[i] += es * k[st, i]
        norm = error_norm(errvec, y, ynew, rtol, atol)
        if not math.isfinite(norm):
            if h <= h_min:
                return STATUS_NONFINITE, t, h, -1, out_n, out_next
            h *= MIN_FACTOR
            stats[STAT_REJECTED] += 1
            rejected_last = True
            nonfinite_last = True
            jac_age = jac_age_limit
            steps += 1
            continue
        nonfinite_last = False
        if trace.shape[0] > 0:
            _trace_step(trace, stats, t, h, norm, norm <= 1.0, errvec, y, ynew, rtol, atol, mode)
        if norm > 1.0:
            h *= max(MIN_FACTOR, SAFETY * norm ** (-1.0 / (err_order + 1)))
            stats[STAT_REJECTED] += 1
            rejected_last = True
            jac_age = jac_age_limit
            steps += 1
            continue

        # accepted: f at the new solution (event functions, next first stage)
        derivative(t + h, ynew, p, u, mode, fnew, auxnew, work)
        stats[STAT_RHS] += 1
        stats[STAT_ACCEPTED] += 1
        steps += 1
        for i in range(n):
            if not math.isfinite(fnew[i]):
                return STATUS_NONFINITE, t, h, -1, out_n, out_next
        event_values(ynew, p, mode, auxnew, g1)
        for i in range(n):
            kh[0, i] = f0[i]
            kh[1, i] = fnew[i]
        first, theta_event = locate_events(t, h, y, ynew, kh, 2, DENSE_HERMITE, no_dense, no_fd, p, u, mode, g0, g1,
                                           ytmp, ftmp, auxtmp, gtmp, work, stats, wts)
        t_stop = t + h if first < 0 else t + theta_event * h
        if out_dt > 0.0:
            out_n, out_next = write_outputs(t, h, t_stop, y, ynew, kh, 2, DENSE_HERMITE, no_dense, no_fd, out_dt,
                                            out_next, out_t, out_y, out_n, ytmp)
        if first >= 0:
            interpolate(theta_event, h, y, ynew, kh, 2, DENSE_HERMITE, no_dense, no_fd, ytmp)
            for i in range(n):
                y[i] = ytmp[i]
            stats[STAT_EVENTS] += 1
            return STATUS_EVENT, t_stop, h, first, out_n, out_next

        for i in range(n):
            y[i] = ynew[i]
            f0[i] = fnew[i]
        for i in range(aux0.shape[0]):
            aux0[i] = auxnew[i]
        for ev in range(L.N_EVENT):
            g0[ev] = g1[ev]
        t = t_end if last else t + h
        jac_age += 1

        factor = MAX_FACTOR if norm == 0.0 else min(MAX_FACTOR, SAFETY * norm ** (-1.0 / (err_order + 1)))
        if rejected_last:
            factor = min(1.0, factor)
        rejected_last = False
        if not last:
            h *= factor
        else:
            h = max(h_natural, h * factor)
    return STATUS_REACHED, t, h, -1, out_n, out_next

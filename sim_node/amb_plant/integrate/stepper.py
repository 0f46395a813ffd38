"""Adaptive embedded Runge-Kutta stepper with event location, compiled with the model.

In the spirit of ``scipy.integrate._ivp``: one explicit pair per call (DOPRI5, BS3, DOP853,
VERNER65: coefficients in :mod:`.tableaus`), a mixed error test, the elementary step-size law,
dense output (Shampine, cubic Hermite or DOP853's 7th-order interpolant), and events located on
the interpolant. The linearly implicit method (:mod:`.rosenbrock`) shares the event location,
grid output and error norm. It differs from ``solve_ivp`` where the bench needs it:

* it *advances to a requested time* and returns, keeping the step size, so the ROS node can
  step it sample by sample (zero-order-hold inputs) at no extra cost;
* it returns at the first event (an event function that was >= 0 turning < 0) with the
  state just past the root (on the < 0 side), so the caller can switch the contact mode and
  continue. An event function is *armed* at 0: the located state of one mode is often exactly
  on its boundary (penetration 0.0), so the next mode's function starts at 0 (or -0.0), and a
  journal that presses straight back in must still raise the contact event;
* it writes the state on a fixed output grid from the interpolant (no step-size cap).

Error control. For the step from y0 to y1 with error estimate err = h sum_i e_i k_i::

    norm = sqrt(mean((err_i / (atol_i + rtol_i * max(|y0_i|, |y1_i|)))^2))

the step is accepted when norm <= 1, and the next step is
h * min(5, max(0.2, 0.9 * norm^(-1/(q+1)))) with q the order of the error estimator (no
growth right after a rejection). (A PI law, as in Hairer's DOPRI5, was measured here: it
halves the rejections but takes more steps on this contact-stiff problem, so it is not used.)
``atol_i = rtol * scale_i`` with per-component scales, and ``rtol_i`` is ``rtol`` or 0: angles
(spin, race and cage angles grow without bound, ~700 rad in a 0.5 s drop) are measured on their
absolute scale only, since a tolerance relative to max|y| would loosen them with every turn. So a
single knob (rtol) tightens everything: that is what the convergence tests turn.

Status codes returned: see ``STATUS_*``.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..model import layout as L
from ..model.rhs import WORK_SIZE, derivative, event_values

STATUS_REACHED = 0       # t == t_end
STATUS_EVENT = 1         # stopped at an event; event index returned
STATUS_OUTPUT_FULL = 2   # output buffer full; call again to continue
STATUS_STEP_UNDERFLOW = 3
STATUS_NONFINITE = 4
STATUS_MAX_STEPS = 5
STATUS_TEXT = {
    STATUS_REACHED: "reached the requested time",
    STATUS_EVENT: "event",
    STATUS_OUTPUT_FULL: "output buffer full",
    STATUS_STEP_UNDERFLOW: "step size underflow",
    STATUS_NONFINITE: "non-finite state or derivative",
    STATUS_MAX_STEPS: "step limit reached",
}

# stats counters
STAT_RHS = 0
STAT_ACCEPTED = 1
STAT_REJECTED = 2
STAT_EVENTS = 3
STAT_TRACE = 4           # rows written to the step trace (see ``integrate``'s ``trace``)
N_STATS = 5

# step trace (diagnostics, bench/step_analysis.py): one row per attempted step
TRACE_T, TRACE_H, TRACE_NORM, TRACE_ACCEPTED, TRACE_DOMINANT, TRACE_MODE = 0, 1, 2, 3, 4, 5
TRACE_Y = 8              # then the state at the start of the step (N_STATE entries)
TRACE_WIDTH = TRACE_Y + L.N_STATE

SAFETY = 0.9
MIN_FACTOR = 0.2
MAX_FACTOR = 5.0


DENSE_SHAMPINE = 0   # y0 + h sum_s (sum_d dense[s, d] theta^(d+1)) k_s (DOPRI5)
DENSE_HERMITE = 1    # cubic Hermite on y0, y1, f0 = k[0], f1 = k[n_stages - 1]
DENSE_DOP853 = 2     # Hairer's 7th-order interpolant: three extra stages, coefficients in ``fd``


@njit(cache=True, error_model="numpy")
def interpolate(theta, h, y0, y1, k, n_stages, kind, dense, fd, out):
    """State at t0 + theta*h from the step's stages, by the method's continuous extension."""
    n = y0.shape[0]
    if kind == DENSE_HERMITE:
        t2 = theta * theta
        t3 = t2 * theta
        h00 = 2 * t3 - 3 * t2 + 1
        h10 = t3 - 2 * t2 + theta
        h01 = -2 * t3 + 3 * t2
        h11 = t3 - t2
        last = n_stages - 1   # FSAL stage = f(t1, y1)
        for i in range(n):
            out[i] = h00 * y0[i] + h01 * y1[i] + h * (h10 * k[0, i] + h11 * k[last, i])
    elif kind == DENSE_DOP853:
        # y0 + th (F0 + (1-th)(F1 + th (F2 + (1-th)(F3 + th (F4 + (1-th)(F5 + th F6))))))
        u = 1.0 - theta
        for i in range(n):
            v = fd[6, i] * theta + fd[5, i]
            v = v * u + fd[4, i]
            v = v * theta + fd[3, i]
            v = v * u + fd[2, i]
            v = v * theta + fd[1, i]
            v = v * u + fd[0, i]
            out[i] = y0[i] + theta * v
    else:
        t2 = theta * theta
        t3 = t2 * theta
        t4 = t3 * theta
        for i in range(n):
            out[i] = y0[i]
        for s in range(n_stages):
            w = h * (dense[s, 0] * theta + dense[s, 1] * t2 + dense[s, 2] * t3 + dense[s, 3] * t4)
            if w != 0.0:
                for i in range(n):
                    out[i] += w * k[s, i]


@njit(cache=True, error_model="numpy")
def _prepare_dop853(t, h, y0, y1, k, n_stages, extra_a, extra_c, extra_d, p, u, mode, ystage, ftmp, auxtmp,
                    work, stats, fd):
    """Three extra stages of DOP853 (rows n_stages.. of k) and the interpolant's coefficients fd."""
    n = y0.shape[0]
    n_extra = extra_c.shape[0]
    for r in range(n_extra):
        s = n_stages + r
        for i in range(n):
            ystage[i] = y0[i]
        for j in range(s):
            coef = h * extra_a[r, j]
            if coef != 0.0:
                for i in range(n):
                    ystage[i] += coef * k[j, i]
        derivative(t + extra_c[r] * h, ystage, p, u, mode, ftmp, auxtmp, work)
        for i in range(n):
            k[s, i] = ftmp[i]
    stats[STAT_RHS] += n_extra
    dop853_coefficients(h, y0, y1, k, n_stages, extra_d, fd)


@njit(cache=True, error_model="numpy")
def dop853_coefficients(h, y0, y1, k, n_stages, extra_d, fd):
    """Coefficient vectors F0..F6 of DOP853's interpolant from the step (k: the n_stages stages,
    the last one f(y1), then the extra stages)."""
    n = y0.shape[0]
    last = n_stages - 1
    for i in range(n):
        dy = y1[i] - y0[i]
        fd[0, i] = dy
        fd[1, i] = h * k[0, i] - dy
        fd[2, i] = 2.0 * dy - h * (k[last, i] + k[0, i])
    for r in range(extra_d.shape[0]):
        for i in range(n):
            fd[3 + r, i] = 0.0
        for s in range(extra_d.shape[1]):
            coef = h * extra_d[r, s]
            if coef != 0.0:
                for i in range(n):
                    fd[3 + r, i] += coef * k[s, i]


@njit(cache=True, error_model="numpy")
def error_norm(err, y0, y1, rtol, atol):
    """RMS of err_i / (atol_i + rtol_i max(|y0_i|, |y1_i|)); nan when y1 is not finite."""
    n = err.shape[0]
    acc = 0.0
    for i in range(n):
        if not math.isfinite(y1[i]):
            return math.nan
        r = err[i] / (atol[i] + rtol[i] * max(abs(y0[i]), abs(y1[i])))
        acc += r * r
    return math.sqrt(acc / n)


@njit(cache=True, error_model="numpy")
def _trace_step(trace, stats, t, h, norm, accepted, err, y0, y1, rtol, atol, mode):
    """Write one row of the step trace (if there is room): what the step was and which state
    component dominated its error estimate."""
    row = stats[STAT_TRACE]
    if row >= trace.shape[0]:
        return
    worst = -1.0
    dominant = -1
    for i in range(err.shape[0]):
        r = abs(err[i]) / (atol[i] + rtol[i] * max(abs(y0[i]), abs(y1[i])))
        if r > worst:
            worst = r
            dominant = i
    trace[row, TRACE_T] = t
    trace[row, TRACE_H] = h
    trace[row, TRACE_NORM] = norm
    trace[row, TRACE_ACCEPTED] = 1.0 if accepted else 0.0
    trace[row, TRACE_DOMINANT] = dominant
    for k in range(mode.shape[0]):
        trace[row, TRACE_MODE + k] = mode[k]
    for i in range(y0.shape[0]):
        trace[row, TRACE_Y + i] = y0[i]
    stats[STAT_TRACE] = row + 1


@njit(cache=True, error_model="numpy")
def _event_at(theta, t0, h, y0, y1, k, n_stages, kind, dense, fd, p, u, mode, ytmp, ftmp, aux, g,
              work, stats, which):
    interpolate(theta, h, y0, y1, k, n_stages, kind, dense, fd, ytmp)
    derivative(t0 + theta * h, ytmp, p, u, mode, ftmp, aux, work)
    stats[STAT_RHS] += 1
    event_values(ytmp, p, mode, aux, g)
    return g[which]


#: interior points of every accepted step at which the contact functions are checked
N_GRAZE_SAMPLES = 3


@njit(cache=True, error_model="numpy", inline="always")
def _interpolant_weights(theta, h, n_stages, kind, dense, w):
    """Weights of the interpolant at theta, shared by every component (the same formulas as
    :func:`interpolate`): Shampine, w[s] multiplies k[s]; Hermite, w[0..3] multiply y0, y1,
    k[0], k[n_stages - 1]; DOP853 needs none (its coefficients fd are per component)."""
    t2 = theta * theta
    t3 = t2 * theta
    if kind == DENSE_HERMITE:
        w[0] = 2 * t3 - 3 * t2 + 1
        w[1] = -2 * t3 + 3 * t2
        w[2] = h * (t3 - 2 * t2 + theta)
        w[3] = h * (t3 - t2)
    elif kind == DENSE_SHAMPINE:
        t4 = t3 * theta
        for s in range(n_stages):
            w[s] = h * (dense[s, 0] * theta + dense[s, 1] * t2 + dense[s, 2] * t3 + dense[s, 3] * t4)


@njit(cache=True, error_model="numpy", inline="always")
def _component(theta, y0, y1, k, n_stages, kind, fd, w, i):
    """Component i of the interpolant at theta, from the weights of :func:`_interpolant_weights`."""
    if kind == DENSE_HERMITE:
        return w[0] * y0[i] + w[1] * y1[i] + w[2] * k[0, i] + w[3] * k[n_stages - 1, i]
    if kind == DENSE_DOP853:
        u = 1.0 - theta
        v = fd[6, i] * theta + fd[5, i]
        v = v * u + fd[4, i]
        v = v * theta + fd[3, i]
        v = v * u + fd[2, i]
        v = v * theta + fd[1, i]
        v = v * u + fd[0, i]
        return y0[i] + theta * v
    out = y0[i]
    for s in range(n_stages):
        out += w[s] * k[s, i]
    return out


@njit(cache=True, error_model="numpy", inline="always")
def _penetration_on_interpolant(theta, h, y0, y1, k, n_stages, kind, dense, fd, p, cb, w):
    """Journal / inner race penetration of catcher bearing cb at theta: journal centre
    (x + z theta_y, y - z theta_x) at z = -+l_b minus the race centre, minus the clearance (eq. 11).
    ``w``: scratch of at least n_stages entries (the interpolant's weights, computed once here
    for the six components instead of once per component and stage)."""
    _interpolant_weights(theta, h, n_stages, kind, dense, w)
    z = -p[L.P_CB_OFFSET] if cb == 0 else p[L.P_CB_OFFSET]
    b = L.ROTOR_SIZE + cb * L.CB_SIZE
    xj = (_component(theta, y0, y1, k, n_stages, kind, fd, w, L.X)
          + z * _component(theta, y0, y1, k, n_stages, kind, fd, w, L.TILT_Y))
    yj = (_component(theta, y0, y1, k, n_stages, kind, fd, w, L.Y)
          - z * _component(theta, y0, y1, k, n_stages, kind, fd, w, L.TILT_X))
    dx = xj - _component(theta, y0, y1, k, n_stages, kind, fd, w, b + L.CB_INNER_X)
    dy = yj - _component(theta, y0, y1, k, n_stages, kind, fd, w, b + L.CB_INNER_Y)
    return math.sqrt(dx * dx + dy * dy) - p[L.P_RADIAL_CLEARANCE]


@njit(cache=True, error_model="numpy")
def locate_events(t, h, y0, y1, k, n_stages, kind, dense, fd, p, u, mode, g0, g1, ytmp, ftmp, auxtmp, gtmp,
                  work, stats, wts):
    """First event in (t, t + h]: a function >= 0 at the start and < 0 at the end of the step,
    its root bracketed by Illinois false position on the step's interpolant (the located theta is
    on the < 0 side). ``wts``: scratch of at least max(4, n_stages) entries. Returns (event index
    or -1, theta)."""
    first = -1
    theta_event = 2.0
    for ev in range(g0.shape[0]):
        hi = 1.0
        ghi = g1[ev]
        if g0[ev] >= 0.0 and ghi >= 0.0 and ev % 2 == L.EVENT_CONTACT:
            # a contact function >= 0 at both ends can still dip below 0 inside the step (a grazing
            # touch-down and lift-off, or a separation and re-contact, within one step): look at
            # the penetration on the interpolant at interior points (positions only, no rhs)
            cb = ev // 2
            sign = -1.0 if mode[cb] == L.MODE_FREE else 1.0
            for q in range(1, N_GRAZE_SAMPLES + 1):
                th = q / (N_GRAZE_SAMPLES + 1.0)
                gq = sign * _penetration_on_interpolant(th, h, y0, y1, k, n_stages, kind, dense, fd, p, cb, wts)
                if gq < 0.0:
                    # the event function itself at that point brackets the root
                    gq = _event_at(th, t, h, y0, y1, k, n_stages, kind, dense, fd, p, u, mode, ytmp, ftmp,
                                   auxtmp, gtmp, work, stats, ev)
                    if gq < 0.0:
                        hi = th
                        ghi = gq
                    break
        if g0[ev] >= 0.0 and ghi < 0.0:
            lo = 0.0
            glo = g0[ev]
            side = 0
            for _ in range(60):
                theta = (lo * ghi - hi * glo) / (ghi - glo)
                if not (lo < theta < hi):
                    theta = 0.5 * (lo + hi)
                gm = _event_at(theta, t, h, y0, y1, k, n_stages, kind, dense, fd, p, u, mode,
                               ytmp, ftmp, auxtmp, gtmp, work, stats, ev)
                if gm >= 0.0:
                    lo = theta
                    glo = gm
                    if side == -1:
                        ghi *= 0.5
                    side = -1
                else:
                    hi = theta
                    ghi = gm
                    if side == 1:
                        glo *= 0.5
                    side = 1
                if (hi - lo) * h <= 4.0 * np.finfo(np.float64).eps * max(abs(t), 1e-3) or (hi - lo) < 1e-12:
                    break
            if hi < theta_event:
                theta_event = hi
                first = ev
    return first, theta_event


@njit(cache=True, error_model="numpy")
def write_outputs(t, h, t_stop, y0, y1, k, n_stages, kind, dense, fd, out_dt, out_next, out_t, out_y, out_n,
                  ytmp):
    """Output rows on the grid inside (t, t_stop] from the interpolant. Returns (out_n, out_next)."""
    n = y0.shape[0]
    out_cap = out_t.shape[0]
    while out_next <= t_stop and out_n < out_cap:
        theta = (out_next - t) / h
        interpolate(theta, h, y0, y1, k, n_stages, kind, dense, fd, ytmp)
        out_t[out_n] = out_next
        for i in range(n):
            out_y[out_n, i] = ytmp[i]
        out_n += 1
        out_next += out_dt
    return out_n, out_next


@njit(cache=True, error_model="numpy")
def integrate(t, t_end, y, h, p, u, mode, rtol, atol, c, a, e, e2, dense_kind, dense, extra_a, extra_c, extra_d,
              n_stages, err_order, f0, aux0, fsal_valid, h_max, out_dt, out_next, out_t, out_y, out_n,
              stats, max_steps, trace):
    """Advance y (in place) from t towards t_end. Returns (status, t, h, event, out_n, out_next).

    The pairs are FSAL: the last row of ``a`` holds the propagated weights, so the last stage is
    the new solution and no separate weight vector is needed (a pair that is not FSAL gets that
    row appended: the evaluation at the new solution is the next step's first stage).
    Error estimate err = h sum e_s k_s; with a second estimator ``e2`` (DOP853's 3rd-order one;
    length 0: none) the norm is ||err||^2 / sqrt(||err||^2 + 0.01 ||err2||^2) (Hairer).
    ``dense_kind``: DENSE_*; ``extra_*``: DOP853's extra stages and interpolant (else empty).
    ``rtol`` and ``atol`` are per-component arrays (see the module docstring).

    ``f0``/``aux0`` hold f(t, y) and its outputs when ``fsal_valid`` (else recomputed).
    Output rows (``out_t[i]``, ``out_y[i]``) are written at ``out_next``, ``out_next + out_dt``, ...
    inside (t, t_end] while ``out_n < len(out_t)``; ``out_dt <= 0`` disables output.
    ``trace`` (rows of ``TRACE_WIDTH``) receives one row per attempted step while it has room
    (a 0-row array: no trace).
    """
    n = y.shape[0]
    n_extra = extra_c.shape[0]
    k = np.empty((n_stages + n_extra, n))
    fd = np.empty((7 if n_extra else 0, n))
    ystage = np.empty(n)
    ynew = np.empty(n)
    fnew = np.empty(n)
    auxnew = np.empty(aux0.shape[0])
    ytmp = np.empty(n)
    errvec = np.empty(n)
    err2vec = np.empty(n)
    ftmp = np.empty(n)
    auxtmp = np.empty(aux0.shape[0])
    g0 = np.empty(L.N_EVENT)
    g1 = np.empty(L.N_EVENT)
    gtmp = np.empty(L.N_EVENT)
    work = np.zeros(WORK_SIZE)
    wts = np.empty(max(4, n_stages))
    out_cap = out_t.shape[0]
    two_estimators = e2.shape[0] > 0

    if not fsal_valid:
        derivative(t, y, p, u, mode, f0, aux0, work)
        stats[STAT_RHS] += 1
    for i in range(n):
        if not (math.isfinite(y[i]) and math.isfinite(f0[i])):
            return STATUS_NONFINITE, t, h, -1, out_n, out_next
    event_values(y, p, mode, aux0, g0)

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

        # stages
        for i in range(n):
            k[0, i] = f0[i]
        for s in range(1, n_stages):
            # y + h sum_j a_sj k_j, written as whole-vector updates (contiguous rows of k)
            for i in range(n):
                ystage[i] = y[i]
            for j in range(s):
                coef = h * a[s, j]
                if coef != 0.0:
                    for i in range(n):
                        ystage[i] += coef * k[j, i]
            if s == n_stages - 1:
                # FSAL: the last stage is evaluated at the propagated solution
                for i in range(n):
                    ynew[i] = ystage[i]
                derivative(t + h, ynew, p, u, mode, fnew, auxnew, work)
                for i in range(n):
                    k[s, i] = fnew[i]
            else:
                derivative(t + c[s] * h, ystage, p, u, mode, ftmp, auxtmp, work)
                for i in range(n):
                    k[s, i] = ftmp[i]
        stats[STAT_RHS] += n_stages - 1

        # error estimate
        for i in range(n):
            errvec[i] = 0.0
        for s in range(n_stages):
            coef = h * e[s]
            if coef != 0.0:
                for i in range(n):
                    errvec[i] += coef * k[s, i]
        norm = error_norm(errvec, y, ynew, rtol, atol)
        if two_estimators and math.isfinite(norm):
            for i in range(n):
                err2vec[i] = 0.0
            for s in range(n_stages):
                coef = h * e2[s]
                if coef != 0.0:
                    for i in range(n):
                        err2vec[i] += coef * k[s, i]
            norm3 = error_norm(err2vec, y, ynew, rtol, atol)
            n5 = norm * norm
            denom = n5 + 0.01 * norm3 * norm3
            norm = n5 / math.sqrt(denom) if denom > 0.0 else 0.0
        if not math.isfinite(norm):
            if h <= h_min:
                return STATUS_NONFINITE, t, h, -1, out_n, out_next
            h *= MIN_FACTOR
            stats[STAT_REJECTED] += 1
            rejected_last = True
            nonfinite_last = True
            steps += 1
            continue
        nonfinite_last = False
        if trace.shape[0] > 0:
            _trace_step(trace, stats, t, h, norm, norm <= 1.0, errvec, y, ynew, rtol, atol, mode)
        if norm > 1.0:
            h *= max(MIN_FACTOR, SAFETY * norm ** (-1.0 / (err_order + 1)))
            stats[STAT_REJECTED] += 1
            rejected_last = True
            steps += 1
            continue

        # accepted: look for events in (t, t + h]
        stats[STAT_ACCEPTED] += 1
        steps += 1
        event_values(ynew, p, mode, auxnew, g1)
        need_dense = False
        if n_extra:
            need_dense = out_dt > 0.0 and out_next <= t + h and out_n < out_cap
            for ev in range(L.N_EVENT):
                if g0[ev] >= 0.0 and g1[ev] < 0.0:
                    need_dense = True
            if not need_dense:
                # a contact function dipping below 0 inside the step (see locate_events), looked
                # for on the cubic Hermite interpolant before the extra stages are paid for
                for cb in range(L.N_CB):
                    ev = 2 * cb + L.EVENT_CONTACT
                    if g0[ev] >= 0.0 and g1[ev] >= 0.0:
                        sign = -1.0 if mode[cb] == L.MODE_FREE else 1.0
                        for q in range(1, N_GRAZE_SAMPLES + 1):
                            th = q / (N_GRAZE_SAMPLES + 1.0)
                            if sign * _penetration_on_interpolant(th, h, y, ynew, k, n_stages, DENSE_HERMITE, dense,
                                                                  fd, p, cb, wts) < 0.0:
                                need_dense = True
            if need_dense:
                _prepare_dop853(t, h, y, ynew, k, n_stages, extra_a, extra_c, extra_d, p, u, mode, ystage, ftmp,
                                auxtmp, work, stats, fd)
        kind_now = dense_kind
        if n_extra and not need_dense:
            kind_now = DENSE_HERMITE      # DOP853 without its extra stages: nothing to locate or write
        first, theta_event = locate_events(t, h, y, ynew, k, n_stages, kind_now, dense, fd, p, u, mode, g0, g1,
                                           ytmp, ftmp, auxtmp, gtmp, work, stats, wts)

        t_stop = t + h if first < 0 else t + theta_event * h
        if out_dt > 0.0:
            out_n, out_next = write_outputs(t, h, t_stop, y, ynew, k, n_stages, dense_kind, dense, fd, out_dt,
                                            out_next, out_t, out_y, out_n, ytmp)

        if first >= 0:
            interpolate(theta_event, h, y, ynew, k, n_stages, dense_kind, dense, fd, ytmp)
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

        factor = MAX_FACTOR if norm == 0.0 else min(MAX_FACTOR, SAFETY * norm ** (-1.0 / (err_order + 1)))
        if rejected_last:
            factor = min(1.0, factor)
        rejected_last = False
        if not last:
            h *= factor
        else:
            # a step cut short to land on t_end says nothing against the step size before it
            h = max(h_natural, h * factor)
    return STATUS_REACHED, t, h, -1, out_n, out_next


@njit(cache=True, error_model="numpy")
def evaluate(t, y, p, u, mode, dydt, aux):
    """One call of the model at (t, y): fills dydt and aux (for outputs and tests)."""
    work = np.zeros(WORK_SIZE)
    derivative(t, y, p, u, mode, dydt, aux, work)


@njit(cache=True, error_model="numpy")
def evaluate_batch(ts, ys, p, u, modes, auxs):
    """Auxiliary outputs for many states (rows of ys), each with its contact modes."""
    n = ys.shape[1]
    dydt = np.empty(n)
    work = np.zeros(WORK_SIZE)
    for r in range(ys.shape[0]):
        derivative(ts[r], ys[r], p, u, modes[r], dydt, auxs[r], work)

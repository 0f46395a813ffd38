"""The embedded closed loop (probes -> PID -> amplifier -> plant) compiled as one stepping loop.

In the embedded placement the controller runs once per control sample (100 kHz) in the plant's
process. Driven from Python, every sample costs a round of Python calls (probe model, PID, relay,
``Plant.set_input``, ``Plant.advance``) that outweighs the integration of the 10 us sample
itself. This loop does the same per sample inside numba: ideal probe voltages of eq. 1 at the two
sensor planes, :func:`amb_control.pid_compiled.pid_update` (the same arithmetic as
``amb_control.DiscretePid``), then the stepper to the next sample with the currents held. It
returns to Python at anything the loop does not decide itself: an event (contact), a full output
buffer, a stepper failure; Python then finishes that sample with ``Plant.advance`` and resumes.
Only for the energised relay (nothing to observe), ideal probes and no transport delay; the
callers (``amb_plant.scenario.levitate``) use the Python path otherwise.
"""
from __future__ import annotations

from numba import njit

from amb_control.pid_compiled import pid_update

from ..model import layout as L
from . import stepper as S


@njit(cache=True, error_model="numpy")
def levitate_loop(k0, n_samples, ts, t, y, h, p, u, mode, rtol, atol, c, a, e, e2, dense_kind, dense, extra_a,
                  extra_c, extra_d, n_stages, err_order, f0, aux0, fsal_valid, h_max, out_dt, out_next, out_t, out_y,
                  out_n, stats, max_steps, trace, pid_coef, pid_state, probe_gain, probe_offset, sensor_offset,
                  volts, current):
    """Samples k0 .. k0 + n_samples - 1: PID on the probe volts at t_k = k ts, then integrate to
    t_{k+1}. Returns (status, k, t, h, event, out_n, out_next, fsal_valid): status REACHED when
    every sample is done, else the stepper's status at sample k (whose command is already held)."""
    for k in range(k0, k0 + n_samples):
        for s in range(2):
            z = -sensor_offset if s == 0 else sensor_offset
            volts[2 * s] = (probe_offset + (y[L.X] + z * y[L.TILT_Y])) * probe_gain
            volts[2 * s + 1] = (probe_offset + (y[L.Y] - z * y[L.TILT_X])) * probe_gain
        pid_update(pid_coef, pid_state, volts, current)
        for i in range(4):
            if current[i] != u[L.U_CURRENT + i]:
                u[L.U_CURRENT + i] = current[i]
                fsal_valid = False
        t_end = (k + 1) * ts
        status, t, h, ev, out_n, out_next = S.integrate(
            t, t_end, y, h, p, u, mode, rtol, atol, c, a, e, e2, dense_kind, dense, extra_a, extra_c, extra_d,
            n_stages, err_order, f0, aux0, fsal_valid, h_max, out_dt, out_next, out_t, out_y, out_n, stats,
            max_steps, trace)
        fsal_valid = status == S.STATUS_REACHED
        if status != S.STATUS_REACHED:
            return status, k, t, h, ev, out_n, out_next, fsal_valid
    return S.STATUS_REACHED, k0 + n_samples - 1, t, h, -1, out_n, out_next, fsal_valid

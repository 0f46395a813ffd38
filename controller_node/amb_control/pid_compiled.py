"""The discrete PID of :mod:`amb_control.pid` as numba code, for a stepping loop that is compiled too.

:class:`~amb_control.pid.DiscretePid` is the reference: this module holds the same four channels
in flat arrays and runs the same operations in the same order (Tustin integral and derivative
filter, amplifier gain, saturation with conditional integration, see ``pid.py``), so a loop that
calls :func:`pid_update` sample by sample produces the currents DiscretePid would, bit for bit
(IEEE double arithmetic, no fast-math; tests/physics/test_pid_compiled.py compares the sequences).

State layout (``state``, float64, 3 * channels + 1): integral (V), derivative (V), last error (V)
per channel, then 1.0 once primed. Coefficients (``coef``): the COEF_* entries below, from the
DiscretePid's gains. :func:`pack` / :func:`unpack` move a DiscretePid's state in and out, so the
Python object stays the one source of truth between compiled stretches.
"""
from __future__ import annotations

import numpy as np
from numba import njit

COEF_A, COEF_B, COEF_KI_HALF_TS, COEF_KP, COEF_GAIN, COEF_LIMIT, COEF_SETPOINT = range(7)
N_COEF = 7


def coefficients(pid) -> np.ndarray:
    """The compiled law's constants of a :class:`DiscretePid` (its gains and derived a, b, Ki Ts/2)."""
    g = pid.gains
    c = np.empty(N_COEF)
    c[COEF_A] = pid._a
    c[COEF_B] = pid._b
    c[COEF_KI_HALF_TS] = pid._ki_half_ts
    c[COEF_KP] = g.kp
    c[COEF_GAIN] = g.amplifier_gain
    c[COEF_LIMIT] = g.current_limit
    c[COEF_SETPOINT] = g.setpoint
    return c


def pack(pid) -> np.ndarray:
    """A DiscretePid's state as the compiled law's array."""
    n = pid.channels
    s = np.empty(3 * n + 1)
    s[:n] = pid.integral
    s[n:2 * n] = pid.derivative
    s[2 * n:3 * n] = pid.last_error
    s[3 * n] = 1.0 if pid._primed else 0.0
    return s


def unpack(pid, state) -> None:
    """Write the compiled law's state back into the DiscretePid."""
    n = pid.channels
    pid.integral = [float(v) for v in state[:n]]
    pid.derivative = [float(v) for v in state[n:2 * n]]
    pid.last_error = [float(v) for v in state[2 * n:3 * n]]
    pid._primed = bool(state[3 * n] > 0.5)


@njit(cache=True)
def pid_update(coef, state, sensor_voltage, current):
    """One sample: probe voltages v_s (V) -> control currents i_c (A) into ``current`` (same
    arithmetic as DiscretePid.update)."""
    n = current.shape[0]
    sp = coef[COEF_SETPOINT]
    a = coef[COEF_A]
    b = coef[COEF_B]
    kih = coef[COEF_KI_HALF_TS]
    kp = coef[COEF_KP]
    ga = coef[COEF_GAIN]
    limit = coef[COEF_LIMIT]
    if state[3 * n] < 0.5:
        for c in range(n):
            state[2 * n + c] = sp - sensor_voltage[c]
        state[3 * n] = 1.0
    for c in range(n):
        ec = sp - sensor_voltage[c]
        last = state[2 * n + c]
        d = a * state[n + c] + b * (ec - last)
        state[n + c] = d
        old = state[c]
        trial = old + kih * (ec + last)
        cur = ga * (kp * ec + trial + d)
        # conditional integration: freeze a channel that saturates and would wind further
        if cur > limit:
            if not trial > old:
                state[c] = trial
            cur = limit
        elif cur < -limit:
            if not trial < old:
                state[c] = trial
            cur = -limit
        else:
            state[c] = trial
        current[c] = cur
    for c in range(n):
        state[2 * n + c] = sp - sensor_voltage[c]

"""Scalar constitutive laws of the model, compiled with numba and callable from Python.

Each function is one equation of the paper; the compiled right-hand side calls them per contact
and per ball, and the tests call the same functions against closed forms.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

#: Palmgren's formulas (eq. 21) are stated in N*mm with d_p in mm, n in rpm, nu in mm^2/s
#: (centistokes). These are the only unit conversions of the model, done here in one place.
_MM_PER_M = 1.0e3
_NM_PER_NMM = 1.0e-3
_RPM_PER_RAD_S = 30.0 / math.pi
_CST_PER_M2_S = 1.0e6


@njit(cache=True, error_model="numpy")
def contact_normal_force(penetration, penetration_rate, stiffness, damping_factor):
    """Eq. 11: F_n = K_c delta^(10/9) (1 + c_f d(delta)/dt) for delta > 0, never negative (N).

    ``penetration`` delta (m), ``penetration_rate`` (m/s), ``stiffness`` K_c (N/m^(10/9)),
    ``damping_factor`` c_f (s/m; the paper's 0.12).
    """
    if penetration <= 0.0:
        return 0.0
    f = stiffness * penetration * penetration ** (1.0 / 9.0) * (1.0 + damping_factor * penetration_rate)
    return f if f > 0.0 else 0.0


@njit(cache=True, error_model="numpy")
def contact_potential(penetration, stiffness):
    """Elastic energy of eq. 11's spring, K_c delta^(19/9) / (19/9) (J), zero for delta <= 0."""
    if penetration <= 0.0:
        return 0.0
    return stiffness * penetration ** (19.0 / 9.0) * (9.0 / 19.0)


@njit(cache=True, error_model="numpy")
def ball_load(approach, compliance_inner, compliance_outer, centrifugal, free_approach):
    """Inner-race load Q_i (N) of one ball, eqs. 18 and 20.

    Solves (Q_i/k_i)^(2/3) + ((Q_i + F_c)/k_o)^(2/3) = delta for Q_i >= 0, where ``approach``
    delta (m) is the geometric interference of eq. 19 and ``centrifugal`` F_c (N) presses the
    ball onto the outer race. ``compliance_inner`` = k_i^(-2/3), ``compliance_outer`` =
    k_o^(-2/3) (m/N^(2/3)); ``free_approach`` = k_o^(-2/3) F_c^(2/3) is the outer approach under
    F_c alone: a ball with delta <= free_approach does not touch the inner race.

    Newton's method in w = Q_i^(2/3), where the equation reads
    f(w) = c_i w + c_o (w^1.5 + F_c)^(2/3) - delta = 0 (exactly linear for F_c = 0). f is convex
    and increasing, and w0 = delta / (c_i + c_o) has f(w0) >= 0: the iterates fall monotonically
    to the root, in one step when F_c = 0 and two or three otherwise (stopping at a relative
    step of 1e-10, far below the integrator's tolerances; the tests compare with bisection).
    """
    if approach <= free_approach:
        return 0.0
    ci = compliance_inner
    co = compliance_outer
    w = approach / (ci + co)
    if centrifugal <= 0.0:
        return w * math.sqrt(w)
    for _ in range(30):
        sw = math.sqrt(w)
        r = np.cbrt(w * sw + centrifugal)
        f = ci * w + co * r * r - approach
        df = ci + co * sw / r
        step = f / df
        w -= step
        if step <= 1e-10 * w:
            break
    if w <= 0.0:
        return 0.0
    return w * math.sqrt(w)


def ball_load_reference(approach, k_inner, k_outer, centrifugal):
    """Plain-Python bisection of the same equation, for tests (independent of the Newton path)."""
    def f(q):
        return (q / k_inner) ** (2 / 3) + ((q + centrifugal) / k_outer) ** (2 / 3) - approach
    if approach <= 0 or f(0.0) >= 0:
        return 0.0
    lo, hi = 0.0, 1.0
    while f(hi) < 0:
        hi *= 2
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if f(mid) < 0:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


@njit(cache=True, error_model="numpy")
def cage_speeds(inner_race_speed, mid_race_speed, d_ball_i, d_pitch_i, d_ball_o, d_pitch_o):
    """Eq. 20: cage speeds (rad/s) of the inner and outer ball layers (pure rolling)."""
    w_ci = (inner_race_speed * (d_pitch_i - d_ball_i) + mid_race_speed * (d_pitch_i + d_ball_i)) / (
        2.0 * d_pitch_i)
    w_co = mid_race_speed * (d_pitch_o - d_ball_o) / (2.0 * d_pitch_o)
    return w_ci, w_co


@njit(cache=True, error_model="numpy")
def palmgren_torque(load, relative_speed, pitch_diameter, static_load_rating, f1, f0, viscosity_cst,
                    load_share):
    """Eq. 21: friction torque magnitude of one bearing, T = T_l + T_v (N m).

    ``load`` F (N) with ``load_share`` of it on this bearing (1/2 for each of the two inner
    61801s): T_l = f1 d_p (s F) (s F / C_s)^0.55. Viscous part in Palmgren's units (n in rpm,
    nu in cSt, d_p in mm, torque in N mm): 1e-7 f0 (nu n)^(2/3) d_p^3 if nu n >= 2000, else
    160e-7 f0 d_p^3. ``relative_speed`` (rad/s) is that of the bearing's two races.
    """
    share = load * load_share
    t_load = f1 * pitch_diameter * share * (share / static_load_rating) ** 0.55 if share > 0.0 else 0.0
    n_rpm = abs(relative_speed) * _RPM_PER_RAD_S
    dp_mm = pitch_diameter * _MM_PER_M
    nu_n = viscosity_cst * n_rpm
    if nu_n >= 2000.0:
        t_visc = 1e-7 * f0 * nu_n ** (2.0 / 3.0) * dp_mm ** 3
    else:
        t_visc = 160e-7 * f0 * dp_mm ** 3
    return t_load + t_visc * _NM_PER_NMM

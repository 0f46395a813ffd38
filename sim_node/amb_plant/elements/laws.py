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
def ball_load(approach, compliance_inner, compliance_outer, centrifugal):
    """Inner-race load Q_i (N) of one ball, eqs. 18 and 20.

    Solves (Q_i/k_i)^(2/3) + ((Q_i + F_c)/k_o)^(2/3) = delta for Q_i >= 0, where ``approach``
    delta (m) is the geometric interference of eq. 19 and ``centrifugal`` F_c (N) presses the
    ball onto the outer race. ``compliance_inner`` c_i = k_i^(-2/3), ``compliance_outer`` c_o =
    k_o^(-2/3) (m/N^(2/3)). The outer approach under F_c alone is delta_free = c_o F_c^(2/3):
    a ball with delta <= delta_free does not touch the inner race (Q_i = 0), tested without a
    cube root as delta^3 <= c_o^3 F_c^2.

    With s = Q_i^(2/3) the inner approach is c_i s and the outer one fixes
    (Q_i + F_c)^(2/3) = (delta - c_i s) / c_o, so the equilibrium reads
    h(s) = ((delta - c_i s) / c_o)^(3/2) - s^(3/2) - F_c = 0, a decreasing function with its
    root in [0, delta / (c_i + c_o)] (h > 0 at s = 0 because delta > delta_free, h = -F_c at
    the right end, which is the F_c = 0 root). Newton's method from the right end, kept inside
    that bracket (bisection if a step leaves it), needs square roots only - no cube root or
    power, which dominated the cost of the right-hand side: exact for F_c = 0, two or three
    steps for the centrifugal loads of the 61801/61805 rows. It stops after a Newton step below
    3e-5 relative: with quadratic convergence e_next <= C e^2 (C <= 0.05 measured over the loads
    and centrifugal forces of a drop) the error left is below 5e-11 relative (the tests compare
    with bisection to 1e-9). Q_i = s sqrt(s) has no cancellation even for a barely touching ball.
    """
    ci = compliance_inner
    co = compliance_outer
    if approach <= 0.0 or approach * approach * approach <= co * co * co * centrifugal * centrifugal:
        return 0.0
    s = approach / (ci + co)                    # the F_c = 0 root
    rs = math.sqrt(s)
    if centrifugal <= 0.0:
        return s * rs
    inv_co = 1.0 / co
    ratio = ci * inv_co
    # first Newton step from the F_c = 0 root, where h = -F_c and (Q_i + F_c)^(1/3) = s^(1/2)
    hi = s
    lo = 0.0
    s -= centrifugal / (1.5 * (1.0 + ratio) * rs)
    if s <= 0.0:
        s = 0.5 * hi
    for _ in range(60):
        b2 = (approach - ci * s) * inv_co       # (Q_i + F_c)^(2/3)
        b = math.sqrt(b2)
        rs = math.sqrt(s)
        h = b2 * b - s * rs - centrifugal
        if h > 0.0:
            lo = s
        else:
            hi = s
        step = h / (-1.5 * (ratio * b + rs))
        if abs(step) <= 3e-5 * s:
            s -= step
            break
        nxt = s - step
        s = nxt if lo < nxt < hi else 0.5 * (lo + hi)
    return s * math.sqrt(s)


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

"""Compiled right-hand side of the rotor / catcher-bearing model (eqs. 6-23).

``derivative(t, y, p, u, mode, dydt, aux)`` fills dy/dt and the auxiliary outputs (forces,
powers, ball statistics) for one state. Layout of y, p, u and aux: :mod:`amb_plant.model.layout`.

Physics, per the paper and ``docs/model.md``:

* rigid 4-DOF rotor (eq. 6) with gyroscopic coupling +-omega J_z, stations x(z) = x + z theta_y,
  y(z) = y - z theta_x; moments of a force at z: M_x = -z F_y, M_y = z F_x; (x, y) is the
  geometric centre at the mass-centre station (the barycentre is e_r (cos th, sin th) away, hence
  the unbalance as an applied force below; layout.py);
* spin: J_z domega/dt = -R_r (F_t1 + F_t2) (eq. 10, sign so that friction decelerates);
* unbalance m_r e_r (w^2 cos th + dw/dt sin th, w^2 sin th - dw/dt cos th), gravity -m_r g;
* AMB per axis at z = -+l_a: zeta (k_x x_a + k_i i_c) (eqs. 2, 6), zeta = 0 after the cut, or
  zeta times the differential pair's force (``amb.force_model: nonlinear``); plus the disturbance
  force F_d of an excitation (input ``U_FORCE``);
* rotor - inner race contact, eq. 11, normal along journal minus race centre (eqs. 12-13);
  friction mu_d F_n against the slip velocity (eq. 14), or in stick (eq. 15) the force that
  keeps the slip velocity constant, solved jointly for both bearings with the rotor and race
  equations (the stick set is chosen by the event logic of :mod:`amb_plant.model.plant`);
* DDCB (eqs. 17-20): every ball of the two 61801s and of the 61805 at its cage angle,
  two-contact ball equilibrium with centrifugal load, damping 2c_bi / 2c_bi + c_bo; SDCB: the
  intermediate race is the housing;
* Palmgren torques (eq. 21), heat (eqs. 22-23), lumped thermal network (assumed, see YAML).

Compiled with numpy's error model: a division by zero gives inf/nan instead of raising, and the
stepper's non-finite check turns that into a reported failure (measured: 6 % faster).
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..elements.amb import pair_force
from ..elements.laws import ball_load, cage_speeds, contact_normal_force, palmgren_torque
from . import layout as L
from .layout import MAX_BALLS

WORK_SIZE = 24
# offsets in ``work`` of per-catcher-bearing pairs [left, right]: tangent, station z, relative
# velocity, contact distance, inner-race accelerations without stick friction, stick rhs a0
_W_TANG_X = 0
_W_TANG_Y = 2
_W_ZC = 4
_W_REL_VEL_X = 6
_W_REL_VEL_Y = 8
_W_DIST = 10
_W_RACE_AX = 12
_W_RACE_AY = 14
_W_RACE_ALPHA = 16
_W_A0 = 18


@njit(cache=True, error_model="numpy")
def _layer_forces(rel_x, rel_y, cage_angle, balls, p, directions, clearance, c_in, c_out, centrifugal):
    """Sum of inner-race ball loads of one bearing row: returns (F_x, F_y, loaded, max_load).

    Ball j sits at psi_j = cage_angle + 2 pi j / Z. Its approach (eq. 19) is
    (relative displacement of inner w.r.t. outer race) . (cos psi_j, sin psi_j) - radial
    clearance. Only balls whose approach exceeds delta_free = c_o F_c^(2/3) (what the centrifugal
    load alone takes up at the outer contact) touch the inner race: with r the length of the
    relative displacement no ball does while r <= c_r + delta_free, tested without a cube root
    as (r - c_r)^3 <= c_o^3 F_c^2. Otherwise every ball is visited: the relative displacement is
    turned into the cage frame once (one sine/cosine pair per row) and dotted with the ball
    directions (cos, sin)(2 pi j / Z) tabulated in ``p`` from index ``directions`` (see
    :data:`amb_plant.model.layout.MAX_BALLS`), so no inverse trigonometry and no chain of
    rotations. The returned force is that of the balls on the *outer* race (minus that on the
    inner), in the housing frame.
    """
    fx = 0.0
    fy = 0.0
    loaded = 0
    qmax = 0.0
    gap = math.sqrt(rel_x * rel_x + rel_y * rel_y) - clearance
    if gap <= 0.0 or gap * gap * gap <= c_out * c_out * c_out * centrifugal * centrifugal:
        return fx, fy, loaded, qmax
    cc = math.cos(cage_angle)
    sc = math.sin(cage_angle)
    # relative displacement in the cage frame
    u = rel_x * cc + rel_y * sc
    v = rel_y * cc - rel_x * sc
    su = 0.0
    sv = 0.0
    n = int(balls)
    sin0 = directions + MAX_BALLS
    for j in range(n):
        cj = p[directions + j]
        sj = p[sin0 + j]
        approach = u * cj + v * sj - clearance
        if approach > 0.0:
            q = ball_load(approach, c_in, c_out, centrifugal)
            if q > 0.0:
                su += q * cj
                sv += q * sj
                loaded += 1
                if q > qmax:
                    qmax = q
    fx = su * cc - sv * sc
    fy = su * sc + sv * cc
    return fx, fy, loaded, qmax


@njit(cache=True, error_model="numpy")
def derivative(t, y, p, u, mode, dydt, aux, work):
    """dy/dt of the full model and its auxiliary outputs (see module docstring).

    ``work`` is a scratch array of at least ``WORK_SIZE`` entries.
    """
    m = p[L.P_ROTOR_MASS]
    jz = p[L.P_ROTOR_POLAR_MOI]
    inv_m = p[L.P_INV_ROTOR_MASS]
    inv_jt = p[L.P_INV_ROTOR_TRANSVERSE_MOI]
    inv_jz = p[L.P_INV_ROTOR_POLAR_MOI]
    rr = p[L.P_JOURNAL_RADIUS]
    rb = p[L.P_BORE_RADIUS]
    sdcb = p[L.P_SINGLE_DECKER] > 0.5
    omega = y[L.SPIN_SPEED]

    # ---- rotor external forces without friction-in-stick -----------------------------------
    fx = 0.0
    fy = 0.0
    mx = 0.0
    my = 0.0
    spin_torque = 0.0

    # AMB per axis; station 1 at z = -l_a, station 2 at z = +l_a: eq. 2 (linear, the paper's), or
    # the differential pair of electromagnets (amb.force_model: nonlinear); then the disturbance
    # force F_d of an excitation at the same plane (zero unless one runs)
    la = p[L.P_AMB_OFFSET]
    nonlinear = p[L.P_AMB_NONLINEAR] > 0.5
    for s in range(2):
        z = -la if s == 0 else la
        xa = y[L.X] + z * y[L.TILT_Y]
        ya = y[L.Y] - z * y[L.TILT_X]
        if nonlinear:
            fax = u[L.U_ZETA + 2 * s] * pair_force(xa, u[L.U_CURRENT + 2 * s], p[L.P_AMB_BIAS_CURRENT],
                                                   p[L.P_AMB_AIR_GAP], p[L.P_AMB_PAIR_CONSTANT],
                                                   p[L.P_AMB_SATURATION_FLUX], p[L.P_AMB_FLUX_PER_AMPERE_TURN],
                                                   p[L.P_AMB_SATURATION_KNEE_EXPONENT])
            fay = u[L.U_ZETA + 2 * s + 1] * pair_force(ya, u[L.U_CURRENT + 2 * s + 1], p[L.P_AMB_BIAS_CURRENT],
                                                       p[L.P_AMB_AIR_GAP], p[L.P_AMB_PAIR_CONSTANT],
                                                       p[L.P_AMB_SATURATION_FLUX],
                                                       p[L.P_AMB_FLUX_PER_AMPERE_TURN],
                                                       p[L.P_AMB_SATURATION_KNEE_EXPONENT])
        else:
            fax = u[L.U_ZETA + 2 * s] * (p[L.P_AMB_K_X] * xa + p[L.P_AMB_K_I] * u[L.U_CURRENT + 2 * s])
            fay = u[L.U_ZETA + 2 * s + 1] * (p[L.P_AMB_K_X] * ya + p[L.P_AMB_K_I] * u[L.U_CURRENT + 2 * s + 1])
        aux[L.AUX_AMB_FORCE + 2 * s] = fax
        aux[L.AUX_AMB_FORCE + 2 * s + 1] = fay
        fax += u[L.U_FORCE + 2 * s]
        fay += u[L.U_FORCE + 2 * s + 1]
        fx += fax
        fy += fay
        mx += -z * fay
        my += z * fax

    # gravity
    fx -= m * p[L.P_GRAVITY_X]
    fy -= m * p[L.P_GRAVITY_Y]

    # ---- catcher bearings -------------------------------------------------------------------
    lb = p[L.P_CB_OFFSET]
    clearance = p[L.P_RADIAL_CLEARANCE]
    n_stick = 0
    # per-CB quantities the stick solve needs live in the caller's scratch array ``work`` at the
    # offsets _W_* (plain indexing: array views would cost reference counting in every call)
    stick_first = -1

    mi = p[L.P_INNER_RACE_MASS]
    inv_mi = p[L.P_INV_INNER_RACE_MASS]
    inv_jbi = p[L.P_INV_INNER_RACE_MOI]
    inv_mo = p[L.P_INV_MID_RACE_MASS]
    inv_jbo = p[L.P_INV_MID_RACE_MOI]
    mo = p[L.P_MID_RACE_MASS]
    n_ib = p[L.P_IB_COUNT]
    inv_reg = p[L.P_INV_DRAG_REGULARISATION_SPEED]

    for k in range(2):
        b = L.ROTOR_SIZE + k * L.CB_SIZE
        a = k * L.AUX_CB_SIZE
        z = -lb if k == 0 else lb
        work[_W_ZC + k] = z
        # journal centre and velocity at the CB plane
        xj = y[L.X] + z * y[L.TILT_Y]
        yj = y[L.Y] - z * y[L.TILT_X]
        vxj = y[L.VX] + z * y[L.TILT_RATE_Y]
        vyj = y[L.VY] - z * y[L.TILT_RATE_X]
        aux[a + L.AUX_JOURNAL_X] = xj
        aux[a + L.AUX_JOURNAL_Y] = yj
        xi = y[b + L.CB_INNER_X]
        yi = y[b + L.CB_INNER_Y]
        vxi = y[b + L.CB_INNER_VX]
        vyi = y[b + L.CB_INNER_VY]
        w_bi = y[b + L.CB_INNER_SPEED]
        if sdcb:
            xo = 0.0
            yo = 0.0
            vxo = 0.0
            vyo = 0.0
            w_bo = 0.0
        else:
            xo = y[b + L.CB_MID_X]
            yo = y[b + L.CB_MID_Y]
            vxo = y[b + L.CB_MID_VX]
            vyo = y[b + L.CB_MID_VY]
            w_bo = y[b + L.CB_MID_SPEED]

        # -- rotor / inner race contact, eqs. 11-16
        dx = xj - xi
        dy = yj - yi
        r = math.sqrt(dx * dx + dy * dy)
        if r > 0.0:
            inv_r = 1.0 / r
            nx = dx * inv_r
            ny = dy * inv_r
        else:
            nx = 1.0
            ny = 0.0
        tx = -ny
        ty = nx
        dvx = vxj - vxi
        dvy = vyj - vyi
        penetration = r - clearance
        pen_rate = dvx * nx + dvy * ny
        slip = dvx * tx + dvy * ty + rr * omega - rb * w_bi
        fn = contact_normal_force(penetration, pen_rate, p[L.P_CONTACT_STIFFNESS], p[L.P_CONTACT_DAMPING_FACTOR])
        md = mode[k]
        if md == L.MODE_SLIP_POS:
            ft = p[L.P_MU_DYNAMIC] * fn
        elif md == L.MODE_SLIP_NEG:
            ft = -p[L.P_MU_DYNAMIC] * fn
        else:
            ft = 0.0     # free, or stick (added after the joint solve)
        work[_W_TANG_X + k] = tx
        work[_W_TANG_Y + k] = ty
        work[_W_REL_VEL_X + k] = dvx
        work[_W_REL_VEL_Y + k] = dvy
        work[_W_DIST + k] = r if r > 0.0 else 1.0
        if md == L.MODE_STICK:
            if n_stick == 0:
                stick_first = k
            n_stick += 1

        # force on the journal: -F_n n - F_t t (eq. 13); on the inner race the opposite
        cfx = -fn * nx - ft * tx
        cfy = -fn * ny - ft * ty
        fx += cfx
        fy += cfy
        mx += -z * cfy
        my += z * cfx
        spin_torque += -rr * ft

        # -- ball layers, eqs. 17-20
        w_ci, w_co = cage_speeds(w_bi, w_bo, p[L.P_IB_BALL_DIAMETER], p[L.P_IB_PITCH_DIAMETER],
                                 p[L.P_OB_BALL_DIAMETER], p[L.P_OB_PITCH_DIAMETER])
        fc_i = 0.5 * p[L.P_IB_PITCH_DIAMETER] * p[L.P_IB_BALL_MASS] * w_ci * w_ci
        bix, biy, loaded_i, qmax_i = _layer_forces(
            xi - xo, yi - yo, y[b + L.CB_CAGE_INNER], p[L.P_IB_BALLS], p, L.P_IB_DIRECTIONS,
            p[L.P_IB_CLEARANCE],
            p[L.P_IB_COMPLIANCE_INNER], p[L.P_IB_COMPLIANCE_OUTER], fc_i)
        bix *= n_ib
        biy *= n_ib
        aux[a + L.AUX_LOADED_INNER] = loaded_i
        aux[a + L.AUX_MAX_BALL_LOAD_INNER] = qmax_i

        # -- Palmgren friction torques, eq. 21 (load: rotor contact force, or ball resultant)
        if p[L.P_PALMGREN_LOAD_IS_BALL_LOAD] > 0.5:
            load = math.hypot(bix, biy)
        else:
            load = fn
        rel_i = w_bi - w_bo
        t_i = palmgren_torque(load, rel_i, p[L.P_IB_PITCH_DIAMETER], p[L.P_IB_STATIC_LOAD_RATING],
                              p[L.P_IB_F1], p[L.P_IB_F0], p[L.P_IB_VISCOSITY_CST], 1.0 / n_ib)
        torque_i = t_i * math.tanh(rel_i * inv_reg)     # on the inner race: -n_ib * torque_i
        aux[a + L.AUX_TORQUE_INNER] = t_i

        # inner race: contact, balls, damping 2 c_bi relative to the intermediate race, torques
        c_ib = n_ib * p[L.P_IB_DAMPING]
        fxi = -cfx - bix - c_ib * (vxi - vxo) - mi * p[L.P_GRAVITY_X]
        fyi = -cfy - biy - c_ib * (vyi - vyo) - mi * p[L.P_GRAVITY_Y]
        work[_W_RACE_AX + k] = fxi * inv_mi
        work[_W_RACE_AY + k] = fyi * inv_mi
        work[_W_RACE_ALPHA + k] = (rb * ft - n_ib * torque_i) * inv_jbi
        dydt[b + L.CB_INNER_X] = vxi
        dydt[b + L.CB_INNER_Y] = vyi
        dydt[b + L.CB_INNER_ANGLE] = w_bi
        dydt[b + L.CB_CAGE_INNER] = w_ci

        if sdcb:
            for off in range(L.CB_MID_X, L.CB_MID_SPEED + 1):
                dydt[b + off] = 0.0
            dydt[b + L.CB_CAGE_OUTER] = 0.0
            aux[a + L.AUX_LOADED_OUTER] = 0.0
            aux[a + L.AUX_MAX_BALL_LOAD_OUTER] = 0.0
            aux[a + L.AUX_TORQUE_OUTER] = 0.0
            drag_inner_bearing = n_ib * torque_i * rel_i
            drag_outer_bearing = 0.0
        else:
            fc_o = 0.5 * p[L.P_OB_PITCH_DIAMETER] * p[L.P_OB_BALL_MASS] * w_co * w_co
            box, boy, loaded_o, qmax_o = _layer_forces(
                xo, yo, y[b + L.CB_CAGE_OUTER], p[L.P_OB_BALLS], p, L.P_OB_DIRECTIONS,
                p[L.P_OB_CLEARANCE],
                p[L.P_OB_COMPLIANCE_INNER], p[L.P_OB_COMPLIANCE_OUTER], fc_o)
            box *= p[L.P_OB_COUNT]
            boy *= p[L.P_OB_COUNT]
            aux[a + L.AUX_LOADED_OUTER] = loaded_o
            aux[a + L.AUX_MAX_BALL_LOAD_OUTER] = qmax_o
            t_o = palmgren_torque(load, w_bo, p[L.P_OB_PITCH_DIAMETER], p[L.P_OB_STATIC_LOAD_RATING],
                                  p[L.P_OB_F1], p[L.P_OB_F0], p[L.P_OB_VISCOSITY_CST], 1.0)
            torque_o = t_o * math.tanh(w_bo * inv_reg)
            aux[a + L.AUX_TORQUE_OUTER] = t_o
            c_ob = p[L.P_OB_COUNT] * p[L.P_OB_DAMPING]
            fxo = bix - box + c_ib * (vxi - vxo) - c_ob * vxo - mo * p[L.P_GRAVITY_X]
            fyo = biy - boy + c_ib * (vyi - vyo) - c_ob * vyo - mo * p[L.P_GRAVITY_Y]
            dydt[b + L.CB_MID_X] = vxo
            dydt[b + L.CB_MID_Y] = vyo
            dydt[b + L.CB_MID_VX] = fxo * inv_mo
            dydt[b + L.CB_MID_VY] = fyo * inv_mo
            dydt[b + L.CB_MID_ANGLE] = w_bo
            dydt[b + L.CB_MID_SPEED] = (n_ib * torque_i - torque_o) * inv_jbo
            dydt[b + L.CB_CAGE_OUTER] = w_co
            drag_inner_bearing = n_ib * torque_i * rel_i
            drag_outer_bearing = torque_o * w_bo

        aux[a + L.AUX_NORMAL_FORCE] = fn
        aux[a + L.AUX_FRICTION_FORCE] = ft
        aux[a + L.AUX_PENETRATION] = penetration
        aux[a + L.AUX_SLIP_VELOCITY] = slip
        aux[a + L.AUX_BEARING_POWER] = drag_inner_bearing + drag_outer_bearing
        aux[a + L.AUX_STICK_FORCE] = 0.0
        # heat sources are completed after the stick solve; keep the drag split here
        dydt[b + L.CB_BEARING_HEAT] = drag_inner_bearing + drag_outer_bearing
        dydt[b + L.CB_TEMP_INNER] = p[L.P_DRAG_SHARE_INNER] * drag_inner_bearing
        if sdcb:
            dydt[b + L.CB_TEMP_MID] = 0.0
            dydt[b + L.CB_TEMP_HOUSING] = (1.0 - p[L.P_DRAG_SHARE_INNER]) * drag_inner_bearing
        else:
            dydt[b + L.CB_TEMP_MID] = ((1.0 - p[L.P_DRAG_SHARE_INNER]) * drag_inner_bearing
                                       + p[L.P_DRAG_SHARE_INNER] * drag_outer_bearing)
            dydt[b + L.CB_TEMP_HOUSING] = (1.0 - p[L.P_DRAG_SHARE_INNER]) * drag_outer_bearing

    # ---- unbalance, eq. 6 (rotor angle, not w t), needs d omega/dt: without stick friction first
    e = p[L.P_UNBALANCE_ECCENTRICITY]
    th = y[L.SPIN_ANGLE]
    cth = math.cos(th)
    sth = math.sin(th)
    spin_acc = spin_torque * inv_jz

    # rotor accelerations without stick friction (gyroscopic terms G of eq. 6); the unbalance
    # term in d omega/dt is added once the final spin acceleration is known
    def_ax = fx * inv_m + e * omega * omega * cth
    def_ay = fy * inv_m + e * omega * omega * sth
    def_tx = (mx - omega * jz * y[L.TILT_RATE_Y]) * inv_jt
    def_ty = (my + omega * jz * y[L.TILT_RATE_X]) * inv_jt

    # ---- stick: friction forces lambda_k that keep d(slip_k)/dt = -slip_k / tau ---------------
    lam0 = 0.0
    lam1 = 0.0
    if n_stick > 0:
        # d(slip_k)/dt = a0_k - sum_j W_kj lambda_j. The unbalance coupling through d omega/dt
        # (order e_r / R_r, 1e-3) is left out of W and in a0; the relaxation absorbs it.
        for k in range(2):
            z = work[_W_ZC + k]
            ajx = def_ax + e * spin_acc * sth + z * def_ty
            ajy = def_ay - e * spin_acc * cth - z * def_tx
            # tangent rotates: v . dt/dt = -(v.t)(v.n)/r
            txk = work[_W_TANG_X + k]
            tyk = work[_W_TANG_Y + k]
            vxk = work[_W_REL_VEL_X + k]
            vyk = work[_W_REL_VEL_Y + k]
            vt = vxk * txk + vyk * tyk
            vn = vxk * tyk - vyk * txk
            work[_W_A0 + k] = ((ajx - work[_W_RACE_AX + k]) * txk + (ajy - work[_W_RACE_AY + k]) * tyk
                               - vt * vn / work[_W_DIST + k] + rr * spin_acc - rb * work[_W_RACE_ALPHA + k])
            work[_W_A0 + k] += aux[k * L.AUX_CB_SIZE + L.AUX_SLIP_VELOCITY] / p[L.P_STICK_RELAXATION_TIME]
        w_self = inv_mi + rb * rb * inv_jbi
        if n_stick == 1:
            k = stick_first
            wkk = inv_m + work[_W_ZC + k] * work[_W_ZC + k] * inv_jt + rr * rr * inv_jz + w_self
            lam = work[_W_A0 + k] / wkk
            if k == 0:
                lam0 = lam
            else:
                lam1 = lam
        else:
            tt = work[_W_TANG_X + 0] * work[_W_TANG_X + 1] + work[_W_TANG_Y + 0] * work[_W_TANG_Y + 1]
            w00 = inv_m + work[_W_ZC + 0] * work[_W_ZC + 0] * inv_jt + rr * rr * inv_jz + w_self
            w11 = inv_m + work[_W_ZC + 1] * work[_W_ZC + 1] * inv_jt + rr * rr * inv_jz + w_self
            w01 = tt * (inv_m + work[_W_ZC + 0] * work[_W_ZC + 1] * inv_jt) + rr * rr * inv_jz
            det = w00 * w11 - w01 * w01
            lam0 = (w11 * work[_W_A0 + 0] - w01 * work[_W_A0 + 1]) / det
            lam1 = (w00 * work[_W_A0 + 1] - w01 * work[_W_A0 + 0]) / det
        # apply the stick friction to rotor and races
        for k in range(2):
            lam = lam0 if k == 0 else lam1
            if lam == 0.0:
                continue
            z = work[_W_ZC + k]
            cfx = -lam * work[_W_TANG_X + k]
            cfy = -lam * work[_W_TANG_Y + k]
            def_ax += cfx * inv_m
            def_ay += cfy * inv_m
            def_tx += (-z * cfy) * inv_jt
            def_ty += (z * cfx) * inv_jt
            spin_acc += -rr * lam * inv_jz
            work[_W_RACE_AX + k] += lam * work[_W_TANG_X + k] * inv_mi
            work[_W_RACE_AY + k] += lam * work[_W_TANG_Y + k] * inv_mi
            work[_W_RACE_ALPHA + k] += rb * lam * inv_jbi
            a = k * L.AUX_CB_SIZE
            aux[a + L.AUX_FRICTION_FORCE] = lam
            aux[a + L.AUX_STICK_FORCE] = lam

    # ---- assemble ---------------------------------------------------------------------------
    def_ax += e * spin_acc * sth
    def_ay -= e * spin_acc * cth
    dydt[L.X] = y[L.VX]
    dydt[L.Y] = y[L.VY]
    dydt[L.TILT_X] = y[L.TILT_RATE_X]
    dydt[L.TILT_Y] = y[L.TILT_RATE_Y]
    dydt[L.VX] = def_ax
    dydt[L.VY] = def_ay
    dydt[L.TILT_RATE_X] = def_tx
    dydt[L.TILT_RATE_Y] = def_ty
    dydt[L.SPIN_ANGLE] = omega
    dydt[L.SPIN_SPEED] = spin_acc

    share_rub = p[L.P_RUB_SHARE]
    for k in range(2):
        b = L.ROTOR_SIZE + k * L.CB_SIZE
        a = k * L.AUX_CB_SIZE
        dydt[b + L.CB_INNER_VX] = work[_W_RACE_AX + k]
        dydt[b + L.CB_INNER_VY] = work[_W_RACE_AY + k]
        dydt[b + L.CB_INNER_SPEED] = work[_W_RACE_ALPHA + k]
        fn = aux[a + L.AUX_NORMAL_FORCE]
        ft = aux[a + L.AUX_FRICTION_FORCE]
        nx = work[_W_TANG_Y + k]
        ny = -work[_W_TANG_X + k]
        aux[a + L.AUX_FORCE_X] = -fn * nx - ft * work[_W_TANG_X + k]
        aux[a + L.AUX_FORCE_Y] = -fn * ny - ft * work[_W_TANG_Y + k]
        # rub power H_r = F_t * slip velocity (>= 0 in slip), eq. 22
        h_r = ft * aux[a + L.AUX_SLIP_VELOCITY]
        if h_r < 0.0:
            h_r = 0.0
        aux[a + L.AUX_RUB_POWER] = h_r
        dydt[b + L.CB_RUB_HEAT] = share_rub * h_r
        dydt[b + L.CB_TEMP_INNER] += share_rub * h_r

        # lumped thermal network (temperatures are rises above ambient)
        t_in = y[b + L.CB_TEMP_INNER]
        t_mid = y[b + L.CB_TEMP_MID]
        t_h = y[b + L.CB_TEMP_HOUSING]
        g_in = p[L.P_CONDUCTANCE_INNER]
        g_amb = p[L.P_CONDUCTANCE_AMBIENT]
        if sdcb:
            q_in = g_in * (t_in - t_h)
            dydt[b + L.CB_TEMP_INNER] = (dydt[b + L.CB_TEMP_INNER] - q_in) * p[L.P_INV_HEAT_CAPACITY_INNER]
            dydt[b + L.CB_TEMP_HOUSING] = ((dydt[b + L.CB_TEMP_HOUSING] + q_in - g_amb * t_h)
                                           * p[L.P_INV_HEAT_CAPACITY_HOUSING])
        else:
            q_in = g_in * (t_in - t_mid)
            q_out = p[L.P_CONDUCTANCE_OUTER] * (t_mid - t_h)
            dydt[b + L.CB_TEMP_INNER] = (dydt[b + L.CB_TEMP_INNER] - q_in) * p[L.P_INV_HEAT_CAPACITY_INNER]
            dydt[b + L.CB_TEMP_MID] = (dydt[b + L.CB_TEMP_MID] + q_in - q_out) * p[L.P_INV_HEAT_CAPACITY_MID]
            dydt[b + L.CB_TEMP_HOUSING] = ((dydt[b + L.CB_TEMP_HOUSING] + q_out - g_amb * t_h)
                                           * p[L.P_INV_HEAT_CAPACITY_HOUSING])


@njit(cache=True, error_model="numpy")
def event_values(y, p, mode, aux, g):
    """Event functions (a function at >= 0 turning < 0 is an event), two per catcher bearing.

    EVENT_CONTACT: -delta while free (onset), +delta in contact (separation).
    EVENT_FRICTION: in slip, slip velocity times the slip sign (reversal); in stick,
    mu_s F_n - |F_t| (eq. 16, breakaway); free: +1 (no event).
    ``aux`` must hold the outputs of :func:`derivative` at ``y``.
    """
    for k in range(2):
        a = k * L.AUX_CB_SIZE
        pen = aux[a + L.AUX_PENETRATION]
        md = mode[k]
        if md == L.MODE_FREE:
            g[2 * k] = -pen
            g[2 * k + 1] = 1.0
        else:
            g[2 * k] = pen
            if md == L.MODE_STICK:
                g[2 * k + 1] = p[L.P_MU_STATIC] * aux[a + L.AUX_NORMAL_FORCE] - abs(aux[a + L.AUX_STICK_FORCE])
            else:
                g[2 * k + 1] = md * aux[a + L.AUX_SLIP_VELOCITY]

"""Energy balance over a real drop with every dissipative path on (eqs. 6-23).

From the power cut on, the AMB does no work (zeta = 0), so over [t_cut, t_cut + T]

    E_mech(t_cut) - E_mech(t) + W_unbalance = W_rub + W_drag + W_contact_damping + W_ball_damping

E_mech: kinetic energy of rotor (translation, tilt, spin) and of the inner and intermediate races,
the gravity potential of all three bodies, and the elastic energy of the journal contacts
(K_c delta^(19/9) / (19/9), eq. 11) and of every ball (K delta^2.5 / 2.5 per ball, eq. 19).
W_unbalance: the unbalance of eq. 6 is an applied force on the rotor centre, so its work is an
input: int m_r a_u . v dt.
Dissipation: rub int F_t v_slip dt (eq. 22), Palmgren drag (the integrated state E_b, eq. 23),
eq. 11's damping part K_c delta^(10/9) c_f d(delta)/dt^2, the ball-row damping 2 c_bi |v_i - v_o|^2
and c_bo |v_o|^2 (eq. 17).

Everything but E_b and the friction force is recomputed here from the recorded states (trapezoid
on a 1 MHz grid), not taken from the model's outputs. Left out of E_mech: the centrifugal preload
of the balls (eq. 20, ~0.1 N against ball loads of tens of N).

Measured (seed 2, 0.15 s): ~1.5 J dissipated (drag ~1.2 J, rub ~0.33 J, ball damping ~0.01 J,
contact damping ~2e-6 J), ~0.01 J of unbalance work, residual 1.2e-5 J (DDCB) and 8e-7 J (SDCB),
i.e. < 4e-8 of the ~300 J the rotor carries and < 1e-5 of what is dissipated. The bounds
(1e-4 of the dissipated energy, 1e-6 of E_mech) leave a margin of ~10 for the trapezoid and the
neglected term; a missing or doubled rub, drag or ball-damping path moves the balance by 0.6 % or
more and fails. (The contact damping, ~2e-6 J with the paper's 0.12 s/m, is below that
resolution.)
"""
import math

import numpy as np
import pytest

from amb_plant.model import layout as L
from amb_plant.model.plant import Recorder
from amb_plant.scenario import levitate, prepare_levitated

RATE_HZ = 1e6
AFTER_DROP_S = 0.15


def _trapezoid(t, f):
    return float(np.sum(0.5 * (f[1:] + f[:-1]) * np.diff(t)))


def _ball_energy(rel_x, rel_y, cage, balls, clearance, k_series):
    psi = cage[:, None] + 2 * np.pi * np.arange(int(balls))[None, :] / balls
    d = rel_x[:, None] * np.cos(psi) + rel_y[:, None] * np.sin(psi) - clearance
    return np.sum(k_series * np.clip(d, 0, None) ** 2.5 / 2.5, axis=1)


def _balance(params, catcher, seed):
    plant, ctrl = prepare_levitated(params, catcher, seed)
    levitate(plant, ctrl, params.simulation.levitation)
    plant.set_input(np.zeros(4), np.zeros(4))         # immediate cut: the AMB does no work
    rec = Recorder(1.0 / RATE_HZ, plant.t)
    t_cut = plant.t
    plant.advance(t_cut + AFTER_DROP_S, rec)
    t, y, aux = rec.arrays()
    modes = np.concatenate(rec.mode_chunks)
    p = plant.p
    sdcb = catcher == "sdcb"
    m, jt, jz = p[L.P_ROTOR_MASS], p[L.P_ROTOR_TRANSVERSE_MOI], p[L.P_ROTOR_POLAR_MOI]
    gx, gy = p[L.P_GRAVITY_X], p[L.P_GRAVITY_Y]
    e_r = p[L.P_UNBALANCE_ECCENTRICITY]
    kc, cf = p[L.P_CONTACT_STIFFNESS], p[L.P_CONTACT_DAMPING_FACTOR]
    clr = p[L.P_RADIAL_CLEARANCE]

    energy = (0.5 * m * (y[:, L.VX] ** 2 + y[:, L.VY] ** 2)
              + 0.5 * jt * (y[:, L.TILT_RATE_X] ** 2 + y[:, L.TILT_RATE_Y] ** 2)
              + 0.5 * jz * y[:, L.SPIN_SPEED] ** 2
              + m * (gx * y[:, L.X] + gy * y[:, L.Y]))
    # unbalance acceleration of eq. 6 with the rotor angle; omega_dot from the spin states
    th, w = y[:, L.SPIN_ANGLE], y[:, L.SPIN_SPEED]
    w_dot = np.gradient(w, t)
    aux_ = e_r * (w ** 2 * np.cos(th) + w_dot * np.sin(th))
    auy_ = e_r * (w ** 2 * np.sin(th) - w_dot * np.cos(th))
    w_unbalance = _trapezoid(t, m * (aux_ * y[:, L.VX] + auy_ * y[:, L.VY]))

    w_rub = w_drag = w_contact = w_balls = 0.0
    for k, z in enumerate((-p[L.P_CB_OFFSET], p[L.P_CB_OFFSET])):
        def s(off):
            return y[:, L.cb_index(k, off)]
        xj = y[:, L.X] + z * y[:, L.TILT_Y]
        yj = y[:, L.Y] - z * y[:, L.TILT_X]
        vxj = y[:, L.VX] + z * y[:, L.TILT_RATE_Y]
        vyj = y[:, L.VY] - z * y[:, L.TILT_RATE_X]
        dx, dy = xj - s(L.CB_INNER_X), yj - s(L.CB_INNER_Y)
        r = np.hypot(dx, dy)
        nx, ny = dx / r, dy / r
        dvx, dvy = vxj - s(L.CB_INNER_VX), vyj - s(L.CB_INNER_VY)
        pen = r - clr
        pen_rate = dvx * nx + dvy * ny
        touching = modes[:, k] != L.MODE_FREE
        delta = np.where(touching & (pen > 0), pen, 0.0)
        energy += kc * delta ** (19 / 9) * (9 / 19)
        w_contact += _trapezoid(t, kc * delta ** (10 / 9) * cf * pen_rate ** 2)
        # rub: friction force times the slip velocity of eq. 22 (recomputed from the states)
        slip = (dvx * -ny + dvy * nx) + p[L.P_JOURNAL_RADIUS] * w - p[L.P_BORE_RADIUS] * s(L.CB_INNER_SPEED)
        ft = aux[:, k * L.AUX_CB_SIZE + L.AUX_FRICTION_FORCE]
        w_rub += _trapezoid(t, ft * slip)
        w_drag += s(L.CB_BEARING_HEAT)[-1] - s(L.CB_BEARING_HEAT)[0]

        mi, ji = p[L.P_INNER_RACE_MASS], p[L.P_INNER_RACE_MOI]
        energy += (0.5 * mi * (s(L.CB_INNER_VX) ** 2 + s(L.CB_INNER_VY) ** 2) + 0.5 * ji * s(L.CB_INNER_SPEED) ** 2
                   + mi * (gx * s(L.CB_INNER_X) + gy * s(L.CB_INNER_Y)))
        if sdcb:
            xo = yo = vxo = vyo = np.zeros_like(t)
        else:
            xo, yo, vxo, vyo = s(L.CB_MID_X), s(L.CB_MID_Y), s(L.CB_MID_VX), s(L.CB_MID_VY)
            mo, jo = p[L.P_MID_RACE_MASS], p[L.P_MID_RACE_MOI]
            energy += (0.5 * mo * (vxo ** 2 + vyo ** 2) + 0.5 * jo * s(L.CB_MID_SPEED) ** 2
                       + mo * (gx * xo + gy * yo))
            energy += p[L.P_OB_COUNT] * _ball_energy(xo, yo, s(L.CB_CAGE_OUTER), p[L.P_OB_BALLS],
                                                    p[L.P_OB_CLEARANCE], p[L.P_OB_K_SERIES])
            w_balls += _trapezoid(t, p[L.P_OB_COUNT] * p[L.P_OB_DAMPING] * (vxo ** 2 + vyo ** 2))
        energy += p[L.P_IB_COUNT] * _ball_energy(s(L.CB_INNER_X) - xo, s(L.CB_INNER_Y) - yo, s(L.CB_CAGE_INNER),
                                                p[L.P_IB_BALLS], p[L.P_IB_CLEARANCE], p[L.P_IB_K_SERIES])
        w_balls += _trapezoid(t, p[L.P_IB_COUNT] * p[L.P_IB_DAMPING]
                              * ((s(L.CB_INNER_VX) - vxo) ** 2 + (s(L.CB_INNER_VY) - vyo) ** 2))
    contacts = sum(1 for e in plant.events if e.kind == "contact")
    dissipated = w_rub + w_drag + w_contact + w_balls
    residual = energy[0] - energy[-1] + w_unbalance - dissipated
    return dict(residual=residual, e0=energy[0], dissipated=dissipated, rub=w_rub, drag=w_drag,
                contact=w_contact, balls=w_balls, unbalance=w_unbalance, contacts=contacts,
                rub_state=sum(y[-1, L.cb_index(k, L.CB_RUB_HEAT)] - y[0, L.cb_index(k, L.CB_RUB_HEAT)]
                              for k in range(2)), rub_share=p[L.P_RUB_SHARE])


@pytest.mark.parametrize("catcher", ["ddcb", "sdcb"])
def test_energy_lost_equals_heat_and_damping_over_a_real_drop(params, catcher):
    b = _balance(params, catcher, seed=2)
    assert b["contacts"] >= 5, "the drop must touch down"
    # every dissipative path is active in a real drop
    for path in ("rub", "drag", "contact", "balls"):
        assert b[path] > 0.0, f"{path} dissipated nothing: {b}"
    assert abs(b["residual"]) < 1e-6 * b["e0"], b
    assert abs(b["residual"]) < 1e-4 * b["dissipated"], b
    # eq. 23: the model's rub-heat state is the catcher bearing's share of int H_r
    assert b["rub_state"] == pytest.approx(b["rub_share"] * b["rub"], rel=1e-3)

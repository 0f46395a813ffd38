"""Verification of the integrated model: invariants, equilibrium, friction, the stepper."""
import math

import numpy as np
import pytest
from scipy.optimize import fsolve

from amb_plant import Plant, Recorder, load_parameters
from amb_plant.elements.hertz import bearing_layer
from amb_plant.integrate.tableaus import METHOD_BS3, METHOD_DOPRI5, tableau
from amb_plant.model import layout as L

CONSERVATIVE = {
    "contact.mu_dynamic": 0.0, "contact.mu_static": 0.0, "contact.damping_factor_s_per_m": 0.0,
    "catcher_bearing.inner_bearing.damping_N_s_per_m": 0.0,
    "catcher_bearing.outer_bearing.damping_N_s_per_m": 0.0,
    "catcher_bearing.inner_bearing.palmgren_f1": 0.0, "catcher_bearing.inner_bearing.palmgren_f0": 0.0,
    "catcher_bearing.outer_bearing.palmgren_f1": 0.0, "catcher_bearing.outer_bearing.palmgren_f0": 0.0,
    "gravity.gx_m_s2": 0.0, "gravity.gy_m_s2": 0.0, "rotor.unbalance_eccentricity_mm": 0.0,
}


@pytest.mark.parametrize("catcher", ["ddcb", "sdcb"])
def test_energy_is_conserved_without_dissipation(catcher):
    """Friction, all damping, AMB, unbalance and gravity off: a spinning, tilting rotor bouncing in
    the clearance keeps kinetic + Hertz energy (journal contacts and every ball) to 1e-5."""
    params = load_parameters(overrides=CONSERVATIVE)
    plant = Plant(params, catcher, seed=3, rtol=1e-10)
    plant.set_input(np.zeros(4), np.zeros(4))
    y = plant.y.copy()
    y[L.VX], y[L.VY] = 0.04, -0.025          # m/s: several impacts in 50 ms
    y[L.TILT_RATE_X], y[L.TILT_RATE_Y] = 0.2, 0.1
    y[L.SPIN_SPEED] = 2 * math.pi * 200      # gyroscopic coupling active
    plant.set_state(y)
    e0 = plant.mechanical_energy()
    worst = 0.0
    for k in range(1, 51):
        plant.advance(k * 1e-3)
        worst = max(worst, abs(plant.mechanical_energy() - e0) / e0)
    contacts = [e for e in plant.events if e.kind == "contact"]
    assert len(contacts) >= 4, "the rotor must actually hit the catcher bearings"
    assert worst < 1e-5


def _hertz_equilibrium(load, balls, cage, clearance, k_series, count, direction):
    """Race displacement (u_x, u_y) whose ball loads count * sum_j Q_j (cos psi_j, sin psi_j),
    Q_j = K (u . e_j - c)^1.5, balance ``load`` along ``direction``. With few loaded balls the
    displacement need not point exactly along the load, hence the 2-D solve. Returns the
    displacement and the largest ball load."""
    psi = cage + 2 * np.pi * np.arange(balls) / balls
    ex, ey = np.cos(psi), np.sin(psi)
    target = load * np.array([math.cos(direction), math.sin(direction)])

    def residual(u):
        d = np.clip(u[0] * ex + u[1] * ey - clearance, 0, None)
        q = k_series * d ** 1.5
        return count * np.array([q @ ex, q @ ey]) - target
    guess = (clearance + 2e-6) * np.array([math.cos(direction), math.sin(direction)])
    u = fsolve(residual, guess, xtol=1e-12)
    assert np.max(np.abs(residual(u))) < 1e-9 * load
    d = np.clip(u[0] * ex + u[1] * ey - clearance, 0, None)
    return u, float(np.max(k_series * d ** 1.5))


@pytest.mark.parametrize("catcher", ["ddcb", "sdcb"])
def test_static_equilibrium_on_the_catcher_bearings(catcher):
    """Rotor resting under gravity (AMB off, no spin, frictionless): journal penetration and
    ball loads of both layers equal the closed-form Hertz solution within 1 %."""
    params = load_parameters(overrides={"contact.mu_dynamic": 0.0, "contact.mu_static": 0.0,
                                        "rotor.unbalance_eccentricity_mm": 0.0})
    plant = Plant(params, catcher, seed=5, rtol=1e-8)
    plant.set_input(np.zeros(4), np.zeros(4))
    g = math.hypot(params.gravity.gx, params.gravity.gy)
    down = math.atan2(-params.gravity.gy, -params.gravity.gx)
    # start near the resting position so that the (lightly damped) settling is short
    y = plant.y.copy()
    r0 = params.radial_clearance + 3e-6 + (5e-6 if catcher == "ddcb" else 0.0)
    y[L.X], y[L.Y] = r0 * math.cos(down), r0 * math.sin(down)
    plant.set_state(y)
    plant.advance(0.3)
    aux = plant.outputs()
    m_r, m_i, m_o = params.rotor.mass, params.cb.inner_race_mass, params.cb.intermediate_race_mass
    load = m_r * g / 2
    inner = bearing_layer(params, "inner_bearing")
    outer = bearing_layer(params, "outer_bearing")
    for k in range(2):
        a = k * L.AUX_CB_SIZE
        assert aux[a + L.AUX_NORMAL_FORCE] == pytest.approx(load, rel=1e-3)
        assert aux[a + L.AUX_PENETRATION] == pytest.approx((load / params.contact.stiffness) ** 0.9, rel=1e-2)
        _, q_in = _hertz_equilibrium(load + m_i * g, params.cb.inner_bearing.balls,
                                     plant.y[L.cb_index(k, L.CB_CAGE_INNER)],
                                     params.bearing_radial_clearance("inner_bearing"), inner.k_series,
                                     params.cb.inner_bearing.count, down)
        assert aux[a + L.AUX_MAX_BALL_LOAD_INNER] == pytest.approx(q_in, rel=1e-2)
        if catcher == "ddcb":
            u_o, q_out = _hertz_equilibrium(load + (m_i + m_o) * g, params.cb.outer_bearing.balls,
                                            plant.y[L.cb_index(k, L.CB_CAGE_OUTER)],
                                            params.bearing_radial_clearance("outer_bearing"), outer.k_series,
                                            params.cb.outer_bearing.count, down)
            assert aux[a + L.AUX_MAX_BALL_LOAD_OUTER] == pytest.approx(q_out, rel=1e-2)
            mid = np.array([plant.y[L.cb_index(k, L.CB_MID_X)], plant.y[L.cb_index(k, L.CB_MID_Y)]])
            np.testing.assert_allclose(mid, u_o, rtol=1e-2)


def _dropped_plant(overrides, after=0.08, catcher="ddcb", seed=2):
    params = load_parameters(overrides=overrides)
    plant = Plant(params, catcher, seed=seed, rtol=1e-6)
    plant.set_input(np.zeros(4), np.zeros(4))
    plant.set_spin_speed(params.rotor.spin_speed)
    plant.advance(after)
    return params, plant


def test_without_friction_nothing_spins_up():
    params, plant = _dropped_plant({"contact.mu_dynamic": 0.0, "contact.mu_static": 0.0})
    assert any(e.kind == "contact" for e in plant.events)
    for k in range(2):
        assert plant.y[L.cb_index(k, L.CB_INNER_SPEED)] == 0.0
        assert plant.y[L.cb_index(k, L.CB_MID_SPEED)] == 0.0
    assert plant.y[L.SPIN_SPEED] == pytest.approx(params.rotor.spin_speed, rel=1e-12)


def test_high_friction_reaches_and_holds_stick():
    """mu_d = 2, mu_s = 3: the inner race is dragged to the journal's surface speed and the
    contact then rolls: after spin-up the contact is in stick most of the time it is closed. In
    stick the friction stays inside the cone |F_t| <= mu_s F_n, nothing slips, and the race's
    torque balance J_bi dw_bi/dt = R_b F_t - 2 T_i holds (derivative from the time history)."""
    params = load_parameters(overrides={"contact.mu_dynamic": 2.0, "contact.mu_static": 3.0})
    plant = Plant(params, "ddcb", seed=2, rtol=1e-7)
    plant.set_input(np.zeros(4), np.zeros(4))
    plant.set_spin_speed(params.rotor.spin_speed)
    plant.advance(0.04)
    assert any(e.kind == "stick" for e in plant.events)
    rec = Recorder(2e-6, plant.t)
    plant.advance(0.08, rec)
    t, y, aux = rec.arrays()
    modes = np.concatenate(rec.mode_chunks)
    k = 0
    a = k * L.AUX_CB_SIZE
    closed = modes[:, k] != L.MODE_FREE
    stick = modes[:, k] == L.MODE_STICK
    assert closed.sum() > 100
    assert stick.sum() / closed.sum() > 0.9     # (paper's mu_d = 0.1, mu_s = 0.2: about 0.45)
    lam, fn = aux[stick, a + L.AUX_STICK_FORCE], aux[stick, a + L.AUX_NORMAL_FORCE]
    assert np.all(np.abs(lam) <= params.contact.mu_static * fn * (1 + 1e-9))
    assert np.max(np.abs(aux[stick, a + L.AUX_SLIP_VELOCITY])) < 1e-6
    w = y[:, L.cb_index(k, L.CB_INNER_SPEED)]
    w_mid = y[:, L.cb_index(k, L.CB_MID_SPEED)]
    n_ib = params.cb.inner_bearing.count
    accel = (params.contact.bore_radius * aux[:, a + L.AUX_FRICTION_FORCE]
             - n_ib * aux[:, a + L.AUX_TORQUE_INNER]
             * np.tanh((w - w_mid) / params.cb.drag_regularisation_speed)) / params.cb.inner_race_polar_moi
    # integrate the torque balance over each stick interval and compare with the speed change
    edges = np.flatnonzero(np.diff(np.concatenate([[0], stick.astype(int), [0]])))
    measured, predicted = [], []
    for i0, i1 in zip(edges[::2], edges[1::2]):
        if i1 - i0 < 5:
            continue
        sl = slice(i0, i1)
        measured.append(w[i1 - 1] - w[i0])
        predicted.append(np.trapezoid(accel[sl], t[sl]))
    measured, predicted = np.array(measured), np.array(predicted)
    assert len(measured) >= 3
    assert np.sum(np.abs(measured - predicted)) < 0.02 * np.sum(np.abs(measured))


def test_friction_direction_spins_races_up_and_rotor_down(params):
    _, plant = _dropped_plant({}, after=0.05)
    assert plant.y[L.SPIN_SPEED] < params.rotor.spin_speed
    for k in range(2):
        assert plant.y[L.cb_index(k, L.CB_INNER_SPEED)] > 0.0
        assert plant.y[L.cb_index(k, L.CB_MID_SPEED)] >= 0.0
        assert plant.y[L.cb_index(k, L.CB_RUB_HEAT)] > 0.0


@pytest.mark.parametrize("method", [METHOD_DOPRI5, METHOD_BS3])
def test_tableau_order_conditions(method):
    """Weights and nodes satisfy the order conditions of the propagated solution, the error
    weights those of the embedded one, and the dense output reproduces the step at theta = 1."""
    c, a, b, e, order, dense = tableau(method)
    np.testing.assert_allclose(a.sum(axis=1), c, atol=1e-15)
    np.testing.assert_array_equal(a[-1], b)        # FSAL: the stepper takes the last stage as y1
    p = 5 if method == METHOD_DOPRI5 else 3
    conds = [(b.sum(), 1.0), (b @ c, 1 / 2), (b @ c ** 2, 1 / 3), (b @ (a @ c), 1 / 6)]
    if p >= 4:
        conds += [(b @ c ** 3, 1 / 4), (b @ (c * (a @ c)), 1 / 8), (b @ (a @ c ** 2), 1 / 12),
                  (b @ (a @ (a @ c)), 1 / 24), (b @ c ** 4, 1 / 5)]
    for got, want in conds:
        assert got == pytest.approx(want, abs=1e-14)
    assert abs(e.sum()) < 1e-15          # the embedded solution is consistent too
    if dense.shape[0]:
        np.testing.assert_allclose(dense.sum(axis=1), b, atol=1e-14)


def test_dense_output_is_fourth_order():
    """Shampine's interpolant on y' = y: error at theta = 1/2 falls like h^5 per step."""
    c, a, b, e, order, dense = tableau(METHOD_DOPRI5)
    errs = []
    for h in (0.1, 0.05):
        k = np.zeros(7)
        for s in range(7):
            k[s] = 1.0 + h * (a[s, :s] @ k[:s])
        th = 0.5
        w = dense @ np.array([th, th ** 2, th ** 3, th ** 4])
        errs.append(abs(1.0 + h * (w @ k) - math.exp(th * h)))
    assert math.log2(errs[0] / errs[1]) == pytest.approx(5.0, abs=0.35)


def test_error_norm_weighs_angles_on_their_absolute_scale(params):
    """Spin, race and cage angles grow by 2 pi per turn (~700 rad in a 0.5 s drop). An angle error
    of one absolute tolerance must count the same at 0 rad and at 700 rad: with a tolerance relative
    to max|y| it counted 700x less (issue 13 item 8). A displacement keeps its relative part."""
    from amb_plant.integrate.stepper import error_norm
    from amb_plant.model.plant import ANGLE_STATES
    plant = Plant(params, "ddcb", seed=1, rtol=1e-6)
    angles = [L.SPIN_ANGLE, L.cb_index(0, L.CB_INNER_ANGLE), L.cb_index(1, L.CB_MID_ANGLE),
              L.cb_index(0, L.CB_CAGE_INNER), L.cb_index(1, L.CB_CAGE_OUTER)]
    assert set(angles) <= set(ANGLE_STATES)
    for i in angles:
        err = np.zeros(L.N_STATE)
        err[i] = plant.atol[i]
        y0 = np.zeros(L.N_STATE)
        turned = y0.copy()
        turned[i] = 700.0
        at_zero = error_norm(err, y0, y0, plant.rtol_vector, plant.atol)
        assert at_zero == pytest.approx(1 / math.sqrt(L.N_STATE), rel=1e-12)
        assert error_norm(err, turned, turned, plant.rtol_vector, plant.atol) == at_zero
    # a displacement of 10 clearances: its tolerance grows with it
    err = np.zeros(L.N_STATE)
    err[L.X] = plant.atol[L.X]
    far = np.zeros(L.N_STATE)
    far[L.X] = 10 * params.radial_clearance
    assert error_norm(err, far, far, plant.rtol_vector, plant.atol) == pytest.approx(
        error_norm(err, np.zeros(L.N_STATE), np.zeros(L.N_STATE), plant.rtol_vector, plant.atol) / 11)

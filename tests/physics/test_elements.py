"""Closed forms of the element laws: AMB stiffness (eqs. 2-5), Hertz (Hamrock-Brewe, eq. 18),
contact law (eq. 11), ball equilibrium (eqs. 18-20), Palmgren torques (eq. 21), parameters."""
import json
import math
from pathlib import Path

import numpy as np
import pytest

from amb_plant import ParameterError, load_parameters
from amb_plant.elements.amb import MagneticBearing, dynamic_stiffness, equivalent_stiffness_damping
from amb_plant.elements.hertz import ball_race_contact, bearing_layer, effective_modulus, series_constant
from amb_plant.elements.laws import (ball_load, ball_load_reference, cage_speeds, contact_normal_force,
                                     palmgren_torque)

#: k and c of eq. 4 computed with ROSS, outside this code (how: tests/physics/vectors/README.md).
VECTORS = Path(__file__).with_name("vectors") / "amb_equivalent_stiffness.json"


def test_amb_stiffness_closed_form(params):
    """k_x = mu0 A N^2 I0^2 / x0^3, k_i = mu0 A N^2 I0 / x0^2 with Table 1 and I0 = 1 A."""
    m = MagneticBearing.from_params(params)
    mu0, a, n, i0, x0 = 0.4e-6 * math.pi, 1.96e-4, 130, 1.0, 0.25e-3
    assert m.k_x == pytest.approx(mu0 * a * n ** 2 * i0 ** 2 / x0 ** 3, rel=1e-12)
    assert m.k_i == pytest.approx(mu0 * a * n ** 2 * i0 / x0 ** 2, rel=1e-12)
    assert m.k_x == pytest.approx(2.664e5, rel=1e-3)      # docs/model.md §3: 2.664e5 N/m
    assert m.k_i == pytest.approx(66.6, rel=1e-3)         # docs/model.md §3: 66.60 N/A
    assert m.bias_flux_density == pytest.approx(0.327, rel=1e-2)


def test_equivalent_stiffness_matches_ross_vectors(params):
    """Eq. 4 against the values computed independently with ROSS (tests/physics/vectors)."""
    ref = json.loads(VECTORS.read_text())
    m = MagneticBearing.from_params(params)
    assert m.k_x == pytest.approx(ref["kx_N_per_m"], rel=1e-6)
    assert m.k_i == pytest.approx(ref["ki_N_per_A"], rel=1e-5)
    f = np.array([p["f_hz"] for p in ref["points"]])
    k, c = equivalent_stiffness_damping(params, 2 * np.pi * f)
    np.testing.assert_allclose(k, [p["k_N_per_m"] for p in ref["points"]], rtol=1e-6)
    np.testing.assert_allclose(c, [p["c_Ns_per_m"] for p in ref["points"]], rtol=1e-6)
    kd = dynamic_stiffness(params, 2 * np.pi * f)
    np.testing.assert_allclose(kd, np.hypot(k, c * 2 * np.pi * f), rtol=1e-12)


def test_hertz_constants_against_hand_calculation():
    """61801 ball (D = 2.381 mm, d_p = 16.5 mm) on its inner race, f = 0.52, steel/steel.

    Hand calculation (Hamrock-Brewe), lengths in mm:
      1/R_x = 2/2.381 + 2/(16.5 - 2.381) = 0.839983 + 0.141653 = 0.981636 -> R_x = 1.018707
      1/R_y = 2/2.381 - 1/(0.52*2.381)    = 0.839983 - 0.807676 = 0.032307 -> R_y = 30.953
      R = 1/(0.981636 + 0.032307) = 0.986248;  R_y/R_x = 30.3846
      kappa = 1.0339 * 30.3846^0.636 = 9.0666;  Ecal = 1.0003 + 0.5968/30.3846 = 1.01994;
      Fcal = 1.5277 + 0.6023 ln 30.3846 = 3.58391
      E' = 2/((1-0.26^2)/290 + (1-0.3^2)/208) GPa = 2/(3.215172e-3 + 4.375e-3) = 263.499 GPa
      k = pi kappa E' sqrt(2 Ecal R/9) Fcal^-1.5 = 1.6539e10 N/m^1.5
    """
    e_prime = effective_modulus(290e9, 0.26, 208e9, 0.3)
    assert e_prime == pytest.approx(263.499e9, rel=1e-5)
    c = ball_race_contact(2.381e-3, 16.5e-3, 0.52, True, e_prime)
    assert c.r_x == pytest.approx(1.018707e-3, rel=1e-6)
    assert c.r_y == pytest.approx(30.953e-3, rel=1e-4)
    assert c.kappa == pytest.approx(9.0666, rel=1e-4)
    assert c.e_cal == pytest.approx(1.01994, rel=1e-5)
    assert c.f_cal == pytest.approx(3.58391, rel=1e-5)
    assert c.k == pytest.approx(1.6539e10, rel=1e-4)
    # the load-deflection law inverts Hamrock-Brewe's deflection formula
    for q in (1.0, 30.0, 300.0):
        assert c.load(c.deflection(q)) == pytest.approx(q, rel=1e-12)
    # outer race: 1/R_x = 2/D - 2/(d_p + D): a more conforming contact, lower stiffness
    co = ball_race_contact(2.381e-3, 16.5e-3, 0.53, False, e_prime)
    assert co.r_x == pytest.approx(1.0 / (2 / 2.381 - 2 / 18.881) * 1e-3, rel=1e-12)
    assert co.k < c.k


def test_series_ball_stiffness(params):
    """Eq. 18 with F_c = 0: delta = (Q/k_i)^(2/3) + (Q/k_o)^(2/3) is Q = K delta^1.5."""
    layer = bearing_layer(params, "inner_bearing")
    q = 50.0
    delta = (q / layer.k_inner) ** (2 / 3) + (q / layer.k_outer) ** (2 / 3)
    assert layer.k_series * delta ** 1.5 == pytest.approx(q, rel=1e-12)
    assert series_constant(2.0, 2.0) == pytest.approx(2.0 / 2 ** 1.5)


def test_ball_load_with_centrifugal_force_matches_bisection(params):
    layer = bearing_layer(params, "inner_bearing")
    ci, co = layer.k_inner ** (-2 / 3), layer.k_outer ** (-2 / 3)
    for fc in (0.0, 0.01, 0.13, 2.0):
        free = co * fc ** (2 / 3)
        for delta in (0.5 * free, 1.001 * free + 1e-12, 1e-7, 1e-6, 5e-6, 2e-5):
            q = ball_load(delta, ci, co, fc)
            ref = ball_load_reference(delta, layer.k_inner, layer.k_outer, fc)
            assert q == pytest.approx(ref, rel=1e-9, abs=1e-12)
            if delta <= free:
                assert q == 0.0           # pressed out by the centrifugal load alone


def test_contact_law_eq11():
    kc = 2.4e9
    d = 2e-6
    assert contact_normal_force(d, 0.0, kc, 0.12) == pytest.approx(kc * d ** (10 / 9), rel=1e-12)
    assert contact_normal_force(d, 0.1, kc, 0.12) == pytest.approx(kc * d ** (10 / 9) * 1.012, rel=1e-12)
    assert contact_normal_force(-1e-9, 1.0, kc, 0.12) == 0.0
    assert contact_normal_force(d, -1.0, kc, 120.0) == 0.0      # never pulls


def test_cage_speeds_eq20():
    w_ci, w_co = cage_speeds(100.0, 0.0, 2.0, 10.0, 3.0, 30.0)
    assert w_ci == pytest.approx(100.0 * 8.0 / 20.0)
    assert w_co == 0.0
    w_ci, w_co = cage_speeds(0.0, 50.0, 2.0, 10.0, 3.0, 30.0)
    assert w_ci == pytest.approx(50.0 * 12.0 / 20.0)
    assert w_co == pytest.approx(50.0 * 27.0 / 60.0)


def test_palmgren_torque_units():
    """Eq. 21 by hand in Palmgren's units (N mm, rpm, cSt, mm) for the 61801 at 6000 rpm, 40 N."""
    w = 6000 * math.pi / 30
    t = palmgren_torque(40.0, w, 16.5e-3, 1900.0, 3e-4, 1.0, 25.0, 0.5)
    load_nmm = 3e-4 * 16.5 * 20.0 * (20.0 / 1900.0) ** 0.55
    visc_nmm = 1e-7 * 1.0 * (25.0 * 6000) ** (2 / 3) * 16.5 ** 3
    assert t == pytest.approx((load_nmm + visc_nmm) * 1e-3, rel=1e-12)
    # below nu*n = 2000 the viscous torque is the constant 160e-7 f0 d_p^3
    slow = palmgren_torque(0.0, 10 * math.pi / 30, 16.5e-3, 1900.0, 3e-4, 1.0, 25.0, 0.5)
    assert slow == pytest.approx(160e-7 * 16.5 ** 3 * 1e-3, rel=1e-12)


def test_parameters_are_si_and_named(params):
    assert params.rotor.transverse_moi == pytest.approx(1.6e-2)
    assert params.rotor.spin_speed == pytest.approx(2 * math.pi * 200)
    assert params.radial_clearance == pytest.approx(125e-6)
    assert params.bearing_radial_clearance("inner_bearing") == pytest.approx(3e-6)
    assert params.cb.outer_bearing.ball_mass == pytest.approx(0.18e-3)
    assert params.materials.density == pytest.approx(7800.0)


@pytest.mark.parametrize("override, fragment", [
    ({"rotor.mass_kg": -2.0}, "rotor.mass_kg = -2.0 is out of range: accepted (0, inf] kg"),
    ({"contact.bore_radius_mm": 5.875}, "zero or negative clearance"),
    ({"simulation.method": "RK4"}, "choose one of DOPRI5, BS3"),
    ({"controller.Kp": float("nan")}, "controller.Kp = nan is out of range"),
    ({"amb.turns": "many"}, "amb.turns = 'many' has the wrong type"),
    ({"no.such_key": 1}, "unknown parameter 'no.such_key'"),
])
def test_bad_parameters_are_refused_with_a_clear_message(override, fragment):
    with pytest.raises(ParameterError) as err:
        load_parameters(overrides=override)
    assert fragment in str(err.value)

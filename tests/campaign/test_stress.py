"""Maximum Hertz contact stress of a single loaded ball (elements/hertz.py), against closed forms
computed here without the code under test: the Hamrock-Brewe simplified solution
p_max = 3Q / (2 pi a b), and the exact Hertz ellipse from the complete elliptic integrals."""
import math

import numpy as np
import pytest
from scipy.optimize import brentq
from scipy.special import ellipe, ellipk

from amb_plant.elements.hertz import ball_race_contact, bearing_layer, effective_modulus

# 61801 (Table 2) and 61805 balls, groove conformities of paper.yaml; steel ball on steel race
ROWS = {"61801": (2.381e-3, 16.5e-3), "61805": (3.5e-3, 31.0e-3)}
CONFORMITY = {True: 0.52, False: 0.53}
E_BALL, NU_BALL, E_RACE, NU_RACE = 290e9, 0.26, 208e9, 0.3


def _curvatures(d, dp, f, inner):
    """Principal relative radii R_x (rolling), R_y (transverse) of a ball in a groove, from the
    geometry (Harris & Kotzalas ch. 2): the race's rolling radius is (d_p -+ D)/2, the groove's
    radius f D, concave."""
    race = (dp - d) / 2 if inner else -(dp + d) / 2       # convex inner ring, concave outer ring
    rx = 1.0 / (2.0 / d + 1.0 / race)
    ry = 1.0 / (2.0 / d - 1.0 / (f * d))
    return rx, ry


def _e_prime():
    return 2.0 / ((1 - NU_BALL ** 2) / E_BALL + (1 - NU_RACE ** 2) / E_RACE)


def _hamrock_brewe_pmax(q, rx, ry):
    """Hamrock & Brewe (1983): kappa = 1.0339 (R_y/R_x)^0.636, Ecal = 1.0003 + 0.5968 R_x/R_y,
    a = (6 kappa^2 Ecal Q R / (pi E'))^(1/3), b = (6 Ecal Q R / (pi kappa E'))^(1/3)."""
    r = 1.0 / (1.0 / rx + 1.0 / ry)
    kappa = 1.0339 * (ry / rx) ** 0.636
    ecal = 1.0003 + 0.5968 * rx / ry
    a = (6 * kappa ** 2 * ecal * q * r / (math.pi * _e_prime())) ** (1 / 3)
    b = (6 * ecal * q * r / (math.pi * kappa * _e_prime())) ** (1 / 3)
    return 3 * q / (2 * math.pi * a * b), a, b


def _exact_hertz_pmax(q, rx, ry):
    """The exact Hertz ellipse: with k = a/b > 1 and e^2 = 1 - 1/k^2 the axes' ratio solves
    (k^2 E(e) - K(e)) / (K(e) - E(e)) = R_y / R_x (curvature ratio, Johnson, Contact Mechanics
    4.39), then b^3 = 6 E(e) Q R / (pi k E') and p_max = 3Q / (2 pi a b)."""
    ratio = ry / rx

    def g(k):
        m = 1.0 - 1.0 / k ** 2
        return (k ** 2 * ellipe(m) - ellipk(m)) / (ellipk(m) - ellipe(m)) - ratio
    k = brentq(g, 1.0 + 1e-9, 100.0, xtol=1e-14)
    m = 1.0 - 1.0 / k ** 2
    r = 1.0 / (1.0 / rx + 1.0 / ry)
    b = (6 * ellipe(m) * q * r / (math.pi * k * _e_prime())) ** (1 / 3)
    a = k * b
    return 3 * q / (2 * math.pi * a * b), a, b


@pytest.mark.parametrize("row", sorted(ROWS))
@pytest.mark.parametrize("inner", [True, False])
@pytest.mark.parametrize("load", [1.0, 25.0, 300.0])
def test_max_pressure_equals_the_hamrock_brewe_closed_form(row, inner, load):
    """Same formulas, written independently from the geometry: equal to rounding (1e-12)."""
    d, dp = ROWS[row]
    f = CONFORMITY[inner]
    contact = ball_race_contact(d, dp, f, inner, effective_modulus(E_BALL, NU_BALL, E_RACE, NU_RACE))
    rx, ry = _curvatures(d, dp, f, inner)
    p_ref, a_ref, b_ref = _hamrock_brewe_pmax(load, rx, ry)
    a, b = contact.semi_axes(load)
    assert a == pytest.approx(a_ref, rel=1e-12)
    assert b == pytest.approx(b_ref, rel=1e-12)
    assert contact.max_pressure(load) == pytest.approx(p_ref, rel=1e-12)


@pytest.mark.parametrize("row", sorted(ROWS))
@pytest.mark.parametrize("inner", [True, False])
def test_max_pressure_is_within_hamrock_brewe_accuracy_of_exact_hertz(row, inner):
    """Against the exact elliptic-integral solution. Hamrock-Brewe's curve fits are stated good
    to a few percent in kappa and ~1 % in Ecal; p_max goes as kappa^(-1/3) Ecal^(-2/3), and for
    these four contacts (R_y/R_x = 15-30) the difference is at most 0.5 %: tolerance 1 %. The
    exact axes must also carry the load, Q = (2/3) pi a b p_max."""
    d, dp = ROWS[row]
    f = CONFORMITY[inner]
    contact = ball_race_contact(d, dp, f, inner, effective_modulus(E_BALL, NU_BALL, E_RACE, NU_RACE))
    rx, ry = _curvatures(d, dp, f, inner)
    for load in (0.5, 20.0, 400.0):
        p_exact, a, b = _exact_hertz_pmax(load, rx, ry)
        assert (2.0 / 3.0) * math.pi * a * b * p_exact == pytest.approx(load, rel=1e-12)
        assert contact.max_pressure(load) == pytest.approx(p_exact, rel=0.01)


def test_pressure_grows_with_the_cube_root_of_the_load_and_vanishes_without_load(params):
    """Hertz: p_max ~ Q^(1/3) at fixed geometry (elementwise on arrays, zero at zero load)."""
    c = bearing_layer(params, "inner_bearing").inner_contact
    q = np.array([0.0, 1.0, 8.0, 27.0])
    p = c.max_pressure(q)
    assert p[0] == 0.0
    np.testing.assert_allclose(p[2:] / p[1], [2.0, 3.0], rtol=1e-12)

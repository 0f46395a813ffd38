"""The nonlinear magnet (amb.force_model: nonlinear): the differential pair linearises to eq. 2's
k_x and k_i, saturates toward A B_s^2 / mu0, the coil amplifier slews at V/L, and the default
(linear) plant is untouched."""
from __future__ import annotations

import math

import numpy as np
import pytest

from amb_control import static_control_current
from amb_params.magnet import current_gain, displacement_stiffness
from amb_plant import Plant
from amb_plant.elements.amb import CoilAmplifier, MagneticBearing, pair_force
from amb_plant.model import layout as L
from amb_plant.qualify import NONLINEAR_VARIANT


@pytest.fixture
def magnet(params):
    return MagneticBearing.from_params(params.with_overrides({"amb.force_model": "nonlinear"}))


def test_the_pair_linearises_to_eq2(params, magnet):
    """Central differences at x = 0, i = 0 (steps 1e-9 m, 1e-6 A: truncation ~ (h/x0)^2 = 1e-11)
    against magnet.py's closed forms k_x = mu0 A N^2 I0^2/x0^3, k_i = mu0 A N^2 I0/x0^2."""
    f = magnet.nonlinear_force
    hx, hi = 1e-9, 1e-6
    assert magnet.nonlinear_force(0.0, 0.0) == 0.0
    assert (f(hx, 0) - f(-hx, 0)) / (2 * hx) == pytest.approx(displacement_stiffness(params.amb), rel=1e-7)
    assert (f(0, hi) - f(0, -hi)) / (2 * hi) == pytest.approx(current_gain(params.amb), rel=1e-7)


def test_the_pair_against_its_closed_form_and_the_linear_law(params, magnet):
    k = params.amb.mu0 * params.amb.pole_area * params.amb.turns ** 2 / 4
    i0, x0 = params.amb.bias_current, params.amb.air_gap
    x, i = 60e-6, 0.5
    assert magnet.nonlinear_force(x, i) == pytest.approx(k * ((i0 + i) ** 2 / (x0 - x) ** 2
                                                              - (i0 - i) ** 2 / (x0 + x) ** 2), rel=1e-12)
    # centred, the pair is exactly linear in the current (4 k I0 i / x0^2): the weight's pre-load is the same
    assert magnet.nonlinear_force(0.0, 0.111) == pytest.approx(current_gain(params.amb) * 0.111, rel=1e-12)
    # the coil current never reverses: at i = -2 I0 only the opposite coil pulls (with 3 I0)
    assert magnet.nonlinear_force(0.0, -2 * i0) == pytest.approx(-k * 9 * i0 ** 2 / x0 ** 2, rel=1e-12)


def test_flux_saturation_caps_the_force_at_a_bs2_over_mu0(params):
    m = MagneticBearing.from_params(params.with_overrides({"amb.force_model": "nonlinear",
                                                           "amb.saturation_flux_density_T": 0.8}))
    a, mu0 = params.amb.pole_area, params.amb.mu0
    # a huge current through one coil: B -> B_s, F -> A B_s^2 / mu0 (one magnet of two poles)
    assert m.nonlinear_force(0.0, 1e3) == pytest.approx(a * 0.8 ** 2 / mu0, rel=1e-6)
    # below the knee the curve is under the straight line, never above it: the force is lower
    assert m.nonlinear_force(50e-6, 0.0) < MagneticBearing.from_params(
        params.with_overrides({"amb.force_model": "nonlinear"})).nonlinear_force(50e-6, 0.0)
    assert m.bias_flux_density == pytest.approx(0.3267, rel=1e-3)


def test_with_saturation_on_the_operating_point_gains_stay_eq2s(params):
    """The comparison magnet of amb-qualify (B_s = 1.2 T, the knee exponent of paper.yaml): at the
    0.33 T bias point the central differences of the force law give k_x and k_i within 1 % of
    eq. 2's closed forms, and the weight's pre-load current carries the weight (the old tanh law
    gave both 9.3 % low, 6.7 N of 7.4 N). Steps 1e-8 m, 1e-5 A: truncation ~ (h/x0)^2 = 2e-9. The
    knee is still there: at 1.5 T one coil's force is 62 % of the unsaturated one."""
    p = params.with_overrides(NONLINEAR_VARIANT)
    assert p.amb.saturation_knee_exponent >= 6
    m = MagneticBearing.from_params(p)
    f = m.nonlinear_force
    hx, hi = 1e-8, 1e-5
    assert (f(hx, 0) - f(-hx, 0)) / (2 * hx) == pytest.approx(displacement_stiffness(p.amb), rel=0.01)
    assert (f(0, hi) - f(0, -hi)) / (2 * hi) == pytest.approx(current_gain(p.amb), rel=0.01)
    i_w = static_control_current(p)
    for axis in range(4):
        assert f(0.0, i_w[axis]) == pytest.approx(current_gain(p.amb) * i_w[axis], rel=0.01)
    unsaturated = MagneticBearing.from_params(params.with_overrides({"amb.force_model": "nonlinear"}))
    i_15 = p.amb.bias_current * (1.5 / m.bias_flux_density - 1.0)    # one coil at 1.5 T: I0 + i = I0 1.5 T / B0
    assert f(0.0, i_15) < 0.7 * unsaturated.nonlinear_force(0.0, i_15)


def test_coil_inductance_and_the_voltage_limited_slew(params):
    """L = mu0 N^2 A / (2 x0) = 8.33 mH; a 1 A step with V = 48 V, R = 1 ohm ramps the rising
    coil (I0 + i, at 1 A) at (48 - 1 x 1) / L per second: after one 10 us sample 56.4 mA, held
    at the ramp's mean (half of it)."""
    m = MagneticBearing.from_params(params.with_overrides({"amb.amplifier_voltage_limit_V": 48.0}))
    l0 = m.inductance(params.amb.air_gap)
    assert l0 == pytest.approx(params.amb.mu0 * 130 ** 2 * 1.96e-4 / (2 * 0.25e-3))
    assert l0 == pytest.approx(8.33e-3, rel=1e-3)
    amp = CoilAmplifier(m, 1e-5)
    held = amp.drive([1.0, 0.0, 0.0, 0.0], np.zeros(4))
    step = 47.0 / l0 * 1e-5
    assert amp.current[0] == pytest.approx(step, rel=1e-12)
    assert held[0] == pytest.approx(step / 2, rel=1e-12)
    n = 1
    while amp.current[0] < 1.0 - 1e-12 and n < 10000:
        amp.drive([1.0, 0.0, 0.0, 0.0], np.zeros(4))
        n += 1
    # the rate falls as the rising coil's current and R I grow: between the bounds of its two ends
    assert 1.0 / (47.0 / l0) / 1e-5 <= n <= 1.0 / (46.0 / l0) / 1e-5 + 2
    ideal = CoilAmplifier(MagneticBearing.from_params(params), 1e-5)
    assert not ideal.active and list(ideal.drive([1.0, 0.0, 0.0, 0.0], np.zeros(4))) == [1.0, 0.0, 0.0, 0.0]


def test_the_default_plant_is_the_linear_one_bit_for_bit(params):
    """paper.yaml's default force_model is linear: the compiled model gives eq. 2 exactly, and the
    nonlinear model differs from it by the pair's curvature only (O(x/x0) relative)."""
    assert params.amb.force_model == "linear"
    plant = Plant(params, "ddcb", seed=0)
    plant.y[L.X], plant.y[L.TILT_Y] = 20e-6, 1e-4
    plant.set_input([0.2, 0.0, -0.1, 0.0], np.ones(4))
    aux = plant.outputs()
    la = params.rotor.amb_offset
    xa1 = 20e-6 - la * 1e-4
    kx, ki = displacement_stiffness(params.amb), current_gain(params.amb)
    assert aux[L.AUX_AMB_FORCE] == kx * xa1 + ki * 0.2
    nl = Plant(params.with_overrides({"amb.force_model": "nonlinear"}), "ddcb", seed=0)
    nl.set_state(plant.y)
    nl.set_input([0.2, 0.0, -0.1, 0.0], np.ones(4))
    f_nl = nl.outputs()[L.AUX_AMB_FORCE]
    assert f_nl == pytest.approx(pair_force(xa1, 0.2, 1.0, 0.25e-3, nl.p[L.P_AMB_PAIR_CONSTANT], 0.0,
                                            nl.p[L.P_AMB_FLUX_PER_AMPERE_TURN]), rel=1e-12)
    assert f_nl != aux[L.AUX_AMB_FORCE] and abs(f_nl / aux[L.AUX_AMB_FORCE] - 1) < 0.2
    assert math.isfinite(f_nl)

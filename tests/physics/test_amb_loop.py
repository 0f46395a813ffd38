"""The running AMB loop reproduces eq. 4.

The simulated closed loop (probes -> discrete PID at the controller rate -> amplifier -> ZOH ->
magnet force, eq. 2) is excited by the rotor's own unbalance at the spin frequency f; the
equivalent stiffness and damping are identified from the steady response as
k + j w c = -F_amb / x (complex amplitudes at w = 2 pi f, pure translation), and compared with
the closed form of eq. 4.
"""
import math

import numpy as np
import pytest

from amb_plant import Recorder, load_parameters
from amb_plant.elements.amb import equivalent_stiffness_damping
from amb_plant.model import layout as L
from amb_plant.scenario import levitate, prepare_levitated


def _harmonic(t, v, w):
    """Least-squares complex amplitude at w of v(t) = a + b t + Re(V e^{jwt})."""
    basis = np.column_stack([np.ones_like(t), t - t.mean(), np.cos(w * t), np.sin(w * t)])
    coef, *_ = np.linalg.lstsq(basis, v, rcond=None)
    return coef[2] - 1j * coef[3]


@pytest.mark.parametrize("f_hz", [50.0, 100.0, 200.0, 400.0])
def test_identified_stiffness_and_damping_match_eq4(f_hz):
    params = load_parameters(overrides={"rotor.spin_speed_hz": f_hz, "gravity.gx_m_s2": 0.0,
                                        "gravity.gy_m_s2": 0.0})
    plant, ctrl = prepare_levitated(params, "ddcb", seed=0)
    w = params.rotor.spin_speed
    settle = 0.06
    window = max(0.04, 4 / f_hz)
    levitate(plant, ctrl, settle)
    rec = Recorder(1.0 / 20000, plant.t)
    levitate(plant, ctrl, window, rec)
    t, y, aux = rec.arrays()
    assert np.all(np.hypot(y[:, L.X], y[:, L.Y]) < 0.2 * params.radial_clearance)   # levitated
    x = _harmonic(t, y[:, L.X], w)
    f_amb = _harmonic(t, 0.5 * (aux[:, L.AUX_AMB_FORCE + 0] + aux[:, L.AUX_AMB_FORCE + 2]), w)
    h = -f_amb / x
    k_ref, c_ref = equivalent_stiffness_damping(params, w)
    assert h.real == pytest.approx(float(k_ref), rel=0.05)
    assert h.imag / w == pytest.approx(float(c_ref), rel=0.05)
    # the y axis sees the same loop (unbalance rotates): same identification within 1 %
    yy = _harmonic(t, y[:, L.Y], w)
    f_y = _harmonic(t, 0.5 * (aux[:, L.AUX_AMB_FORCE + 1] + aux[:, L.AUX_AMB_FORCE + 3]), w)
    assert (-f_y / yy) == pytest.approx(h, rel=0.01)


def test_levitated_whirl_is_the_unbalance_response(params):
    """At 200 Hz the steady orbit is the synchronous response of the rotor on two AMBs of eq. 4:
    |x| = m e w^2 / |2 (k + j w c) - m w^2| (translation; the rotor is symmetric)."""
    plant, ctrl = prepare_levitated(params, "ddcb", seed=1)
    levitate(plant, ctrl, 0.06)
    rec = Recorder(1.0 / 20000, plant.t)
    levitate(plant, ctrl, 0.02, rec)
    t, y, aux = rec.arrays()
    w = params.rotor.spin_speed
    k, c = equivalent_stiffness_damping(params, w)
    m, e = params.rotor.mass, params.rotor.unbalance_eccentricity
    expected = m * e * w ** 2 / abs(2 * (k + 1j * w * c) - m * w ** 2)
    radius = np.hypot(y[:, L.X] - y[:, L.X].mean(), y[:, L.Y] - y[:, L.Y].mean())
    assert radius.mean() == pytest.approx(float(expected), rel=0.05)
    assert math.isclose(expected, 12e-6, rel_tol=0.1)   # about 12 um, a tenth of the clearance

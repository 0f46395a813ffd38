"""The measured ISO 14839-3 sensitivity of the embedded loop against the test's own analytic model.

The oracle (``_analytic``) is the linear loop written from the paper with scipy only: rigid rotor
with gyroscopics at 200 Hz, probes at -+l_s, magnets at -+l_a, the paper's PID (Tustin), the
zero-order hold. amb-qualify measures G_s = V'/E with a multisine at the probe injection point of
x1 (the other loops closed) on the running plant (full model: catcher bearings, unbalance,
gravity; the rotor never touches them). Tolerances: the issue's 0.5 dB / 5 deg / 2 % on the peak;
what remains is the integration error (rtol 1e-6) and the slow integrator mode (-5.6 1/s, 0.2 s)
not settled after one period, seen at the lowest lines (0.02 dB / 0.4 deg at 50 Hz when measured).
Lines every 20 Hz from 20 Hz to 5.1 kHz (one 50 ms settling period + one measured: 10k samples).
"""
from __future__ import annotations

import math

import numpy as np
import pytest

import _analytic as A
from amb_control.lti import design_from_mapping
from amb_plant import load_parameters
from amb_plant import qualify as Q
from amb_plant.qualify import QualifyOptions, qualify, sensitivity_zone

FAST = dict(channels=("x1",), f_min_hz=20.0, f_max_hz=5100.0, resolution_hz=20.0, settle_periods=1, periods=1,
            levitate_s=0.03, orbit_s=0.005, liftoff=False, restore=False)


def _pid_file(params, kd=None):
    num, den = A.pid_tf(params.controller, kd)
    return design_from_mapping({"type": "transfer_function", "domain": "s", "discretisation": "tustin",
                                "num": num, "den": den}, 1.0 / params.controller.sample_rate)


@pytest.fixture(scope="module")
def paper():
    params = load_parameters()
    return params, qualify(params, None, QualifyOptions(**FAST))


def test_measured_sensitivity_of_the_paper_pid_equals_the_analytic_model(paper):
    params, result = paper
    ch = result.sensitivity["x1"]
    assert ch.stable, ch.reason
    assert ch.f_hz[0] == pytest.approx(20.0) and ch.f_hz[-1] >= 5000.0
    assert np.sum(np.isclose(np.mod(ch.f_hz, 200.0), 0.0)) == 25, "the running speed's harmonics are measured too"
    expected = A.sensitivity(params, ch.f_hz)[:, 0]
    db = 20 * np.log10(np.abs(ch.g_s) / np.abs(expected))
    deg = np.degrees(np.angle(ch.g_s / expected))
    assert np.max(np.abs(db)) < 0.5, f"worst {np.max(np.abs(db)):.3f} dB at {ch.f_hz[np.argmax(np.abs(db))]:g} Hz"
    assert np.max(np.abs(deg)) < 5.0, f"worst {np.max(np.abs(deg)):.3f} deg"
    peak, f_peak = A.peak(params)
    assert ch.peak == pytest.approx(peak, rel=0.02)
    assert abs(ch.peak_hz - f_peak) <= 20.0
    assert ch.zone == sensitivity_zone(peak) == "A"
    # G_o and G_c from the same measurement: G_s = 1/(1 + G_o), G_c = 1 - G_s
    np.testing.assert_allclose(1.0 / (1.0 + ch.g_o), ch.g_s, rtol=1e-9)
    # the excitation obeyed the amplitude rule: the orbit stayed inside zone A (0.3 c_min)
    assert ch.max_radius_m < 0.3 * params.radial_clearance


def test_a_transfer_function_equal_to_the_pid_gives_the_same_sensitivity(paper):
    """The file law is the Tustin map of the same G_c, so the loop is the same: the peak within 1 %
    (the issue), and in fact every line within 1e-4 (rounding and the first sample's derivative
    memory, which the built-in PID primes and the file law does not)."""
    params, pid = paper
    tf = qualify(params, _pid_file(params), QualifyOptions(**FAST))
    a, b = pid.sensitivity["x1"], tf.sensitivity["x1"]
    assert b.stable
    assert b.peak == pytest.approx(a.peak, rel=0.01)
    np.testing.assert_allclose(b.g_s, a.g_s, rtol=1e-4)


def test_degraded_derivative_gain_moves_the_zone_as_the_analytic_model_says():
    """Kd = 0.6 ms (from 1.4 ms): the analytic peak rises to 3.5 at 160 Hz, zone B."""
    params = load_parameters(overrides={"controller.Kd_s": 6e-4})
    peak, _ = A.peak(params)
    assert sensitivity_zone(peak) == "B"
    opts = QualifyOptions(**{**FAST, "f_max_hz": 1000.0})
    ch = qualify(params, None, opts).sensitivity["x1"]
    assert ch.stable
    assert ch.zone == "B"
    assert ch.peak == pytest.approx(peak, rel=0.02)


def test_an_unstable_loop_is_reported_unstable_zone_d_without_hanging():
    """Kp = 0.3 (from 2.3): the loop stiffness G_probe G_a k_i Kp = 1.6e5 N/m is below the magnets'
    negative stiffness k_x = 2.66e5 N/m, the analytic closed loop has a real pole outside the unit
    circle, the rotor falls off the centre in ~15 ms. qualify stops when the orbit passes 0.5 c_min
    or the rotor is caught, and grades every axis D, after a fraction of the planned samples."""
    params = load_parameters(overrides={"controller.Kp": 0.3})
    assert not A.closed_loop_stable(params)
    r = qualify(params, None, QualifyOptions(**{**FAST, "channels": ("x1", "y1")}))
    assert r.zone == "D" and r.orbit["zone"] == "D"
    for axis in ("x1", "y1"):
        j = r.sensitivity[axis].as_json()
        assert j["zone"] == "D" and j["stable"] is False and j["peak"] is None
        assert "caught" in j["reason"] or "orbit radius passed" in j["reason"], j["reason"]
    assert r.samples < 0.03 * params.controller.sample_rate, "stopped early, not after the whole run"


def _continuous_peak(params, axis=0):
    """(max |G_s| of one axis, its frequency) of the analytic loop: a fine log grid (0.02 % steps),
    not the measured lines."""
    f = np.geomspace(20.0, 5000.0, 30000)
    g = np.abs(A.sensitivity(params, f)[:, axis])
    i = int(np.argmax(g))
    return float(g[i]), float(f[i])


#: the default line spacing (10 Hz), one settling and one measured period, lines up to 1 kHz
PEAK = dict(FAST, f_min_hz=10.0, f_max_hz=1000.0, resolution_hz=10.0)


def test_a_peak_between_lines_is_found_by_the_zoom():
    """Kd = 0.37 ms: the analytic loop's continuous peak is 5.06 at 152.7 Hz (zone D); the 10 Hz
    grid's largest line (150 Hz) is 0.75 % lower (measured: 4.997, zone C, before the zoom). The
    zoomed multisine must bring the peak within 1 % and 2 Hz of the continuous one, and grade it D."""
    params = load_parameters(overrides={"controller.Kd_s": 3.7e-4})
    peak, f_peak = _continuous_peak(params)
    ch = qualify(params, None, QualifyOptions(**PEAK)).sensitivity["x1"]
    assert ch.stable, ch.reason
    assert ch.resolution_hz == pytest.approx(10.0) and ch.zoom_f_hz.size == 5
    assert np.max(np.abs(ch.g_s)) < 5.0 < peak, "the grid alone grades it C (else the test proves nothing)"
    assert ch.peak == pytest.approx(peak, rel=0.01)
    assert abs(ch.peak_hz - f_peak) <= 2.0
    assert ch.zone == sensitivity_zone(peak) == "D"
    assert ch.harmonic is None
    j = ch.as_json()
    assert j["resolution_hz"] == pytest.approx(10.0) and j["peak_resolution_hz"] > 0
    assert j["peak_next_to_harmonic"] is None


def test_a_peak_at_the_running_speed_is_measured_and_flagged():
    """Running speed 153 Hz, on the peak of the Kd = 0.37 ms loop (unbalance 2 um so the orbit
    stays small): before, the harmonics' lines were left out and the peak reported was 4.70 at
    173 Hz (zone C). The unbalance response, measured without excitation, is subtracted, so the
    line at 153 Hz is measured like any other (within 0.5 dB / 5 deg of the analytic loop), the
    peak is within 1 % and 2 Hz of the continuous one, zone D, and flagged next to the 1x harmonic."""
    params = load_parameters(overrides={"controller.Kd_s": 3.7e-4, "rotor.spin_speed_hz": 153.0,
                                        "rotor.unbalance_eccentricity_mm": 0.002})
    peak, f_peak = _continuous_peak(params)
    ch = qualify(params, None, QualifyOptions(**PEAK)).sensitivity["x1"]
    assert ch.stable, ch.reason
    on_speed = np.flatnonzero(np.isclose(ch.f_hz, 153.0))
    assert on_speed.size == 1, "the running speed is a measured line"
    expected = A.sensitivity(params, ch.f_hz)[:, 0]
    assert abs(20 * np.log10(abs(ch.g_s[on_speed[0]] / expected[on_speed[0]]))) < 0.5
    assert abs(np.degrees(np.angle(ch.g_s[on_speed[0]] / expected[on_speed[0]]))) < 5.0
    assert ch.peak == pytest.approx(peak, rel=0.01)
    assert abs(ch.peak_hz - f_peak) <= 2.0
    assert ch.zone == "D"
    assert ch.harmonic == 1 and ch.as_json()["peak_next_to_harmonic"] == 1
    assert "NEXT TO THE RUNNING SPEED's 1x harmonic" in ch.describe_peak()


def test_the_default_run_of_the_paper_pid_finds_the_continuous_peak_and_the_low_lines():
    """The default options (lines every 10 Hz from 10 Hz to 5.1 kHz, one settling and two measured
    periods, the amplitude rule's excitation), axis x1. The rule's amplitude (0.085 V) drove the
    coil command into the law's 1 A clip: the clipped loop's intermodulation sat on every line, the
    180 Hz line read 1.729, 2.4 % above the analytic 1.688, the 10 Hz line 14 % off. Now the run is
    repeated at half the amplitude (noted), and the peak is within 1 % and 2 Hz of the analytic
    loop's continuous maximum (a fine search, not the lines), the 10 Hz line within the 0.4 deg the
    documentation states, the repeatability below the limit the settling note uses."""
    params = load_parameters()
    peak, f_peak = _continuous_peak(params)
    ch = qualify(params, None, QualifyOptions(channels=("x1",), liftoff=False, restore=False)).sensitivity["x1"]
    assert ch.stable, ch.reason
    assert ch.resolution_hz == pytest.approx(10.0) and ch.f_hz[-1] >= 5000.0
    assert "halved" in ch.note, ch.note
    assert ch.peak == pytest.approx(peak, rel=0.01)
    assert abs(ch.peak_hz - f_peak) <= 2.0
    expected = A.sensitivity(params, ch.f_hz[:1])[0, 0]
    assert ch.f_hz[0] == pytest.approx(10.0)
    assert abs(np.degrees(np.angle(ch.g_s[0] / expected))) < 0.4
    assert abs(abs(ch.g_s[0]) / abs(expected) - 1) < 0.01
    assert ch.repeatability < Q.REPEATABILITY_LIMIT
    assert "settling" not in ch.note

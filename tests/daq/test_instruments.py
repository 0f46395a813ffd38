"""Instrument models against closed forms."""
import math

import numpy as np
import pytest

from amb_daq.instruments import NI9215, EdgeSpeedEstimator, IRThermometer, ProbeConversion, StripeSensor
from amb_daq.params import InstrumentParameterError, load_instruments


def test_probe_volts_and_displacement_are_inverse(params):
    from amb_plant.sensors import EddyCurrentProbes
    probes = EddyCurrentProbes.from_params(params, 2e-5)
    conv = ProbeConversion(params)
    x = np.linspace(-125e-6, 125e-6, 101)
    v = probes.ideal_voltage(x)
    assert v[50] == pytest.approx(2.5)                       # centred rotor: 2.5 V
    assert np.diff(v) / np.diff(x) == pytest.approx(20e3)     # 20 V/mm
    assert conv.displacement(v) == pytest.approx(x, abs=1e-15)


def test_cb_plane_extrapolation_of_a_rigid_rotor(params):
    conv = ProbeConversion(params)
    ls, lb = params.rotor.sensor_offset, params.rotor.cb_offset
    x0, tilt = 10e-6, 2e-4        # x(z) = x0 + tilt z
    xl, yl, xr, yr = conv.at_cb_planes(x0 - tilt * ls, 0.0, x0 + tilt * ls, 0.0)
    assert xl == pytest.approx(x0 - tilt * lb)
    assert xr == pytest.approx(x0 + tilt * lb)


def test_ni9215_quantisation_and_clipping():
    adc = NI9215(10.0, 16)
    lsb = 20.0 / 65536
    assert adc.lsb == pytest.approx(lsb)
    v = np.random.default_rng(3).uniform(-9.99, 9.99, 10000)
    q = adc.sample(v)
    assert np.max(np.abs(q - v)) <= lsb / 2 + 1e-12
    assert np.allclose(q / lsb, np.round(q / lsb))            # on the code grid
    assert adc.sample([12.0, -12.0, 10.0, -10.0]) == pytest.approx([10 - lsb, -10.0, 10 - lsb, -10.0])
    assert adc.codes([1e3, -1e3]) == pytest.approx([32767, -32768])


def _run_estimator(theta, fs, n_stripes, t_end, update=1000.0, window=5e-3):
    est = EdgeSpeedEstimator(n_stripes, fs, update, window, 0.1, 2.5)
    sensor = StripeSensor(n_stripes, 0.5, 5.0)
    adc = NI9215(10.0, 16)
    k = np.arange(0, int(t_end * fs) + 1)
    t = k / fs
    volts = adc.sample(sensor.voltage(theta(t)))
    times, speeds = [], []
    for a in range(0, t.size, 337):                  # arbitrary block sizes
        tu, w = est.feed(t[a:a + 337], volts[a:a + 337])
        times += list(tu)
        speeds += list(w)
    return est, np.array(times), np.array(speeds)


def _selected(det, t_u, window=5e-3):
    """Indices of the edges the estimator uses at t_u: those in the window, else the last two."""
    sel = np.flatnonzero((det > t_u - window) & (det <= t_u + 1e-12))
    if sel.size >= 2:
        return sel
    seen = np.flatnonzero(det <= t_u + 1e-12)
    return seen[-2:] if seen.size >= 2 else None


def _true_edges(theta_inv, n_stripes, t_end, theta_end):
    ks = np.arange(1, int(theta_end * n_stripes / (2 * math.pi)) + 1)
    return np.array([theta_inv(2 * math.pi * k / n_stripes) for k in ks])


def _checked_within_bound(est, update_times, estimates, edges, fs, mean_speed):
    """Check every estimate against the exact mean speed between the true edges it used (edges
    detected at the first sample after them), within the estimator's quantisation bound.
    Returns how many estimates were checked."""
    det = np.ceil(edges * fs - 1e-9) / fs
    checked = 0
    for t_u, w_u in zip(update_times, estimates):
        sel = _selected(det, t_u)
        if sel is None:
            continue
        t_first, t_last = edges[sel[0]], edges[sel[-1]]
        w_ref = mean_speed(t_first, t_last)
        assert abs(w_u - w_ref) <= est.quantisation_bound(w_ref, t_last - t_first) + 1e-9
        checked += 1
    return checked


@pytest.mark.parametrize("omega", [50.0, 400.0, 1256.6])
def test_stripe_speed_of_a_constant_speed_within_quantisation(omega):
    fs, n = 50e3, 8
    est, tu, w = _run_estimator(lambda t: omega * t, fs, n, 0.1)
    edges = _true_edges(lambda th: th / omega, n, 0.1, omega * 0.1)
    assert _checked_within_bound(est, tu, w, edges, fs, lambda t_first, t_last: omega) > 50


def test_stripe_speed_of_a_ramp_within_quantisation():
    fs, n = 50e3, 8
    w0, alpha = 100.0, 8000.0                    # rad/s, rad/s^2 (0.1 s: 100 -> 900 rad/s)

    def theta(t):
        return w0 * t + 0.5 * alpha * t * t

    def theta_inv(th):
        return (-w0 + math.sqrt(w0 * w0 + 2 * alpha * th)) / alpha
    est, tu, w = _run_estimator(theta, fs, n, 0.1)
    edges = _true_edges(theta_inv, n, 0.1, theta(0.1))
    # exact mean speed of a linear ramp between the first and last edge used
    assert _checked_within_bound(est, tu, w, edges, fs,
                                 lambda t_first, t_last: w0 + alpha * 0.5 * (t_first + t_last)) > 50


def test_stripe_speed_reads_zero_after_timeout_and_decays_when_edges_are_late():
    fs = 50e3
    est = EdgeSpeedEstimator(8, fs, 1000.0, 5e-3, 0.1, 2.5)
    sensor = StripeSensor(8)
    t = np.arange(0, int(0.05 * fs)) / fs
    est.feed(t, sensor.voltage(500.0 * t))                # turning
    t2 = np.arange(int(0.05 * fs), int(0.3 * fs)) / fs
    theta_stop = 500.0 * 0.05
    tu, w = est.feed(t2, sensor.voltage(np.full(t2.size, theta_stop)))  # stopped dead
    assert np.all(np.diff(w[(tu > 0.052) & (tu < 0.15)]) <= 1e-9)       # non-increasing
    assert np.all(w[tu > 0.16] == 0.0)


def test_ir_first_order_step_response():
    fs = 50e3
    tau, res = 0.1, 0.1
    ir = IRThermometer(0.95, 0.95, tau, res, 100.0, 0.0, 100.0, ambient=20.0)
    t = np.arange(0, int(0.6 * fs)) / fs
    s = int(0.1 * fs)
    T = np.where(np.arange(t.size) < s, 20.0, 60.0)
    volts, tu, reading = ir.feed(t, T, 1.0 / fs)
    n = np.round((tu - t[s]) * fs)
    closed = np.where(n <= 0, 20.0, 60.0 - 40.0 * np.exp(-np.maximum(n, 0) / fs / tau))
    assert np.max(np.abs(reading - closed)) <= res / 2 + 1e-9
    # 63 % at one time constant
    i = int(np.argmin(np.abs(tu - (t[s] + tau))))
    assert reading[i] == pytest.approx(20 + 40 * (1 - math.exp(-1)), abs=res)
    # the analog output maps 0..100 degC onto 0..10 V
    assert ir.temperature_from_volts(ir.volts(reading)) == pytest.approx(reading)


def test_ir_emissivity_error_closed_form():
    ir = IRThermometer(0.5, 0.95, 0.0, 0.0, 1000.0, 0.0, 500.0, ambient=20.0)
    T = 120.0
    K = 273.15
    expected = ((20 + K) ** 4 + 0.5 / 0.95 * ((T + K) ** 4 - (20 + K) ** 4)) ** 0.25 - K
    assert ir.apparent(T) == pytest.approx(expected)
    assert IRThermometer(0.9, 0.9, 0.0, 0.0, 1e3, 0, 500).apparent(T) == pytest.approx(T)


def test_instrument_parameter_errors_name_key_value_and_range():
    with pytest.raises(InstrumentParameterError) as e:
        load_instruments(overrides={"daq.ni9215.sample_rate_hz": 200000.0})
    msg = str(e.value)
    assert "daq.ni9215.sample_rate_hz" in msg and "200000.0" in msg and "(0, 100000] Hz" in msg
    with pytest.raises(InstrumentParameterError, match="stripes_rotor = 2.5 must be a whole number"):
        load_instruments(overrides={"stripe_sensors.stripes_rotor": 2.5})
    with pytest.raises(InstrumentParameterError, match="threshold_V"):
        load_instruments(overrides={"stripe_sensors.threshold_V": 6.0})

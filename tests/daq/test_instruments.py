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
    """Indices of the edges the estimator uses at t_u: those in the window, else the last two
    (and the one before them, for the slope); ``(indices, windowed)``."""
    sel = np.flatnonzero((det > t_u - window) & (det <= t_u + 1e-12))
    if sel.size >= 2:
        return sel, True
    seen = np.flatnonzero(det <= t_u + 1e-12)
    return (seen[-3:] if seen.size >= 3 else None), False


def _true_edges(theta_inv, n_stripes, t_end, theta_end):
    ks = np.arange(1, int(theta_end * n_stripes / (2 * math.pi)) + 1)
    return np.array([theta_inv(2 * math.pi * k / n_stripes) for k in ks])


def _checked_within_bound(est, update_times, estimates, edges, fs, mean_speed, speed=None, accel=0.0):
    """Check every estimate against the exact speed, within the estimator's quantisation bound
    (edges detected at the first sample after them). In the window: the exact mean speed between
    the true edges it used. From the last pitches (fewer than two edges in the window): the
    speed at t_u, ``speed(t_u)`` - for a constant acceleration the last pitch mean carried with
    the slope of the last two is exact - within the bound b_k of the last mean, plus the slope's
    error (b_k + b_k-1) / (m_k - m_k-1) times the distance (t_u - m_k) it is carried, plus the
    shift of the midpoints by up to one sample (|accel| / fs). Returns how many were checked."""
    det = np.ceil(edges * fs - 1e-9) / fs
    checked = 0
    for t_u, w_u in zip(update_times, estimates):
        sel, windowed = _selected(det, t_u)
        if sel is None:
            continue
        if windowed:
            t_first, t_last = edges[sel[0]], edges[sel[-1]]
            w_ref = mean_speed(t_first, t_last)
            bound = est.quantisation_bound(w_ref, t_last - t_first)
        else:
            e0, e1, e2 = edges[sel]
            w_ref = speed(t_u)
            b1 = est.quantisation_bound(mean_speed(e0, e1), e1 - e0)
            b2 = est.quantisation_bound(mean_speed(e1, e2), e2 - e1)
            m1, m2 = 0.5 * (e0 + e1), 0.5 * (e1 + e2)
            bound = b2 + (b1 + b2) * (t_u - m2) / (m2 - m1) + abs(accel) / fs
        assert abs(w_u - w_ref) <= bound + 1e-9, (t_u, w_u, w_ref, bound, windowed)
        checked += 1
    return checked


@pytest.mark.parametrize("omega", [50.0, 400.0, 1256.6])
def test_stripe_speed_of_a_constant_speed_within_quantisation(omega):
    fs, n = 50e3, 8
    est, tu, w = _run_estimator(lambda t: omega * t, fs, n, 0.1)
    edges = _true_edges(lambda th: th / omega, n, 0.1, omega * 0.1)
    assert _checked_within_bound(est, tu, w, edges, fs, lambda t_first, t_last: omega, lambda t: omega) > 50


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
    assert _checked_within_bound(est, tu, w, edges, fs, lambda t_first, t_last: w0 + alpha * 0.5 * (t_first + t_last),
                                 lambda t: w0 + alpha * t, alpha) > 50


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


def _quadrature_run(omega_of_t, theta, fs=100e3, n=8, t_end=0.06, partner=True):
    """Estimates of a shaft turning by ``theta(t)``, with or without the quadrature partner."""
    est = EdgeSpeedEstimator(n, fs, 1000.0, 5e-3, 0.1, 2.5)
    a, b = StripeSensor(n), StripeSensor(n, lag=0.25)
    t = np.arange(0, int(t_end * fs) + 1) / fs
    va, vb = a.voltage(theta(t)), b.voltage(theta(t))
    times, speeds = [], []
    for i in range(0, t.size, 413):
        tu, w = est.feed(t[i:i + 413], va[i:i + 413], vb[i:i + 413] if partner else None)
        times += list(tu)
        speeds += list(w)
    return est, np.array(times), np.array(speeds)


@pytest.mark.parametrize("omega", [-500.0, 500.0, -1256.6])
def test_quadrature_pair_gives_the_sign_of_the_speed(omega):
    """A shaft at constant omega: with the partner a quarter pitch behind, every estimate once two
    edges are in (t > 3 pitch times) is omega within the quantisation bound, sign included;
    without the partner it is |omega| (the magnitude docs/daq.md documents)."""
    pitch_time = 2 * math.pi / 8 / abs(omega)
    est, tu, w = _quadrature_run(None, lambda t: omega * t)
    m = tu > 3 * pitch_time
    assert m.sum() > 40
    assert np.all(np.abs(w[m] - omega) <= est.quantisation_bound(omega, 5e-3 - 2 * pitch_time) + 1e-9)
    est, tu, w = _quadrature_run(None, lambda t: omega * t, partner=False)
    assert np.all(np.abs(w[m] - abs(omega)) <= est.quantisation_bound(omega, 5e-3 - 2 * pitch_time) + 1e-9)


def test_quadrature_sign_follows_a_reversal():
    """+300 rad/s for 30 ms, then -300 rad/s: the sign flips with the first edge after the
    reversal, and the estimate is -300 once the window holds only edges of the new sense."""
    def theta(t):
        return np.where(t < 0.03, 300.0 * t, 9.0 - 300.0 * (t - 0.03))
    est, tu, w = _quadrature_run(None, theta, t_end=0.08)
    assert np.all(w[(tu > 0.01) & (tu < 0.03)] > 0)
    late = tu > 0.03 + 5e-3 + 3 * (2 * math.pi / 8 / 300.0)
    assert np.all(np.abs(w[late] + 300.0) <= est.quantisation_bound(300.0, 5e-3 - 2 * 2 * math.pi / 8 / 300.0))


def _truth_rows(t, **columns):
    from amb_plant.truth import COLUMN, TRUTH_COLUMNS
    rows = np.zeros((t.size, len(TRUTH_COLUMNS)))
    rows[:, COLUMN["t"]] = t
    for a in ("x1", "y1", "x2", "y2"):
        rows[:, COLUMN[f"probe_{a}_voltage"]] = 2.5
    for cb in ("left", "right"):
        rows[:, COLUMN[f"{cb}_inner_race_temperature"]] = 20.0
    for name, values in columns.items():
        rows[:, COLUMN[name]] = values
    return rows


def test_front_end_signs_speeds_from_its_quadrature_channels(params):
    """The paper's three sensors as quadrature pairs: a rotor turning backwards at 500 rad/s and
    a left inner race forwards at 300 rad/s read -500 and +300 on their joint names (edges over
    5 ms: within 2 % here); the intermediate race at rest has no estimate within the 50 ms (NaN:
    no edge yet, and the 100 ms timeout after which it would read 0 has not passed)."""
    from amb_daq.instruments import DaqFrontEnd
    inst = load_instruments(overrides={"stripe_sensors.on_both_catcher_bearings": False,
                                       "stripe_sensors.quadrature": True})
    front = DaqFrontEnd(params, inst)
    t = np.arange(0, 5001) * 1e-5
    out = [front.process(_truth_rows(t[i:i + 100], rotor_angle=-500.0 * t[i:i + 100],
                                     left_inner_race_angle=300.0 * t[i:i + 100]))
           for i in range(0, t.size, 100)]
    assert front.speed_names == ("rotor", "cb_left_inner_race", "cb_left_intermediate_race")
    tu = np.concatenate([o.speed_times for o in out])
    w = np.vstack([o.speeds for o in out])
    m = tu > 0.02
    assert w[m, 0] == pytest.approx(-500.0, rel=0.02)
    assert w[m, 1] == pytest.approx(300.0, rel=0.02)
    assert np.all(np.isnan(w[m, 2]))


def test_signal_path_parameters_are_checked():
    with pytest.raises(InstrumentParameterError) as e:
        load_instruments(overrides={"stripe_sensors.quadrature": True})
    msg = str(e.value)
    assert "daq.stripe_sensors.quadrature = true needs 16 NI-9215 channels" in msg and "have 12" in msg
    assert "on_both_catcher_bearings = false" in msg
    with pytest.raises(InstrumentParameterError, match="through_ni9215 = 'no' has the wrong type: accepted true | false"):
        load_instruments(overrides={"ir_thermometer.through_ni9215": "no"})
    with pytest.raises(InstrumentParameterError, match=r"duty_cycle = 0.2 .* accepted \(0.25, 0.75\)"):
        load_instruments(overrides={"stripe_sensors.on_both_catcher_bearings": False,
                                    "stripe_sensors.quadrature": True, "stripe_sensors.duty_cycle": 0.2})


def test_probe_chain_has_no_output_range(params):
    """Documented absence (README, daq_node/README.md): a journal 138 um towards a probe reads
    (125 - 138) um x 20 V/mm = -0.26 V, below eq. 1's 0 V floor; the NI-9215 passes it (its
    range is +-10 V) and the conversion returns the true displacement within one LSB."""
    from amb_plant.sensors import EddyCurrentProbes
    v = EddyCurrentProbes.from_params(params, 1e-5).ideal_voltage(-138e-6)
    assert v == pytest.approx(-0.26)
    q = NI9215(10.0, 16).sample(v)
    assert ProbeConversion(params).displacement(q) == pytest.approx(-138e-6, abs=(20 / 65536) / 20e3)


def test_stripe_speed_is_nan_without_an_estimate_not_zero():
    """Issue 19, item 8: a race at rest that starts turning at t0 = 50 ms (after more than the
    100 ms timeout at rest, so it reads 0 then) at a constant omega = 30 rad/s (an edge every
    pitch / omega = 26 ms, more than the 5 ms window): before the first edge of the session and
    the timeout it has no estimate (NaN); at rest after the timeout 0; from the first edge after
    the standstill until the third one NaN (the last pitch mean is carried to the update instant
    with the slope of the last two, which needs three edges), never 0; from then on omega within
    the quantisation bound (with that slope's error: see below)."""
    fs, n, omega, t0, rest = 50e3, 8, 30.0, 0.25, 0.1
    pitch_time = 2 * math.pi / n / omega
    phase = 0.3 * 2 * math.pi / n                    # at rest between two stripes' leading boundaries

    def theta(t):
        return phase + omega * np.maximum(t - t0, 0.0)
    est, tu, w = _run_estimator(theta, fs, n, t0 + 6 * pitch_time)
    assert np.all(np.isnan(w[tu <= rest]))
    assert np.all(w[(tu > rest + 1e-3) & (tu <= t0)] == 0.0)
    first = t0 + (2 * math.pi / n - phase) / omega                       # first edge after the start
    third = first + 2 * pitch_time
    assert np.all(w[(tu > t0) & (tu < first)] == 0.0), "still at the stopped reading before an edge"
    between = (tu > first + 1 / fs) & (tu < third)
    assert between.sum() > 10 and np.all(np.isnan(w[between]))
    after = tu > third + 1 / fs
    assert after.sum() > 50
    # the bound of a pitch mean b, and from the third edge on its slope's error 2 b / T carried at
    # most 1.5 T (half a pitch to the middle, under a pitch since the last edge): 4 b in all
    assert np.all(np.abs(w[after] - omega) <= 4 * est.quantisation_bound(omega, pitch_time) + 1e-9)

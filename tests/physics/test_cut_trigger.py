"""The power cut lands at the lowest point of the orbit, with probe noise, in every placement.

Oracle: the plant's own state (truth rows, or the state at each sample), never the relay's fit:
the reference point's projection on "down" is fitted by numpy least squares (constant + first
harmonic at the rotor's speed from the truth) over the revolution before the cut; "lowest point"
is the maximum of that fit. The barycentre is the geometric centre (mean of the two journal
centres = the rotor axis at z = 0) + e_r (cos theta_r, sin theta_r) with the truth's rotor angle.

Bounds (derived, 200 Hz, Ts = 10 us, N = 500 samples per revolution):

* the relay cuts at the first sample at/after its fitted lowest point: lag in [0, Ts), 0.72 deg;
* its fit on a 5 mV probe noise (0.25 um per channel, 0.18 um on the probe-centre projection)
  scatters in phase by sqrt(2/N) sigma / A = 0.9 mrad (A = 12.07 um): 3 sigma = 2.2 us;
* the barycentre's lead is the sampled loop's arg(k + j w c), which the simulated loop matches
  to 0.003 deg (test below): < 0.1 us;
* the oracle's own fit, on an orbit with the noise-driven rotor motion in it: < 1 us.
  So the lag after the oracle's lowest point is in [-Ts/2, 1.5 Ts] (5 us margin each side), and the
  projection at the cut is >= cos(1.5 w Ts) = 0.9998 of the fitted amplitude, less the
  non-synchronous rotor motion the noise drives (measured 0.25 % of A): we assert >= 0.995.
  Before the fix the HIL path cut at 0.20-0.77 of A with this noise (seeds 1-4).
"""
import math

import numpy as np
import pytest

from amb_control import PidGains, PowerRelay, SynchronousFit, mass_centre_lead
from amb_control.synchronous import RETUNE_FRACTION
from amb_plant import ParameterError, load_parameters
from amb_plant.model import layout as L
from amb_plant.scenario import prepare_levitated, run_drop
from amb_plant.sensors import EddyCurrentProbes
from amb_plant.truth import COLUMN
from controller_node.controller_core import ControllerCore

NOISE_MV = 5.0
RATIO_MIN = 0.995


def _down(params):
    g = np.array([params.gravity.gx, params.gravity.gy])
    return -g / np.linalg.norm(g)


def _at_cut(params, t, x, y, t_cut, omega):
    """(projection at the cut - mean) / amplitude, and the cut's lag (s) after the lowest point,
    of the orbit (x, y)(t) on "down", from a least-squares fit over the revolution before the cut."""
    period = 2 * math.pi / omega
    ts = 1.0 / params.controller.sample_rate
    d = _down(params)
    p = d[0] * x + d[1] * y
    m = (t > t_cut - period - 0.5 * ts) & (t < t_cut + 0.5 * ts)
    basis = np.column_stack([np.ones(m.sum()), np.cos(omega * t[m]), np.sin(omega * t[m])])
    (mean, a, b), *_ = np.linalg.lstsq(basis, p[m], rcond=None)
    amp = math.hypot(a, b)
    i = int(np.argmin(abs(t - t_cut)))
    assert abs(t[i] - t_cut) < 1e-9, "the oracle needs the state at the cut sample"
    lag = math.remainder(omega * t_cut - math.atan2(b, a), 2 * math.pi) / omega
    return (p[i] - mean) / amp, lag


def _truth_orbits(params, truth):
    """Geometric centre and barycentre at z = 0 from truth rows (journals, rotor angle)."""
    gx = 0.5 * (truth[:, COLUMN["left_journal_x"]] + truth[:, COLUMN["right_journal_x"]])
    gy = 0.5 * (truth[:, COLUMN["left_journal_y"]] + truth[:, COLUMN["right_journal_y"]])
    th = truth[:, COLUMN["rotor_angle"]]
    e = params.rotor.unbalance_eccentricity
    return (gx, gy), (gx + e * np.cos(th), gy + e * np.sin(th))


def _embedded(params, seed, catcher="ddcb"):
    """amb_plant.scenario.run_drop (amb-drop, sweeps): truth at every control sample."""
    period = 2 * math.pi / params.rotor.spin_speed
    r = run_drop(params, catcher, seed=seed, after_drop=2e-4, output_rate=params.controller.sample_rate,
                 pre_trigger=period + 5e-4)
    geo, bary = _truth_orbits(params, r.truth)
    omega = float(np.mean(r.truth[r.t < r.t_cut, COLUMN["rotor_speed"]]))
    return r.t_cut, r.t, geo, bary, omega


def _hil(params, seed, arm_at=None, spin=None):
    """ControllerCore as controller_node runs it in lockstep (and sim_node's embedded placement):
    the plant's probe volts of sample k (sim_node's probes, same seed) -> core.step(k, t, volts) ->
    the command held from t_k. Records the plant state at every sample of the last 6 ms."""
    plant, _ = prepare_levitated(params, "ddcb", seed=seed)
    if spin is not None:
        plant.set_spin_speed(spin)        # a rotor slower than the nominal speed (after a drop)
    ts = 1.0 / params.controller.sample_rate
    probes = EddyCurrentProbes.from_params(params, ts, np.random.default_rng(seed))
    core = ControllerCore(params)
    arm_at = params.simulation.levitation if arm_at is None else arm_at
    rows = []
    k = 0
    while True:
        t = k * ts
        if t >= arm_at and core.state == "energised":
            core.request_cut()
        volts = probes.sample(plant.sensor_displacements())
        current, zeta = core.step(k, t, volts)
        if t >= arm_at - 0.006:
            rows.append((t, plant.y[L.X], plant.y[L.Y], plant.y[L.SPIN_ANGLE], plant.y[L.SPIN_SPEED]))
        if core.cut_k is not None:
            break
        plant.set_input(current, zeta)
        plant.advance((k + 1) * ts)
        k += 1
    t, x, y, th, w = np.array(rows).T
    e = params.rotor.unbalance_eccentricity
    return core, k * ts, t, (x, y), (x + e * np.cos(th), y + e * np.sin(th)), float(w.mean())


@pytest.fixture(scope="module")
def noisy():
    return load_parameters(overrides={"probe.noise_rms_mV": NOISE_MV})


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_cut_with_probe_noise_is_at_the_lowest_point_in_both_placements(noisy, seed):
    """5 mV probe noise: the embedded drop and the HIL path cut at the probe centre's lowest
    point (bounds in the module docstring) - and at the same sample, since they see the same
    probe signal (same seed, same noise draws): before the fix run_drop fed the relay the ideal
    displacement and the HIL path the noisy one, and they cut up to 4 ms apart."""
    ts = 1.0 / noisy.controller.sample_rate
    t_cut, t, geo, _, omega = _embedded(noisy, seed)
    ratio, lag = _at_cut(noisy, t, *geo, t_cut, omega)
    assert ratio >= RATIO_MIN and -0.5 * ts <= lag <= 1.5 * ts, (ratio, lag)

    core, t_cut_hil, t, geo, _, omega = _hil(noisy, seed)
    ratio, lag = _at_cut(noisy, t, *geo, t_cut_hil, omega)
    assert ratio >= RATIO_MIN and -0.5 * ts <= lag <= 1.5 * ts, (ratio, lag)
    assert 0.0 <= core.relay.cut_lag < ts            # the relay's own statement of its latency
    assert round(t_cut_hil / ts) == round(t_cut / ts), "same signal, same cut sample"


@pytest.mark.parametrize("seed", [4])
def test_placements_cut_at_the_same_sample_without_noise(params, seed):
    t_cut, *_ = _embedded(params, seed)
    core, t_cut_hil, *_ = _hil(params, seed)
    ts = 1.0 / params.controller.sample_rate
    assert core.cut_k == round(t_cut / ts) and t_cut_hil == pytest.approx(t_cut, abs=1e-12)


@pytest.mark.parametrize("seed", [1, 2])
def test_mass_centre_reference_cuts_at_the_barycentre_lowest_point(noisy, seed):
    """cut_reference = mass_centre: the cut is at the lowest point of geometric centre + e_r
    (cos, sin)(theta_r) from the truth's rotor angle (same bounds), and so 41.2 deg of whirl
    (0.57 ms) before the probe centre's lowest point."""
    params = noisy.with_overrides({"controller.cut_reference": "mass_centre"})
    ts = 1.0 / params.controller.sample_rate
    t_cut, t, geo, bary, omega = _embedded(params, seed)
    ratio, lag = _at_cut(params, t, *bary, t_cut, omega)
    assert ratio >= RATIO_MIN and -0.5 * ts <= lag <= 1.5 * ts, (ratio, lag)
    _, lag_geo = _at_cut(params, t, *geo, t_cut, omega)
    gains = PidGains.from_params(params)
    lead = mass_centre_lead(gains, PowerRelay.from_params(params, gains).bearing, omega)
    assert math.degrees(lead) == pytest.approx(41.2, abs=0.1)
    assert lag_geo == pytest.approx(lag - lead / omega, abs=2e-6)

    _, t_cut_hil, t, _, bary, omega = _hil(params, seed)
    ratio, lag = _at_cut(params, t, *bary, t_cut_hil, omega)
    assert ratio >= RATIO_MIN and -0.5 * ts <= lag <= 1.5 * ts, (ratio, lag)


@pytest.mark.parametrize("f_hz", [100.0, 200.0, 400.0])
def test_barycentre_lead_is_newton_on_the_bearing_force(f_hz):
    """The barycentre's orbit leads the geometric centre's by arg(k + j w c) of the sampled loop
    (m_r b'' = bearing force): measured on the simulated loop as the phase of the barycentre's
    synchronous phasor over the geometric centre's. Agreement 0.003 deg; 0.05 deg is asserted
    (the residual transient of the levitation start is what is left), vs 0.4 deg for eq. 4 with
    the continuous PID - the hold's half sample."""
    params = load_parameters(overrides={"rotor.spin_speed_hz": f_hz})
    plant, ctrl = prepare_levitated(params, "ddcb", seed=1)
    ts = ctrl.sample_time
    n = int(round(0.08 / ts))
    rows = []
    for k in range(n):
        ctrl.step(plant)
        if k * ts >= 0.06:
            rows.append((plant.t, plant.y[L.X], plant.y[L.Y], plant.y[L.SPIN_ANGLE]))
        plant.advance((k + 1) * ts)
    t, x, y, th = np.array(rows).T
    w = params.rotor.spin_speed
    e = params.rotor.unbalance_eccentricity
    basis = np.column_stack([np.ones_like(t), np.cos(w * t), np.sin(w * t)])

    def phasor(v):
        (_, a, b), *_ = np.linalg.lstsq(basis, v, rcond=None)
        return a - 1j * b
    measured = np.angle(phasor(x + e * np.cos(th)) / phasor(x))
    gains = PidGains.from_params(params)
    model = mass_centre_lead(gains, PowerRelay.from_params(params, gains).bearing, w)
    assert math.degrees(measured) == pytest.approx(math.degrees(model), abs=0.05)


def test_trigger_follows_a_rotor_slower_than_the_nominal_speed(noisy):
    """After drops the rotor turns slower than rotor.spin_speed_hz (no drive in the model): at
    85 % of it the fit re-tunes to the speed it measures and still cuts at the lowest point. A
    fit kept at the nominal speed would place it 27 deg off (180 deg x 15 %)."""
    spin = 0.85 * noisy.rotor.spin_speed
    ts = 1.0 / noisy.controller.sample_rate
    core, t_cut, t, geo, _, omega = _hil(noisy, seed=2, spin=spin)
    assert omega == pytest.approx(spin, rel=1e-9)
    assert core.relay.fit.retunes >= 1
    assert core.relay.cut_speed == pytest.approx(spin, rel=2e-3)
    ratio, lag = _at_cut(noisy, t, *geo, t_cut, omega)
    assert ratio >= RATIO_MIN and -0.5 * ts <= lag <= 1.5 * ts, (ratio, lag)


# ---- the fit and the relay on synthetic signals (closed forms) ----------------------------------

def test_running_fit_equals_least_squares_over_the_last_revolution():
    """Sliding sums vs numpy least squares on the same window, after many revolutions (no drift);
    the signal at the bin speed carries a mean, a second harmonic and noise."""
    ts, f = 1e-5, 200.0
    fit = SynchronousFit(ts, 2 * math.pi * f)
    n = fit.n
    rng = np.random.default_rng(0)
    k = np.arange(40 * n + 123)
    w = fit.bin_speed
    v = 3e-6 + 12e-6 * np.cos(w * k * ts - 0.7) + 1e-6 * np.sin(2 * w * k * ts) + rng.normal(0, 2e-7, k.size)
    for value in v.tolist():
        fit.update(value)
    tail = k[-n:] * ts
    basis = np.column_stack([np.ones(n), np.cos(w * tail), np.sin(w * tail)])
    (mean, a, b), *_ = np.linalg.lstsq(basis, v[-n:], rcond=None)
    assert fit.mean == pytest.approx(mean, rel=1e-9)
    assert fit.amplitude == pytest.approx(math.hypot(a, b), rel=1e-9)
    expected_phase = math.remainder(w * tail[-1] - math.atan2(b, a), 2 * math.pi)
    assert fit.bin_phase == pytest.approx(expected_phase, abs=1e-9)
    # the running speed: the bin's; the noise scatters it by sqrt(2) x the phasor's phase noise
    # sqrt(2/N) sigma/A = 1.05 mrad per revolution of 5 ms: 0.3 rad/s = 2.4e-4 relative (4 sigma)
    assert fit.speed == pytest.approx(w, rel=1e-3) and fit.locked
    assert abs(fit.phase - fit.bin_phase) < 1e-3


@pytest.mark.parametrize("ratio", [0.97, 1.03, 1.3, 0.6])
def test_running_speed_and_phase_of_a_whirl_off_the_nominal_speed(ratio):
    """A whirl at ratio x the nominal speed: within RETUNE_FRACTION the first-order correction
    keeps the phase within 0.3 deg per % of offset; beyond it the fit re-tunes to the measured
    speed (then the offset is < 1 %)."""
    ts, f = 1e-5, 200.0
    fit = SynchronousFit(ts, 2 * math.pi * f)
    w = ratio * 2 * math.pi * f
    total = 12 * fit.n
    for k in range(total):
        fit.update(5e-6 * math.cos(w * k * ts + 1.1))
    assert fit.speed == pytest.approx(w, rel=1e-3)
    offset = abs(fit.bin_speed / w - 1.0)
    assert (fit.retunes >= 1) == (abs(ratio - 1) > RETUNE_FRACTION)
    true_phase = math.remainder(w * (total - 1) * ts + 1.1, 2 * math.pi)
    err = abs(math.remainder(fit.phase - true_phase, 2 * math.pi))
    assert math.degrees(err) <= 0.3 * 100 * offset + 0.01, (offset, err)


def test_relay_cuts_at_the_first_sample_after_the_lowest_point_of_a_noisy_orbit():
    """Probe centre on a known circular orbit plus 5 mV-equivalent noise on each probe: the cut is
    the first sample at/after the lowest point; the old three-sample maximum fired on noise."""
    ts, w = 1e-5, 2 * math.pi * 200.0
    g = (6.93, 6.93)
    down = -np.array(g) / math.hypot(*g)
    relay = PowerRelay(g, ts, w)
    rng = np.random.default_rng(3)
    amp, phi = 12e-6, 0.4
    sigma = 0.25e-6                                # 5 mV / 20 V/mm per channel
    k = 0
    while relay.state != "cut":
        t = k * ts
        if k == 3000:
            relay.request_cut()
        # orbit centre: 'down' direction at angle w t + phi from it -> projection amp cos(w t + phi)
        c, s = math.cos(w * t + phi), math.sin(w * t + phi)
        xc = amp * (c * down[0] - s * down[1])
        yc = amp * (c * down[1] + s * down[0])
        relay.observe(t, [xc, yc, xc, yc] + rng.normal(0.0, sigma, 4))
        k += 1
        assert k < 5000
    t_cut = relay.cut_time
    lag = math.remainder(w * t_cut + phi, 2 * math.pi) / w
    assert -0.3 * ts <= lag < 1.3 * ts, lag      # [0, Ts) + 3 sigma of the fit (0.2 us here)
    assert relay.cut_lag == pytest.approx(lag, abs=0.3 * ts)


def test_relay_without_a_synchronous_whirl_cuts_and_says_why():
    ts, w = 1e-5, 2 * math.pi * 200.0
    relay = PowerRelay((6.93, 6.93), ts, w)
    rng = np.random.default_rng(0)
    relay.request_cut()
    k = 0
    while not relay.observe(k * ts, rng.normal(0.0, 2.5e-7, 4)):
        k += 1
    assert "no synchronous whirl" in relay.cut_note
    assert k == 3 * relay.fit.n - 1        # one revolution to fill (k = N - 1 is its last), two of patience
    still = PowerRelay((6.93, 6.93), ts, 0.0)            # the rotor does not turn
    still.request_cut()
    assert still.observe(0.0, [0.0] * 4) and "no whirl" in still.cut_note


def test_trigger_window_is_validated_at_load():
    from amb_control import synchronous
    from amb_params import TRIGGER_SAMPLES_PER_REVOLUTION
    assert TRIGGER_SAMPLES_PER_REVOLUTION == (synchronous.MIN_SAMPLES, synchronous.MAX_SAMPLES)
    with pytest.raises(ParameterError, match=r"rotor.spin_speed_hz = 800.0 at controller.sample_rate_hz = 2000.0 "
                                             r"gives 2.5 samples per revolution: the power-cut trigger accepts \[8, "):
        load_parameters(overrides={"rotor.spin_speed_hz": 800.0, "controller.sample_rate_hz": 2000.0})


def test_cut_reference_is_validated():
    with pytest.raises(ParameterError, match="controller.cut_reference = 'barycentre' is not accepted: "
                                             "choose one of probe_centre, mass_centre"):
        load_parameters(overrides={"controller.cut_reference": "barycentre"})
    with pytest.raises(ValueError, match="cut_reference = 'centre' is not accepted"):
        PowerRelay((0.0, 9.8), 1e-5, 1000.0, reference="centre")

"""Controllers from a file (amb_control.lti): discretisation against closed forms, the paper's PID
as a transfer function against the built-in PID, anti-windup, pre-load, and the one-line errors."""
from __future__ import annotations

import math

import numpy as np
import pytest
import yaml
from scipy import signal

from amb_control import DiscretePid, PidGains, static_control_current
from amb_control.lti import ControllerFileError, LtiController, design_from_mapping, load_controller_file
from amb_plant.scenario import EmbeddedController
from controller_node.controller_core import ControllerCore

TS = 1e-5


def _pid_num_den(c):
    ga = c.amplifier_gain
    return [ga * (c.kp * c.tau_d + c.kd), ga * (c.kp + c.ki * c.tau_d), ga * c.ki], [c.tau_d, 1.0, 0.0]


def _tf(num, den, **extra):
    return {"type": "transfer_function", "domain": "s", "discretisation": "tustin", "num": num, "den": den, **extra}


def test_the_paper_pid_as_a_transfer_function_gives_the_built_in_pid_sample_sequence(params):
    """The built-in PID's difference equations are the Tustin map of G_a G_c(s) term by term, and
    Tustin is a substitution, so the file's G_a G_c(s) discretised by scipy is the same discrete law:
    from a centred start the two sequences agree to rounding (< 1e-12 A over 20k samples of a random
    walk). They differ only when the first error is non-zero: the built-in PID primes its derivative
    memory with the first sample, the file law starts from e_-1 = 0 (a kick that decays with the
    filter pole (2 tau_d - Ts)/(2 tau_d + Ts) per sample)."""
    c = params.controller
    gains = PidGains.from_params(params)
    design = design_from_mapping(_tf(*_pid_num_den(c)), gains.sample_time)
    law = LtiController(design, c.setpoint, c.current_limit)
    pid = DiscretePid(gains)
    i0 = static_control_current(params)
    law.reset(i0)
    pid.reset(i0)
    rng = np.random.default_rng(1)
    v = 2.5 + np.vstack([np.zeros((1, 4)), 1e-4 * np.cumsum(rng.normal(size=(20000, 4)), axis=0)])
    a = np.array([pid.update(x) for x in v])
    b = np.array([law.update(x) for x in v])
    assert np.max(np.abs(a)) > 0.1, "the test moves the currents"
    assert np.max(np.abs(a - b)) < 1e-12
    np.testing.assert_allclose(b[0], i0, rtol=1e-12)       # the pre-load carries the weight


def test_tustin_prewarp_matches_the_continuous_response_at_the_prewarp_frequency():
    """First-order lag a/(s + a): with prewarp at f_p the discrete response at exp(j w_p Ts) equals
    the continuous one at j w_p exactly; without, it is that at the warped frequency (2/Ts) tan(w Ts/2)."""
    a, fp = 2 * math.pi * 3000.0, 20000.0
    wp = 2 * math.pi * fp
    warped = design_from_mapping(_tf([a], [1.0, a], prewarp_hz=fp), TS).laws[0]
    plain = design_from_mapping(_tf([a], [1.0, a]), TS).laws[0]
    assert warped.frequency_response(wp, TS) == pytest.approx(a / (1j * wp + a), abs=1e-12)
    w_warp = 2 / TS * math.tan(wp * TS / 2)
    assert plain.frequency_response(wp, TS) == pytest.approx(a / (1j * w_warp + a), abs=1e-12)
    assert abs(plain.frequency_response(wp, TS) - a / (1j * wp + a)) > 1e-3


def test_zoh_is_step_invariant():
    """ZOH keeps the step response at the samples: a/(s + a) -> 1 - exp(-a k Ts)."""
    a = 5000.0
    law = LtiController(design_from_mapping({**_tf([a], [1.0, a]), "discretisation": "zoh"}, TS), 0.0, 10.0)
    out = np.array([law.update([-1.0] * 4)[0] for _ in range(50)])      # e = 0 - (-1) = 1 V step
    k = np.arange(50)
    np.testing.assert_allclose(out, 1 - np.exp(-a * k * TS), atol=1e-13)


def test_z_domain_and_state_space_are_used_as_given():
    num, den = [0.5, -0.4], [1.0, -0.9]
    law = design_from_mapping({"type": "transfer_function", "domain": "z", "sample_rate_hz": 1e5, "num": num, "den": den}, TS).laws[0]
    z = np.exp(1j * 0.3)
    assert law.frequency_response(0.3 / TS, TS) == pytest.approx(np.polyval(num, z) / np.polyval(den, z))
    ss = design_from_mapping({"type": "state_space", "domain": "z", "sample_rate_hz": 1e5, "A": [[0.9]], "B": [1.0], "C": [0.05],
                              "D": [[0.5]]}, TS).laws[0]
    assert ss.frequency_response(0.3 / TS, TS) == pytest.approx(np.polyval(num, z) / np.polyval(den, z))


def test_per_channel_laws():
    tree = {"type": "transfer_function", "domain": "z", "sample_rate_hz": 1e5,
            "channels": {ax: {"num": [g], "den": [1.0]} for ax, g in zip(("x1", "y1", "x2", "y2"), (1, 2, 3, 4))}}
    law = LtiController(design_from_mapping(tree, TS), 0.0, 100.0)
    np.testing.assert_allclose(law.update([-1.0] * 4), [1, 2, 3, 4])


def test_saturation_and_clamping_anti_windup(params):
    """5 V of error for 0.2 s: the current sits at the limit and the state is held once its update
    would only wind the output further, so when the error is gone the current comes back at once
    (a wound-up integrator would hold it at the limit: 10 1/s x 5 V x 0.2 s x 0.4 A/V = 4 A of
    integral). The built-in PID behaves alike (tests/physics/test_pid.py)."""
    c = params.controller
    law = LtiController(design_from_mapping(_tf(*_pid_num_den(c)), TS), c.setpoint, c.current_limit)
    assert law.anti_windup == ("conditional integration",) * 4
    law.reset()
    for _ in range(20000):
        out = law.update([c.setpoint - 5.0] * 4)
    assert np.all(out == c.current_limit)
    for _ in range(300):
        out = law.update([c.setpoint] * 4)
    assert np.all(np.abs(out) < 0.05)


def test_an_unstable_controller_is_accepted_and_reported():
    d = design_from_mapping(_tf([1.0], [1.0, -100.0]), TS)          # pole at s = +100 1/s
    assert d.unstable and d.stability.startswith("unstable controller: poles outside the unit circle on x1")
    assert design_from_mapping(_tf([1.0], [1.0, 100.0]), TS).stability == "stable"


@pytest.mark.parametrize("tree,entry,why", [
    (_tf([1.0, 2.0, 3.0], [1.0, 1.0]), "num", "improper transfer function"),
    (_tf([1.0], [0.0, 1.0]), "den", "leading coefficient"),
    (_tf([1.0, float("nan")], [1.0, 1.0]), "num[1]", "must be finite"),
    (_tf([1.0], [1.0] + [0.5] * 21), "den", "order 21 exceeds the maximum 20"),
    ({**_tf([1.0], [1.0, 1.0]), "gain": 2}, "gain", "unknown key"),
    ({**_tf([1.0], [1.0, 1.0]), "discretisation": "euler"}, "discretisation", "tustin or zoh"),
    (_tf([1.0], [1.0, 1.0], prewarp_hz=60000.0), "prewarp_hz", "below Nyquist"),
    ({"type": "state_space", "domain": "z", "sample_rate_hz": 1e5, "A": [[1, 0], [0, 1]], "B": [1], "C": [1, 0], "D": [[0]]}, "B",
     "expected 2 numbers"),
    ({"type": "state_space", "domain": "z", "sample_rate_hz": 1e5, "A": [[1, 0], [0]], "B": [1, 1], "C": [1, 0]}, "A", "2 x 2 matrix"),
    ({"type": "transfer_function", "domain": "z", "sample_rate_hz": 1e5, "channels": {"x1": {"num": [1], "den": [1]}}}, "channels",
     "missing channel y1"),
    ({"type": "transfer_function", "domain": "q", "num": [1], "den": [1]}, "domain", "choose s"),
    ({"type": "pid", "domain": "s"}, "type", "transfer_function or state_space"),
])
def test_bad_controller_files_are_refused_with_one_line_naming_the_entry(tmp_path, tree, entry, why):
    path = tmp_path / "law.yaml"
    path.write_text(yaml.safe_dump(tree))
    with pytest.raises(ControllerFileError) as exc:
        load_controller_file(path, TS)
    msg = str(exc.value)
    assert "\n" not in msg
    assert msg.startswith(f"controller file {path}: entry '{entry}'"), msg
    assert why in msg, msg


def test_the_file_type_must_match_controller_type(tmp_path):
    path = tmp_path / "law.yaml"
    path.write_text(yaml.safe_dump(_tf([1.0], [1.0, 1.0])))
    with pytest.raises(ControllerFileError, match="entry 'type' = 'transfer_function' .* controller_type is state_space"):
        load_controller_file(path, TS, expected_type="state_space")


def _z_pid(c, rate_hz):
    """The paper's PID discretised (Tustin) at ``rate_hz`` by scipy, as a domain-z file law."""
    num, den = _pid_num_den(c)
    nz, dz, _ = signal.cont2discrete((num, den), 1.0 / rate_hz, method="bilinear")
    return {"type": "transfer_function", "domain": "z", "num": np.ravel(nz).tolist(), "den": np.ravel(dz).tolist(),
            "sample_rate_hz": rate_hz}


def test_a_z_domain_law_needs_the_loops_sample_rate(tmp_path, params):
    """A PID discretised at 10 kHz and given as domain z would run at 100 kHz with every time
    constant ten times shorter: without sample_rate_hz, or with another rate than the loop's, the
    file is refused with one line naming the entry and both rates; at the loop's rate it is used."""
    c = params.controller
    path = tmp_path / "law.yaml"
    for tree, why in (({k: v for k, v in _z_pid(c, 1e4).items() if k != "sample_rate_hz"},
                       "required for domain z: the rate the law was discretised at (the loop runs at 100000 Hz)"),
                      (_z_pid(c, 1e4), "the law is discrete at 10000 Hz but the loop samples at 100000 Hz"),
                      ({**_z_pid(c, 1e5), "sample_rate_hz": -5}, "must be > 0 Hz"),
                      ({**_tf([1.0], [1.0, 1.0]), "sample_rate_hz": 1e5}, "applies to domain z only")):
        path.write_text(yaml.safe_dump(tree))
        with pytest.raises(ControllerFileError) as exc:
            load_controller_file(path, TS)
        msg = str(exc.value)
        assert "\n" not in msg and msg.startswith(f"controller file {path}: entry 'sample_rate_hz'"), msg
        assert why in msg, msg
    path.write_text(yaml.safe_dump(_z_pid(c, 1e5)))
    design = load_controller_file(path, TS)
    # at its own rate the z law is the built-in PID's Tustin map: the same response as the s file
    w = 2 * math.pi * 180.0
    s_law = design_from_mapping(_tf(*_pid_num_den(c)), TS).laws[0]
    assert design.laws[0].frequency_response(w, TS) == pytest.approx(s_law.frequency_response(w, TS), rel=1e-9)


def test_every_placement_refuses_a_law_made_for_another_rate(params):
    """The embedded controller (amb-qualify, sim_node's embedded placement) and controller_node's
    core both refuse a design discretised at 100 kHz when their loop runs at 50 kHz, one line."""
    c = params.controller
    for tree in (_z_pid(c, 1e5), _tf(*_pid_num_den(c))):
        design = design_from_mapping(tree, TS)
        for placement in (EmbeddedController, ControllerCore):
            with pytest.raises(ControllerFileError) as exc:
                placement(params, sample_rate=5e4, design=design)
            msg = str(exc.value)
            assert "\n" not in msg and "100000 Hz" in msg and "50000 Hz" in msg, (placement, msg)
        assert EmbeddedController(params, design=design).law.design is design      # the loop's own rate: used


def test_through_a_saturation_the_file_pid_follows_the_built_in_pid(params):
    """A saturating step: 5 V of error for 20 ms (the current at the limit), then 0.2 V and back
    to 0 for 20 ms each. The built-in PID freezes only its integral while it winds; the file law
    (the same G_c as a transfer function) freezes only its integrator mode, the derivative filter
    moving on, so the two give the same current within one trapezoid step of the integral,
    G_a Ki Ts |e| = 0.2 mA: the file law's realisation (scipy tf2ss) carries half of the present
    sample's integral step in D, so at the sample a saturation begins or ends the two freeze a
    half step apart (measured: 0.1 mA). Freezing the whole state, as before, also froze the
    derivative filter and differed by up to 14 mA."""
    c = params.controller
    gains = PidGains.from_params(params)
    pid = DiscretePid(gains)
    law = LtiController(design_from_mapping(_tf(*_pid_num_den(c)), gains.sample_time), c.setpoint, c.current_limit)
    pid.reset()
    law.reset()
    errors = [0.0] * 10 + [5.0] * 2000 + [0.2] * 2000 + [-3.0] * 500 + [0.0] * 2000
    a = np.array([pid.update([c.setpoint - e] * 4) for e in errors])
    b = np.array([law.update([c.setpoint - e] * 4) for e in errors])
    assert np.any(np.abs(a) >= c.current_limit), "the step saturates"
    np.testing.assert_allclose(b, a, atol=c.amplifier_gain * c.ki * gains.sample_time * 5.0, rtol=0)

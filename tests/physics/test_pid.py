"""The discrete PID of amb_control against its difference equations (Tustin), saturation and
anti-windup."""
import math

import numpy as np
import pytest

from amb_control import DiscretePid, PidGains


@pytest.fixture
def gains(params):
    return PidGains.from_params(params)


def test_step_response_follows_the_difference_equations(gains):
    pid = DiscretePid(gains)
    sp = gains.setpoint
    pid.update([sp] * 4)                       # primes e_{-1} = 0
    e0 = 1e-3                                  # V, small: no saturation
    ts = gains.sample_time
    a = (2 * gains.tau_d - ts) / (2 * gains.tau_d + ts)
    b = 2 * gains.kd / (2 * gains.tau_d + ts)
    integral, d, last = 0.0, 0.0, 0.0
    for k in range(50):
        out = pid.update([sp - e0] * 4)
        d = a * d + b * (e0 - last)
        integral += gains.ki * ts * 0.5 * (e0 + last)
        last = e0
        expected = gains.amplifier_gain * (gains.kp * e0 + integral + d)
        np.testing.assert_allclose(out, expected, rtol=1e-12)
    # the derivative kick decays with the filter pole a per sample
    assert d == pytest.approx(b * e0 * a ** 49, rel=1e-9)


def test_saturation_and_anti_windup(gains):
    pid = DiscretePid(gains)
    pid.update([gains.setpoint] * 4)
    big = [gains.setpoint - 5.0] * 4           # 5 V of error: far beyond the current limit
    for _ in range(20000):                     # 0.2 s: unchecked, the integral would reach 10 V (4 A)
        out = pid.update(big)
    assert np.all(out == gains.current_limit)
    assert pid.integral == pytest.approx([0.0] * 4, abs=1e-3)   # frozen while saturated
    # back to zero error: once the derivative kick has decayed the output is back near zero
    for _ in range(300):
        out = pid.update([gains.setpoint] * 4)
    assert np.all(np.abs(out) < 1e-3)


def test_preload_carries_the_static_current(gains):
    pid = DiscretePid(gains)
    pid.reset([0.1, 0.2, 0.3, 0.4])
    out = pid.update([gains.setpoint] * 4)
    np.testing.assert_allclose(out, [0.1, 0.2, 0.3, 0.4], rtol=1e-12)


def test_bad_gains_and_inputs_are_refused(gains):
    with pytest.raises(ValueError, match=r"kp = nan is out of range"):
        gains.with_changes(kp=math.nan)
    with pytest.raises(ValueError, match="sensor_voltage has 3 entries: accepted 4"):
        DiscretePid(gains).update([2.5, 2.5, 2.5])

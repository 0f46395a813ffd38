"""The compiled embedded loop against the Python one (issue 11 item 4).

``amb_control.pid_compiled`` must be the same law as ``amb_control.DiscretePid``: the expected
sample sequences come from DiscretePid itself (the reference implementation, what
controller_node runs), compared bit for bit: the same IEEE operations in the same order give the
same doubles, so any difference is a different law, not rounding.
"""
import math

import numpy as np
import pytest

from amb_control import DiscretePid, PidGains, pid_compiled, static_control_current
from amb_plant.model import layout as L
from amb_plant.scenario import levitate, prepare_levitated


def test_compiled_pid_gives_discrete_pid_sample_sequence(params):
    """2000 samples of probe volts swinging through both saturation limits (and back), from a
    pre-loaded integrator: every current and the final state equal DiscretePid's exactly."""
    gains = PidGains.from_params(params)
    ref = DiscretePid(gains)
    ref.reset(static_control_current(params))
    state = pid_compiled.pack(ref)
    coef = pid_compiled.coefficients(ref)
    rng = np.random.default_rng(11)
    k = np.arange(2000)
    volts = 2.5 + 0.8 * np.sin(2 * np.pi * k / 700)[:, None] * np.array([1.0, -1.0, 0.5, 2.0]) \
        + 0.01 * rng.normal(size=(2000, 4))
    out = np.empty(4)
    saturated = 0
    for v in volts:
        want = ref.update(v)
        pid_compiled.pid_update(coef, state, v, out)
        np.testing.assert_array_equal(out, want)
        saturated += int(np.any(np.abs(want) == gains.current_limit))
    assert 100 < saturated < 1900, "the sequence must drive the amplifier into and out of saturation"
    np.testing.assert_array_equal(state, pid_compiled.pack(ref))
    back = DiscretePid(gains)
    pid_compiled.unpack(back, state)
    assert back.integral == ref.integral and back.derivative == ref.derivative
    assert back.last_error == ref.last_error and back._primed


@pytest.mark.parametrize("start", ["levitated", "touching"])
def test_compiled_loop_equals_the_python_loop(params, start):
    """5 ms of the embedded closed loop, once sample by sample in Python (DiscretePid, probes,
    Plant.advance) and once in the compiled loop, from the same state: same states, step sizes,
    evaluation counts and events, bit for bit. 'touching' starts the journal 120 um off centre
    moving out at 50 mm/s, so it hits the catcher bearing while the PID pulls it back (the loop
    returns to Python at the contact events and resumes)."""
    runs = []
    for compiled in (False, True):
        plant, ctrl = prepare_levitated(params, "ddcb", seed=2)
        if start == "touching":
            y = plant.y.copy()
            y[L.X], y[L.Y] = 120e-6 / math.sqrt(2), -120e-6 / math.sqrt(2)
            y[L.VX], y[L.VY] = 0.035, -0.035
            plant.set_state(y)
        assert ctrl.can_compile(plant)
        ctrl.compiled = compiled
        levitate(plant, ctrl, 0.005)
        runs.append((plant, ctrl))
    (a, ca), (b, cb) = runs
    np.testing.assert_array_equal(a.y, b.y)
    assert a.t == b.t and a.h == b.h
    np.testing.assert_array_equal(a.stats, b.stats)
    assert [(e.t, e.kind, e.cb) for e in a.events] == [(e.t, e.kind, e.cb) for e in b.events]
    assert ca.pid.integral == cb.pid.integral and ca.pid.last_error == cb.pid.last_error
    np.testing.assert_array_equal(a.u, b.u)
    if start == "touching":
        assert any(e.kind == "contact" for e in a.events)


def test_compiled_loop_is_not_used_where_it_does_not_apply(params):
    """Probe noise, a transport delay or an armed relay need the Python loop."""
    plant, ctrl = prepare_levitated(params, "ddcb", seed=1)
    assert ctrl.can_compile(plant)
    ctrl.probes.noise_rms = 1e-3
    assert not ctrl.can_compile(plant)
    ctrl.probes.noise_rms = 0.0
    ctrl.relay.request_cut()
    assert not ctrl.can_compile(plant)
    plant2, ctrl2 = prepare_levitated(params, "ddcb", seed=1, method="ROS34PW2")
    assert not ctrl2.can_compile(plant2)

"""Lockstep is deterministic: the probe-voltage sequence is the same, sample for sample, in two runs
over DDS, and the same as the embedded placement's (the same PID code in the plant's process)."""
from __future__ import annotations

import numpy as np

from _graph import STARTUP_S, Observer
from conftest import assert_alive

DURATION = 0.02     # s of sim time: 2000 samples at 100 kHz, through levitation's first transient


def _run_once(domain, start_bench, seed):
    obs = Observer(domain, sensor=True)
    try:
        # the observer is a second reader of sensor_voltage: the plant waits for it before sample 0
        b = start_bench({"sim_node.duration_s": DURATION, "sim_node.seed": seed, "sim_node.startup_subscribers": 2})
        # sim_node exits 0 at duration_s; the controller keeps waiting
        obs.wait_for(lambda: b.procs["sim_node"].poll() is not None, STARTUP_S, "sim_node to finish")
        assert b.procs["sim_node"].poll() == 0, b.procs["sim_node"].last_error()
        n = int(round(DURATION * 1e5))
        try:
            obs.wait_for(lambda: len({s[0] for s in obs.sensor}) >= n, 30, f"{n} sensor samples")
        except AssertionError:
            ks = sorted({int(s[0]) for s in obs.sensor})
            missing = sorted(set(range(n)) - set(ks))
            raise AssertionError(f"{len(ks)} of {n} sensor samples seen; missing {missing[:10]}...") from None
        b.stop()
        seq = {}
        for s in obs.sensor:
            seq.setdefault(int(s[0]), s)      # the handshake repeats sample 0: identical copies
        return np.array([seq[k] for k in sorted(seq)])
    finally:
        obs.close()


def test_two_lockstep_runs_give_the_same_probe_voltages(params, domain, start_bench):
    rate = params.controller.sample_rate
    a = _run_once(domain, start_bench, seed=4)
    b = _run_once(domain, start_bench, seed=4)
    n = int(round(DURATION * rate))
    assert a.shape == b.shape == (n, 6)
    assert np.array_equal(a[:, 0], np.arange(n))                       # every sample, in order
    assert np.array_equal(a[:, 1], np.arange(n) * (1.0 / rate))        # t = k Ts
    assert np.array_equal(a, b), "bit-identical sequences"
    assert np.ptp(a[:, 2:]) > 0.0                                      # the rotor moves (not trivial)

    # the embedded placement (amb_plant.scenario: same PID, relay and plant) gives the same volts
    from amb_plant.scenario import levitate, prepare_levitated
    plant, ctrl = prepare_levitated(params, "ddcb", seed=4)
    volts = []
    ts = ctrl.sample_time
    for k in range(n):
        volts.append(ctrl.probes.sample(plant.sensor_displacements()))
        levitate(plant, _Replay(ctrl, volts[-1]), ts)
    assert np.array_equal(np.array(volts), a[:, 2:])


class _Replay:
    """EmbeddedController.step with the probe sample already taken (so it is not drawn twice)."""

    def __init__(self, ctrl, volts):
        self.ctrl, self.volts, self.sample_time = ctrl, volts, ctrl.sample_time

    def step(self, plant):
        c = self.ctrl
        current = c.pid.update(self.volts)
        c.relay.observe(plant.t, c.probes.displacement(self.volts))     # the probe signal, as step does
        plant.set_input(current, c.relay.zeta)

"""colcon test for sim_node: controller_node's controller core, the code the embedded placement
runs, closes the loop on the plant in-process (no DDS): levitates, cuts at the lowest orbit point,
drops, restores.
"""
import math

import numpy as np
import pytest


@pytest.fixture(scope="module")
def loop():
    from amb_plant import Plant, load_parameters
    from amb_plant.sensors import EddyCurrentProbes
    from controller_node.controller_core import ControllerCore

    params = load_parameters()
    rate = 20000.0                  # a lower rate keeps this test short; the loop is stable there too
    core = ControllerCore(params, sample_rate=rate)
    plant = Plant(params, "ddcb", seed=0)
    plant.set_spin_speed(params.rotor.spin_speed)
    probes = EddyCurrentProbes.from_params(params, 1.0 / rate)
    return params, core, plant, probes


def _run(params, core, plant, probes, seconds, k0):
    ts = core.sample_time
    n = int(round(seconds / ts))
    for k in range(k0, k0 + n):
        volts = probes.sample(plant.sensor_displacements())
        cur, zeta = core.step(k, k * ts, volts)
        plant.set_input(cur, zeta)
        plant.advance((k + 1) * ts)
    return k0 + n


def test_core_levitates_cuts_at_the_lowest_point_and_restores(loop):
    params, core, plant, probes = loop
    k = _run(params, core, plant, probes, 0.06, 0)
    assert core.monitor.levitated
    assert core.monitor.last_radius < 0.3 * params.radial_clearance
    assert core.request_cut() == "armed"
    assert core.request_cut() == "already"
    period = 2 * math.pi / params.rotor.spin_speed
    while core.state != "cut":
        k = _run(params, core, plant, probes, core.sample_time, k)
        assert k * core.sample_time < 0.06 + 2 * period
    assert np.all(core.relay.zeta == 0.0)
    k = _run(params, core, plant, probes, 0.03, k)
    assert any(e.kind == "contact" for e in plant.events)
    assert not core.monitor.levitated
    core.restore()
    k = _run(params, core, plant, probes, 0.06, k)
    assert core.state == "energised" and core.monitor.levitated

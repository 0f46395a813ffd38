"""One probe signal feeds controller and DAQ: with probe noise configured (``probe.noise_rms_mV``),
the probe columns of sim_node's truth/signals - what daq_node samples through the NI-9215 - are the
volts sent to the controller on sensor_voltage, noise included, not the ideal volts of the state."""
from __future__ import annotations

import numpy as np

from _graph import STARTUP_S, Observer
from conftest import assert_alive

DURATION = 0.02          # s of sim time: 2000 samples at 100 kHz
NOISE_MV = 5.0


def _ideal_probe_volts(params, rows, col):
    """Eq. 1 at the probe planes from the journal centres at the two CB planes (rigid rotor)."""
    lb, ls = params.rotor.cb_offset, params.rotor.sensor_offset
    out = []
    for axis, z in (("x", -ls), ("y", -ls), ("x", ls), ("y", ls)):
        left, right = rows[:, col[f"left_journal_{axis}"]], rows[:, col[f"right_journal_{axis}"]]
        disp = 0.5 * (left + right) + z * (right - left) / (2.0 * lb)
        out.append((0.5 * params.amb.air_gap + disp) * params.probe.sensitivity)
    return np.column_stack(out)


def test_truth_probe_columns_are_the_noisy_volts_the_controller_saw(params, domain, start_bench):
    from amb_plant.truth import COLUMN

    rate = params.controller.sample_rate
    n = int(round(DURATION * rate))
    obs = Observer(domain, sensor=True)
    try:
        ctrl = start_bench(nodes=("controller_node",))
        b = start_bench({"sim_node.duration_s": DURATION, "sim_node.startup_subscribers": 2,
                         "sim_node.physics_overrides": [f"probe.noise_rms_mV={NOISE_MV}"]}, nodes=("sim_node",))
        obs.wait_for(lambda: b.procs["sim_node"].poll() is not None, STARTUP_S, "sim_node to finish")
        assert b.procs["sim_node"].poll() == 0, b.procs["sim_node"].last_error()
        assert_alive(ctrl)
        obs.wait_for(lambda: obs.rows().shape[0] >= n, 30, f"{n} truth rows")
        rows = obs.rows()
        with obs.lock:
            sent = {int(s[0]): s for s in obs.sensor}
    finally:
        obs.close()
    probe = [COLUMN[f"probe_{a}_voltage"] for a in ("x1", "y1", "x2", "y2")]
    k = np.rint(rows[:, COLUMN["t"]] * rate).astype(np.int64)
    have = np.array([kk in sent for kk in k])
    assert have.sum() >= 0.99 * n, "the test read nearly every sensor_voltage sample"
    sent_volts = np.array([sent[kk][2:6] for kk in k[have]])
    np.testing.assert_array_equal(rows[have][:, probe], sent_volts)      # what the controller saw
    residual = rows[:, probe] - _ideal_probe_volts(params, rows, COLUMN)
    rms = float(np.sqrt(np.mean(residual ** 2)))
    # 8000 samples of white noise: the rms estimate is within ~2 % of the configured value
    assert abs(rms - NOISE_MV * 1e-3) < 0.1 * NOISE_MV * 1e-3, f"probe noise rms {rms * 1e3:.3f} mV"

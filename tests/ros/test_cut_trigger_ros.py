"""The power cut over ROS with 5 mV probe noise: sim_node's embedded placement and the HIL
placement (controller_node on the lockstep topics) cut at the same sample - they see the same
noisy probe signal (same seed) - and at the lowest point of the probe centre's orbit, taken from
the truth journals (ideal, not the noisy volts) by a least-squares fit over the revolution before
the cut. Bounds as tests/physics/test_cut_trigger.py: lag in [-Ts/2, 1.5 Ts], projection >= 0.995
of the amplitude (before the fix: 0.20-0.77, and the placements' cuts ms apart)."""
from __future__ import annotations

import math

import numpy as np

from _graph import STARTUP_S, Observer

ARM_AT = 0.06            # s of sim time: the scripted fail request (auto_fail_at_s), levitated
DURATION = 0.067         # the cut comes within one revolution (5 ms) of the request
NOISE = ["probe.noise_rms_mV=5.0"]


def _cut(domain, start_bench, placement):
    """(power_cut events, truth rows) of one levitate-and-fail run with probe noise.

    Embedded: free run paced at real_time_factor 0.02 (3.4 s wall; the same samples as lockstep,
    the controller is in-process) so the observer is matched before the revolution that matters.
    HIL: lockstep; the observer reads sensor_voltage too and sim_node waits for it."""
    obs = Observer(domain, sensor=placement != "embedded")
    try:
        if placement == "embedded":
            sets = {"sim_node.controller_placement": "embedded", "sim_node.mode": "free_run",
                    "sim_node.real_time_factor": 0.02, "sim_node.auto_fail_at_s": ARM_AT}
            nodes = ("sim_node",)
        else:
            sets = {"controller_node.auto_fail_at_s": ARM_AT, "controller_node.physics_overrides": NOISE,
                    "sim_node.startup_subscribers": 2}
            nodes = ("sim_node", "controller_node")
        sets.update({"sim_node.duration_s": DURATION, "sim_node.physics_overrides": NOISE})
        b = start_bench(sets, nodes=nodes)
        obs.wait_for(lambda: b.procs["sim_node"].poll() is not None, 4 * STARTUP_S, "sim_node to finish")
        assert b.procs["sim_node"].poll() == 0, b.procs["sim_node"].last_error()
        if placement != "embedded":
            assert b.procs["controller_node"].poll() is None, b.procs["controller_node"].last_error()
        obs.wait_for(lambda: obs.sim_time() >= DURATION - 2e-3, 30, "the last truth batches")
        with obs.lock:
            cuts = [e for e in obs.events if e["kind"] == "power_cut"]
        return cuts, obs.rows()
    finally:
        obs.close()


def _at_cut(params, rows, t_cut):
    from amb_plant.truth import COLUMN
    t = rows[:, COLUMN["t"]]
    x = 0.5 * (rows[:, COLUMN["left_journal_x"]] + rows[:, COLUMN["right_journal_x"]])
    y = 0.5 * (rows[:, COLUMN["left_journal_y"]] + rows[:, COLUMN["right_journal_y"]])
    g = np.array([params.gravity.gx, params.gravity.gy])
    d = -g / np.linalg.norm(g)
    p = d[0] * x + d[1] * y
    omega = float(np.mean(rows[t < t_cut, COLUMN["rotor_speed"]]))
    ts = 1.0 / params.controller.sample_rate
    m = (t > t_cut - 2 * math.pi / omega - 0.5 * ts) & (t < t_cut + 0.5 * ts)
    assert m.sum() >= 0.99 * 2 * math.pi / omega / ts, "truth rows of the whole revolution before the cut"
    basis = np.column_stack([np.ones(m.sum()), np.cos(omega * t[m]), np.sin(omega * t[m])])
    (mean, a, b), *_ = np.linalg.lstsq(basis, p[m], rcond=None)
    i = int(np.argmin(abs(t - t_cut)))
    lag = math.remainder(omega * t_cut - math.atan2(b, a), 2 * math.pi) / omega
    return (p[i] - mean) / math.hypot(a, b), lag


def test_noisy_cut_same_sample_and_lowest_point_in_embedded_and_hil(params, domain, start_bench):
    ts = 1.0 / params.controller.sample_rate
    found = {}
    for placement in ("embedded", "external"):
        cuts, rows = _cut(domain, start_bench, placement)
        assert len(cuts) == 1, (placement, cuts)
        t_cut = cuts[0]["t"]
        assert ARM_AT <= t_cut <= ARM_AT + 0.0051, (placement, cuts)
        ratio, lag = _at_cut(params, rows, t_cut)
        assert ratio >= 0.995 and -0.5 * ts <= lag <= 1.5 * ts, (placement, ratio, lag)
        found[placement] = round(t_cut / ts)
    assert found["embedded"] == found["external"], found

"""The bench over DDS: sim_node and controller_node as separate processes in lockstep.

Levitate (orbit inside the clearance and settled), /amb/fail from an rclpy client (first call
cuts at the lowest orbit point, second refused), the drop seen on the topics (power cut and
contact events, contact force, inner-race spin-up), /amb/restore levitates the rotor again.
"""
from __future__ import annotations

import numpy as np

from amb_plant.truth import TRUTH_COLUMNS
from conftest import assert_alive
from _graph import STARTUP_S, orbit_radius

C = {n: i for i, n in enumerate(TRUTH_COLUMNS)}


def _window(rows, t0, t1):
    t = rows[:, C["t"]]
    return rows[(t >= t0) & (t < t1)]


def _loop_rows(observer):
    """/amb/truth/loop (LOOP_COLUMNS: t, k, 4 volts, 4 currents held, 4 switches) on the observer's node."""
    from std_msgs.msg import Float64MultiArray
    batches = []
    observer.node.create_subscription(Float64MultiArray, "/amb/truth/loop", lambda m: batches.append(
        np.asarray(m.data).reshape(m.layout.dim[0].size, m.layout.dim[1].size)), 200)
    return batches


def _sim_values(observer):
    with observer.lock:
        msgs = list(observer.diagnostics)
    return [{kv.key: kv.value for kv in s.values} for m in msgs for s in m.status if s.name == "amb/sim_node: lockstep"]


def test_levitate_fail_drop_restore(params, observer, start_bench):
    loop = _loop_rows(observer)
    # sim_node holds sample 0 until this observer reads truth/loop (as amb-bench makes it wait for
    # daq_node): the window checks below need the rows from the start. Without it the observer
    # could match after t = 0.04 s and see no row of [0.02, 0.04) (it failed so twice in full runs
    # of `make test`, passing alone)
    b = start_bench({"sim_node.startup_recorders": 1})
    clearance = params.radial_clearance
    ts = 1.0 / params.controller.sample_rate

    # --- steady levitation, judged on the truth topic -----------------------------------------
    observer.wait_sim_time(0.04)
    assert_alive(b)
    rows = observer.rows()
    dims = observer.labels[0]
    assert dims == ("samples", ",".join(TRUTH_COLUMNS))
    t = rows[:, C["t"]]
    assert np.allclose(np.diff(t), ts, rtol=0, atol=1e-12), "one truth row per control sample, none lost"
    late = _window(rows, 0.02, 0.04)
    for cb in ("left", "right"):
        r = orbit_radius(late, TRUTH_COLUMNS, cb)
        assert r.max() < 0.3 * clearance                       # inside the clearance, with margin
        first, second = r[: len(r) // 2].max(), r[len(r) // 2:].max()
        assert abs(first - second) < 0.05 * clearance          # settled: same orbit twice
        assert np.all(late[:, C[f"{cb}_normal_force"]] == 0.0)  # no contact while levitated

    # --- fail: first call cuts, second is refused ----------------------------------------------
    ok, message = observer.trigger("fail")
    assert ok, message
    assert message.startswith("power cut at t=")
    t_cut = float(message.split("t=")[1].split()[0])
    ok2, message2 = observer.trigger("fail")
    assert not ok2
    assert "already failed" in message2 and f"{t_cut:.6f}" in message2

    # --- the drop on the topics -----------------------------------------------------------------
    observer.wait_sim_time(t_cut + 0.05)
    assert_alive(b)
    events = list(observer.events)
    cut = [e for e in events if e["kind"] == "power_cut"]
    assert len(cut) == 1 and abs(cut[0]["t"] - t_cut) <= 1.5 * ts
    contacts = [e for e in events if e["kind"] == "contact"]
    assert contacts and contacts[0]["t"] > t_cut and contacts[0]["cb"] in ("left", "right")
    assert "first contact after the power cut" in contacts[0]["detail"]
    for e in events:
        assert set(e) == {"t", "kind", "cb", "detail"}
    rows = observer.rows()
    # the cut came at the lowest point of the orbit (the relay cuts 0..1 sample after it; the
    # window holds that point twice, one revolution apart, so compare modulo the period)
    from amb_control import lowest_point_projection
    period = 2 * np.pi / params.rotor.spin_speed
    rev = _window(rows, t_cut - period, t_cut + 0.5 * ts)
    probes = rev[:, [C["probe_x1_voltage"], C["probe_y1_voltage"], C["probe_x2_voltage"], C["probe_y2_voltage"]]]
    disp = probes / params.probe.sensitivity - 0.5 * params.amb.air_gap
    down = [lowest_point_projection(d, (params.gravity.gx, params.gravity.gy)) for d in disp]
    lag = (t_cut - rev[int(np.argmax(down)), C["t"]] + 0.5 * period) % period - 0.5 * period
    assert abs(lag) <= 2.5 * ts, lag
    drop = _window(rows, t_cut, t_cut + 0.05)
    assert drop[:, [C["left_normal_force"], C["right_normal_force"]]].max() > 10.0   # N: real impacts
    forces = [np.hypot(w.wrench.force.x, w.wrench.force.y) for w in observer.contacts["left"] +
              observer.contacts["right"]]
    assert max(forces) > 0.0, "contact force seen on truth/contact_*"
    speeds = np.array([j.velocity[1] for j in observer.joints])   # cb_left_inner_race
    assert speeds[0] == 0.0 and speeds.max() > 10.0, "the left inner race spins up (rad/s)"
    assert list(observer.joints[0].name) == ["rotor", "cb_left_inner_race", "cb_left_intermediate_race",
                                             "cb_right_inner_race", "cb_right_intermediate_race"]

    # --- restore: success only once levitated again -----------------------------------------------
    ok, message = observer.trigger("restore")
    assert ok, message
    assert message.startswith("levitated at t=")
    t_lev = float(message.split("t=")[1].split()[0])
    observer.wait_sim_time(t_lev + 0.005)
    rows = observer.rows()
    after = _window(rows, t_lev - 0.01, t_lev)
    for cb in ("left", "right"):
        assert orbit_radius(after, TRUTH_COLUMNS, cb).max() < 0.3 * clearance
    assert "restore" in observer.kinds()
    # the lift off the catchers saturates the amplifier at I0 = the plant's command limit
    # (paper.yaml: |i_c| <= I0 on both sides), and the plant refused none of those commands
    t_on = [e["t"] for e in observer.events if e["kind"] == "restore"][0]
    held = np.concatenate(list(loop))
    lift = held[(held[:, 0] >= t_on) & (held[:, 0] <= t_lev)]
    assert lift.shape[0] > 0 and np.abs(lift[:, 6:10]).max() == params.amb.bias_current
    observer.wait_for(lambda: _sim_values(observer) and _sim_values(observer)[-1]["sample"] != "0", 10, "status")
    assert _sim_values(observer)[-1]["refused_commands"] == "0"
    ok, message = observer.trigger("restore")
    assert ok and message.startswith("already levitated")
    assert_alive(b)
    codes = b.stop()
    assert codes == {"sim_node": 0, "controller_node": 0}, "clean shutdown on SIGINT"

"""Service misuse: /amb/fail before the plant runs, twice, from several clients at once; /amb/restore
from several clients at once while the rotor bounces on the catcher bearings. Exactly one power cut
per fail, every answer consistent with the cut the plant reports on /amb/events.

(One fail then a second one, and restore after a 50 ms drop, are in tests/ros/test_bench_loop.py.)
"""
from __future__ import annotations

import json
import re

from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import String

from amb_plant.truth import TRUTH_COLUMNS
from _faults import STARTUP_S, Client, concurrent, orbit_radius, run_cli, start

C = {n: i for i, n in enumerate(TRUTH_COLUMNS)}
CUT_T = re.compile(r"power cut at t=([0-9.]+) s")


def _cuts(observer):
    with observer.lock:
        return [e for e in observer.events if e["kind"] == "power_cut"]


def _cut_time(message):
    m = CUT_T.search(message)
    assert m, message
    return float(m.group(1))


def test_fail_before_the_plant_runs_arms_one_cut_and_says_so(params, domain, observer, benches):
    ts = 1.0 / params.controller.sample_rate
    # the controller alone: no sensor samples yet, so no levitation and no orbit to cut at
    ctrl = start(domain, {"controller_node.fail_timeout_s": 0.5}, nodes=("controller_node",))
    benches.append(ctrl)
    ok, message = observer.trigger("fail")
    assert ok is False, message
    assert "did not happen within 0.5 s" in message and "It stays armed" in message, message
    ok, message = observer.trigger("fail")
    assert ok is False and message.startswith("already failed: the cut is armed"), message

    # the plant starts: the armed cut fires once, at the first lowest orbit point
    sim = start(domain, nodes=("sim_node",))
    benches.append(sim)
    observer.wait_for(lambda: "contact" in observer.kinds(), STARTUP_S, "the rotor to land on a catcher")
    cuts = _cuts(observer)
    assert len(cuts) == 1, cuts
    t_cut = cuts[0]["t"]
    assert t_cut < 0.01, f"the armed cut fired late: t={t_cut}"
    ok, message = observer.trigger("fail")
    assert ok is False and message.startswith("already failed: power cut at t="), message
    assert abs(_cut_time(message) - t_cut) <= 1.5 * ts, (message, t_cut)
    observer.wait_sim_time(t_cut + 0.02)
    assert len(_cuts(observer)) == 1, "one fail request, one power cut"
    assert sim.check() is None and ctrl.check() is None


def test_concurrent_fail_and_restore_from_three_clients(params, domain, observer, benches):
    ts = 1.0 / params.controller.sample_rate
    clearance = params.radial_clearance
    b = start(domain)
    benches.append(b)
    clients = [Client(domain, f"operator_{i}") for i in range(3)]
    try:
        ok, message = observer.trigger("restore")             # answers once levitated
        assert ok, message

        # --- three operators press fail at the same moment -------------------------------------
        answers = concurrent(clients, "fail")
        assert all(a[0] is not None for a in answers), answers
        winners = [a for a in answers if a[0]]
        assert len(winners) == 1, f"exactly one fail succeeds: {answers}"
        t_cut = _cut_time(winners[0][1])
        for ok, message, _ in answers:
            if not ok:
                assert message.startswith("already failed"), message
                if "power cut at t=" in message:
                    assert abs(_cut_time(message) - t_cut) < 1e-9, (message, t_cut)
        observer.wait_for(lambda: "contact" in observer.kinds(), STARTUP_S, "first contact")
        cuts = _cuts(observer)
        assert len(cuts) == 1 and abs(cuts[0]["t"] - t_cut) <= 1.5 * ts, (cuts, t_cut)

        # --- three operators press restore while the rotor bounces on the catcher bearings -------
        with observer.lock:
            contact_t = [e["t"] for e in observer.events if e["kind"] == "contact"][0]
        observer.wait_sim_time(contact_t + 0.002)
        answers = concurrent(clients, "restore")
        assert all(a[0] is True for a in answers), f"every restore answers success once levitated: {answers}"
        since = set()
        for _, message, _ in answers:
            m = re.search(r"(?:levitated at|levitated since) t=([0-9.]+) s", message)
            assert m, message
            since.add(m.group(1))
        assert len(since) == 1, f"all answers name the same levitation instant: {answers}"
        t_lev = float(since.pop())
        with observer.lock:
            restores = [e for e in observer.events if e["kind"] == "restore"]
        assert len(restores) == 1, f"one power-on for three restore calls: {restores}"
        t_on = restores[0]["t"]
        observer.wait_sim_time(t_lev)
        rows = observer.rows()
        t = rows[:, C["t"]]
        at_on = rows[abs(t - t_on) < 0.5 * ts][0]
        # restore came while the rotor was on the catchers and still spinning near full speed
        assert at_on[C["rotor_speed"]] > 0.9 * params.rotor.spin_speed
        bouncing = rows[(t > contact_t) & (t <= t_on)]
        assert max(orbit_radius(bouncing, TRUTH_COLUMNS, cb).max() for cb in ("left", "right")) > 0.9 * clearance
        after = rows[(t > t_lev - 0.01) & (t <= t_lev)]
        for cb in ("left", "right"):
            assert orbit_radius(after, TRUTH_COLUMNS, cb).max() < 0.3 * clearance

        # --- the state machine is whole again: a new fail cuts once more ---------------------------
        answers = concurrent(clients[:2], "fail")
        assert sorted(a[0] for a in answers) == [False, True], answers
        observer.wait_for(lambda: len(_cuts(observer)) == 2, 60, "the second power cut event")
        assert abs(_cuts(observer)[1]["t"] - _cut_time([a for a in answers if a[0]][0][1])) <= 1.5 * ts
        assert b.check() is None
    finally:
        for c in clients:
            c.close()


def test_amb_bench_fail_warns_when_the_recorder_ignores_the_cut(domain, observer, benches):
    """`amb-bench fail` reports success only for a cut the recorder took (issue 19 item 3): a
    stand-in daq_node (this test's node on /daq/recording: armed, then the cut ignored with its
    reason, as DaqSession says it) makes the command warn and exit 1 after a real cut."""
    latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    pub = observer.node.create_publisher(String, "/daq/recording", latched)
    state = {"state": "idle", "recording": False, "bag": "", "armed": True, "pre_trigger_s": 0.05,
             "buffer_from_s": 0.0, "buffer_to_s": 0.05, "t_cut": None, "ignored_cuts": 0, "last_ignored_cut": ""}
    pub.publish(String(data=json.dumps(state)))

    def on_event(msg):
        e = json.loads(msg.data)
        if e["kind"] == "power_cut":
            reason = f"power_cut at t={e['t']:.6f} s ignored: it is older than the pre-trigger ring"
            pub.publish(String(data=json.dumps({**state, "ignored_cuts": 1, "last_ignored_cut": reason})))
    observer.node.create_subscription(String, "/amb/events", on_event, 100)
    b = start(domain)
    benches.append(b)
    ok, message = observer.trigger("restore")
    assert ok, message
    code, out = run_cli(domain, "fail", "--timeout", "120")
    assert code == 1, out
    assert "success: true" in out and "power cut at t=" in out, out
    assert "amb-bench: WARNING: the power was cut, but daq_node did not record this cut: power_cut at t=" in out, out
    assert "older than the pre-trigger ring" in out, out

"""Faults the nodes handle: bad commands refused and reported, a silent controller treated as
amplifier power loss, a node that fails at bring-up named and the others stopped, Ctrl-C."""
from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import time

import numpy as np

from amb_plant.truth import TRUTH_COLUMNS
from _graph import STARTUP_S, orbit_radius
from _mini_controller import MiniController

C = {n: i for i, n in enumerate(TRUTH_COLUMNS)}
RATE = 20000.0


def _sim_status(observer):
    with observer.lock:
        msgs = list(observer.diagnostics)
    out = []
    for m in msgs:
        for s in m.status:
            if s.name == "amb/sim_node: lockstep":
                out.append((s.level, s.message, {kv.key: kv.value for kv in s.values}))
    return out


def test_malformed_commands_are_refused_held_and_reported(params, observer, start_bench):
    bad = {300: lambda k: [k, k / RATE, math.nan, 0.0, 0.0, 0.0, 1, 1, 1, 1],     # non-finite current
           301: lambda k: [k, k / RATE, 0.0],                                       # wrong length
           302: lambda k: [k, k / RATE, 0.1, 0.1, 0.1, 0.1, 0.5, 1, 1, 1],          # zeta not 0/1
           303: lambda k: [k, k / RATE, 50.0, 0.0, 0.0, 0.0, 1, 1, 1, 1]}           # |i| over the limit
    MiniController(observer.node, 1.0 / RATE, misbehave=lambda k: bad[k](k) if k in bad else None)
    duration = 0.05
    b = start_bench({"sim_node.sample_rate_hz": RATE, "sim_node.duration_s": duration,
                     "sim_node.startup_subscribers": 1}, nodes=("sim_node",))
    observer.wait_for(lambda: b.procs["sim_node"].poll() is not None, STARTUP_S, "sim_node to finish")
    assert b.procs["sim_node"].poll() == 0, b.procs["sim_node"].last_error()
    observer.wait_for(lambda: any(v.get("refused_commands") == "4" for _, _, v in _sim_status(observer)), 10,
                      "diagnostics reporting 4 refused commands")
    level, message, values = [s for s in _sim_status(observer) if s[2].get("refused_commands") == "4"][-1]
    assert level == b"\x01" and "refused" in message                     # WARN
    assert "out of range" in values["last_refusal"] and "i_x1" in values["last_refusal"]
    rows = observer.rows()
    assert rows.shape[0] == int(round(duration * RATE)), "the loop went on: every sample simulated"
    # the held command kept the rotor levitated: no contact, no cut
    assert "power_cut" not in observer.kinds()
    for cb in ("left", "right"):
        assert orbit_radius(rows, TRUTH_COLUMNS, cb)[-200:].max() < 0.3 * params.radial_clearance
    # nothing non-finite reached the magnets
    assert np.all(np.isfinite(rows[:, [C["amb_force_x1"], C["amb_force_y1"], C["amb_force_x2"],
                                       C["amb_force_y2"]]]))


def test_a_silent_controller_is_amplifier_power_loss(params, observer, start_bench):
    stop_at = 400
    MiniController(observer.node, 1.0 / RATE, misbehave=lambda k: "silent" if k >= stop_at else None)
    b = start_bench({"sim_node.sample_rate_hz": RATE, "sim_node.controller_timeout_s": 0.3,
                     "sim_node.real_time_factor": 0.05}, nodes=("sim_node",))
    t_stop = stop_at / RATE
    observer.wait_for(lambda: "contact" in observer.kinds(), STARTUP_S, "the rotor to drop onto a catcher")
    events = list(observer.events)
    kinds = [e["kind"] for e in events]
    assert kinds.index("controller_timeout") < kinds.index("power_cut") < kinds.index("contact")
    timeout = events[kinds.index("controller_timeout")]
    assert abs(timeout["t"] - t_stop) < 1.5 / RATE and "amplifier power lost" in timeout["detail"]
    observer.wait_for(lambda: any(lv == b"\x02" for lv, _, _ in _sim_status(observer)), 10,
                      "an ERROR on /diagnostics")
    level, message, values = [s for s in _sim_status(observer) if s[0] == b"\x02"][-1]
    assert "controller timed out" in message and int(values["controller_timeouts"]) >= 1
    ended = b.check()
    assert ended is None, f"sim_node keeps running after the timeout: {ended}"


def _amb_bench(domain, *args, **kw):
    env = {**os.environ, **domain.env()}
    return subprocess.Popen([sys.executable, "-m", "sim_node.bringup", *args], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, **kw)


def test_bring_up_names_the_failed_node_and_stops_the_others(domain):
    p = _amb_bench(domain, "up", "--no-daq", "--set", "controller_node.kp=-1")
    out, _ = p.communicate(timeout=STARTUP_S)
    assert p.returncode == 1, out
    assert "controller_node FAILED with exit code 2" in out
    assert "parameter 'kp' = -1.0 is out of range: accepted [0, 1000] V/V" in out
    assert "sim_node exit 0" in out, "sim_node was stopped cleanly"


def test_amb_bench_up_fail_and_ctrl_c(domain, observer):
    p = _amb_bench(domain, "up", "--no-daq", start_new_session=True)
    try:
        ok, message = observer.trigger("restore")          # answers once levitated
        assert ok, message
        fail = _amb_bench(domain, "fail")
        out, _ = fail.communicate(timeout=STARTUP_S)
        assert fail.returncode == 0, out
        assert "success: true" in out and "message: power cut at t=" in out
        again = _amb_bench(domain, "fail")
        out, _ = again.communicate(timeout=STARTUP_S)
        assert again.returncode == 1 and "already failed" in out
        time.sleep(0.5)
        p.send_signal(signal.SIGINT)
        out, _ = p.communicate(timeout=60)
        assert p.returncode == 0, out
        assert "stopped: sim_node exit 0, controller_node exit 0" in out
    finally:
        if p.poll() is None:
            p.kill()

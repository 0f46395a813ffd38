"""Faults the nodes handle: bad commands refused and reported, a silent controller treated as
amplifier power loss, a node that fails at bring-up named and the others stopped, Ctrl-C."""
from __future__ import annotations

import math
import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np

from amb_plant.truth import TRUTH_COLUMNS
from _graph import STARTUP_S, orbit_radius
from _mini_controller import MiniController

PROFILE = Path(__file__).resolve().parents[2] / "sim_node" / "config" / "fastdds_localhost.xml"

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


def _amb_bench(domain, *args, env=None, **kw):
    env = {**os.environ, **domain.env(), "PYTHONUNBUFFERED": "1", **(env or {})}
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


# a controller_node that misbehaves on the way down (found first on PYTHONPATH, ahead of the real one)
_STAND_IN = '''"""Stand-in controller_node for the Ctrl-C tests: STAND_IN=exit5 exits 5 on SIGINT (a node whose
shutdown fails), STAND_IN=hang ignores SIGINT and SIGTERM (a node that has to be killed)."""
import os
import signal
import time

mode = os.environ["STAND_IN"]
if mode == "exit5":
    signal.signal(signal.SIGINT, lambda *_: (print("stand-in: SIGINT, exiting 5", flush=True), os._exit(5)))
else:
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
print("stand-in controller up", flush=True)
while True:
    time.sleep(0.1)
'''


def _up_until(domain, ready, env=None, args=()):
    """amb-bench up --no-daq (the user's command); (process, its lines so far, reader) once ``ready(lines)``."""
    p = _amb_bench(domain, "up", "--no-daq", *args, start_new_session=True, env=env)
    lines: list[str] = []

    def read():
        for line in p.stdout:
            lines.append(line.rstrip("\n"))
    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    deadline = time.monotonic() + STARTUP_S
    while not ready(lines):
        assert p.poll() is None, lines
        assert time.monotonic() < deadline, f"amb-bench up not ready: {lines}"
        time.sleep(0.1)
    return p, lines, reader


def test_ctrl_c_exits_non_zero_and_names_a_node_that_exits_badly_on_sigint(domain, tmp_path):
    pkg = tmp_path / "controller_node"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "node.py").write_text(_STAND_IN)
    env = {"PYTHONPATH": f"{tmp_path}{os.pathsep}{os.environ.get('PYTHONPATH', '')}", "STAND_IN": "exit5"}
    p, lines, reader = _up_until(domain, lambda ls: any("stand-in controller up" in ln for ln in ls) and
                                 any("waiting for a controller" in ln for ln in ls), env=env)
    try:
        p.send_signal(signal.SIGINT)
        p.wait(60)
        reader.join(5)
        out = "\n".join(lines)
        assert p.returncode == 1, out
        assert "stopped: sim_node exit 0, controller_node exit 5" in out, out
        assert "controller_node did not stop cleanly: exit code 5 (last line: stand-in: SIGINT, exiting 5)" in out, out
        assert "sim_node did not stop cleanly" not in out, out
        # the closed bench tells the user how a shell running ros2 must be set up (docs/bench.md: a
        # shell without the range is found only among the profile's maxInitialPeersRange slots)
        slots = re.search(r"<maxInitialPeersRange>(\d+)</maxInitialPeersRange>", PROFILE.read_text()).group(1)
        assert (f"ros2 in another shell: export ROS_DOMAIN_ID={domain.id} ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST "
                f"(without the range a ros2 process finds this closed bench only among the domain's first "
                f"{slots} DDS participants)") in out, out
    finally:
        if p.poll() is None:
            p.kill()


def test_ctrl_c_exits_non_zero_and_names_a_node_that_had_to_be_killed(domain, observer):
    p, lines, reader = _up_until(domain, lambda ls: any("controller answered" in ln for ln in ls),
                                 args=("--stop-grace", "5"))
    ctrl = None
    try:
        ok, message = observer.trigger("restore")
        assert ok, message
        import psutil
        (ctrl,) = [c for c in psutil.Process(p.pid).children() if "controller_node.node" in " ".join(c.cmdline())]
        # SIGSTOP: it can no longer handle SIGINT or SIGTERM, only be killed. (sim_node, whose reliable
        # reader is frozen, takes ~3 s to stop: a grace of 5 s leaves it room; should it take longer
        # it gets SIGTERM and still exits 0, which is what the summary line is checked for. The
        # stopped controller costs grace + amb-bench's 5 s of SIGTERM before SIGKILL, so a shorter
        # grace is the one knob on this test's length)
        ctrl.suspend()
        p.send_signal(signal.SIGINT)
        p.wait(60)
        reader.join(5)
        out = "\n".join(lines)
        assert p.returncode == 1, out
        assert "stopped: sim_node exit 0, controller_node exit -9" in out, out
        assert ("controller_node did not stop cleanly: killed by SIGKILL; it did not stop within 5 s of SIGINT "
                "and was sent SIGKILL") in out, out
    finally:
        if p.poll() is None:
            p.kill()
        if ctrl is not None and ctrl.is_running():
            ctrl.kill()                # a stopped process never acts on the SIGTERM amb-bench's death sends


def _paper_yaml():
    import yaml
    from amb_params import DEFAULT_PARAMETERS_FILE
    return yaml.safe_load(DEFAULT_PARAMETERS_FILE.read_text())


def test_the_command_current_limit_is_i0_a_command_at_it_is_held_the_next_float_refused(observer, start_bench):
    """The plant's default limit is I0 (paper.yaml, read here as text: bias_current_A x
    command_current_limit_per_bias), where eq. 2's linear force law ends (it was 10 A = 10 I0).
    A command of exactly I0 is held; the next float above it is refused, the I0 command held for
    that sample, and /diagnostics names the value and the accepted range."""
    from std_msgs.msg import Float64MultiArray
    amb = _paper_yaml()["amb"]
    i0 = amb["bias_current_A"] * amb["command_current_limit_per_bias"]
    assert i0 == 1.0
    over = float(np.nextafter(i0, 2.0 * i0))
    at = {300: lambda k: [k, k / RATE, i0, -i0, i0, -i0, 1, 1, 1, 1],
          301: lambda k: [k, k / RATE, over, 0.0, 0.0, 0.0, 1, 1, 1, 1]}
    loop = []
    observer.node.create_subscription(Float64MultiArray, "/amb/truth/loop", lambda m: loop.append(
        np.asarray(m.data).reshape(m.layout.dim[0].size, m.layout.dim[1].size)), 200)
    MiniController(observer.node, 1.0 / RATE, misbehave=lambda k: at[k](k) if k in at else None)
    b = start_bench({"sim_node.sample_rate_hz": RATE, "sim_node.startup_subscribers": 1}, nodes=("sim_node",))
    # while it runs (the 1 Hz status; the last one of a node that exits may not get out)
    observer.wait_for(lambda: any(v.get("refused_commands") == "1" for _, _, v in _sim_status(observer)), STARTUP_S,
                      "diagnostics reporting the refused command")
    assert b.check() is None, "the plant keeps running"
    _level, _message, values = [s for s in _sim_status(observer) if s[2].get("refused_commands") == "1"][-1]
    assert values["last_refusal"] == f"control_current i_x1 = {over!r} A is out of range: accepted [-1, 1] A"
    observer.wait_for(lambda: sum(len(r) for r in list(loop)) >= 400, 10, "the loop batches")
    rows = np.concatenate(list(loop))
    by_k = {int(r[1]): r for r in rows}
    np.testing.assert_array_equal(by_k[300][6:10], [i0, -i0, i0, -i0])       # at the limit: held
    np.testing.assert_array_equal(by_k[301][6:10], [i0, -i0, i0, -i0])       # above: refused, last good held
    assert abs(by_k[302][6]) < i0, "the next good command is held again"


def test_the_command_current_limit_follows_the_bias_current():
    """With I0 overridden (1.2 A) the plant's default limit is 1.2 A: one source, paper.yaml."""
    from amb_params import load_parameters
    from sim_node.sim import sim_specs
    for bias in (1.0, 1.2):
        spec = {s.name: s for s in sim_specs(load_parameters(overrides={"amb.bias_current_A": bias}))}
        assert spec["command_current_limit_A"].default == bias * _paper_yaml()["amb"]["command_current_limit_per_bias"]

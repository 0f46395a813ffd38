"""Over DDS: the same sensitivity through controller_node (HIL), controller files in the nodes, and
the one-line refusals of bad files and bad excitation requests.

Kept short: few lines (every 50 Hz up to 2 kHz, one settling and one measured period: 4000
lockstep samples) on x1 only.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest
import yaml

import _analytic as A
from _graph import STARTUP_S
from amb_plant import load_parameters
from amb_plant.qualify import QualifyOptions, qualify

FEW = ["--channels", "x1", "--resolution-hz", "50", "--f-min-hz", "50", "--f-max-hz", "2000", "--periods", "1",
       "--settle-periods", "1"]


def _pid_file(tmp_path, params, **extra):
    num, den = A.pid_tf(params.controller)
    path = tmp_path / "pid_tf.yaml"
    path.write_text(yaml.safe_dump({"type": "transfer_function", "domain": "s", "discretisation": "tustin",
                                    "num": num, "den": den, **extra}))
    return path


def _set_excitation(observer, text):
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters
    cli = observer.node.create_client(SetParameters, "sim_node/set_parameters")
    try:
        assert cli.wait_for_service(timeout_sec=STARTUP_S)
        req = SetParameters.Request(parameters=[Parameter(name="excitation", value=ParameterValue(
            type=ParameterType.PARAMETER_STRING, string_value=text))])
        fut = cli.call_async(req)
        observer.wait_for(fut.done, STARTUP_S, "set_parameters")
        return fut.result().results[0]
    finally:
        observer.node.destroy_client(cli)


def test_the_hil_measurement_through_controller_node_gives_the_embedded_result(params, domain, observer,
                                                                                start_bench, tmp_path):
    """amb-bench qualify (the user's command) against sim_node + controller_node over DDS: G_s on the
    lines -- every 50 Hz, the running speed's harmonics included (200 Hz, 400 Hz, ...: the unbalance
    response fitted before the excitation is subtracted; without it the 200 Hz line is 22 dB off) --
    equals the analytic loop within 0.5 dB / 5 deg and the embedded measurement of the same
    request within 0.1 % (lockstep holds the command of sample k from t_k, as the embedded loop
    does; what differs is the start sample of the excitation, i.e. the unbalance phase, which a
    linear loop does not see). A bad excitation request is refused with its one-line reason first,
    and the plant keeps running."""
    b = start_bench({"sim_node.startup_subscribers": 0})
    ok, message = observer.trigger("restore")
    assert ok, message
    r = _set_excitation(observer, '{"signal": "multisine", "channel": "x1", "amplitude": 0.05, "f_min_hz": 10, '
                                  '"f_max_hz": 60000, "resolution_hz": 10}')
    assert not r.successful
    assert r.reason.startswith("parameter 'excitation': excitation: entry 'f_max_hz' = 60000 is not accepted: out of range"), r.reason
    r = _set_excitation(observer, "{signal: sine, channel: x1, amplitude: 0.6, frequency_hz: 100}")
    assert not r.successful and "onto the catcher bearings" in r.reason, r.reason
    out = tmp_path / "hil.json"
    env = {**os.environ, **domain.env()}
    run = subprocess.run([sys.executable, "-m", "sim_node.bringup", "qualify", *FEW, "--json", str(out),
                          "--timeout", "600"], env=env, capture_output=True, text=True, timeout=900)
    assert run.returncode == 0, run.stderr[-3000:]
    hil = json.loads(out.read_text())
    assert b.check() is None, "the bench kept running"
    resp = hil["response"]["x1"]
    f = np.array(resp["f_hz"])
    g = np.array(resp["gs_abs"]) * np.exp(1j * np.radians(resp["gs_deg"]))
    np.testing.assert_allclose(f, np.arange(50.0, 2000.1, 50.0), rtol=1e-12)   # the harmonics of 200 Hz too
    expected = A.sensitivity(params, f)[:, 0]
    assert np.max(np.abs(20 * np.log10(np.abs(g / expected)))) < 0.5
    assert np.max(np.abs(np.degrees(np.angle(g / expected)))) < 5.0
    emb = qualify(params, None, QualifyOptions(channels=("x1",), resolution_hz=50, f_min_hz=50, f_max_hz=2000,
                                               periods=1, settle_periods=1, liftoff=False, restore=False,
                                               amplitude_V=hil["sensitivity"]["x1"]["excitation_peak_V"],
                                               levitate_s=0.03, orbit_s=0.005)).sensitivity["x1"]
    np.testing.assert_allclose(g, emb.g_s, rtol=5e-3)
    np.testing.assert_allclose(g[2:], emb.g_s[2:], rtol=1e-3)
    assert hil["sensitivity"]["x1"]["zone"] == emb.zone == "A"
    assert hil["sensitivity"]["x1"]["peak"] == pytest.approx(emb.peak, rel=1e-3)
    # the restore over the bench: the power comes back once the rotor has rubbed rub_s (0.03 s) from its
    # first contact, as the embedded restore does (not 10 ms after the cut with the rotor in flight);
    # the service round trip may add a few ms of sim time, never less
    restore = hil["restore"]["linear"]
    st = restore["at_power_on"]
    assert st["first_contact_s"] is not None and st["first_contact_s"] < 0.02, st
    assert 0.03 - 1e-5 <= st["rub_s"] < 0.08, st
    assert 0.0 < st["contact_share_while_rubbing"] <= 1.0, st
    assert restore["lifted_off"], restore


def test_controller_node_runs_a_file_law_and_refuses_pid_gains_for_it(params, observer, start_bench, tmp_path):
    path = _pid_file(tmp_path, params)
    start_bench({"controller_node.controller_type": "transfer_function", "controller_node.controller_file": str(path)})
    ok, message = observer.trigger("restore")
    assert ok and "levitated" in message, message
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters
    cli = observer.node.create_client(SetParameters, "controller_node/set_parameters")
    assert cli.wait_for_service(timeout_sec=STARTUP_S)
    fut = cli.call_async(SetParameters.Request(parameters=[Parameter(name="kp", value=ParameterValue(
        type=ParameterType.PARAMETER_DOUBLE, double_value=3.0))]))
    observer.wait_for(fut.done, STARTUP_S, "set_parameters")
    res = fut.result().results[0]
    assert not res.successful and "parameter 'kp' does not apply: controller_type is transfer_function" in res.reason


@pytest.mark.parametrize("module,section,law,expected", [
    ("controller_node.node", "controller_node", {"num": [1.0, 2.0, 3.0], "den": [1.0, 1.0]},
     "entry 'num' = [1.0, 2.0, 3.0] is not accepted: improper transfer function"),
    ("sim_node.sim", "sim_node", {"num": [1.0], "den": [1.0, 1.0], "gain": 3},
     "entry 'gain' = 3 is not accepted: unknown key"),
])
def test_a_bad_controller_file_stops_the_node_with_exit_2_and_one_line(tmp_path, domain, module, section, law,
                                                                        expected):
    path = tmp_path / "law.yaml"
    path.write_text(yaml.safe_dump({"type": "transfer_function", "domain": "s", "discretisation": "tustin", **law}))
    values = {"controller_type": "transfer_function", "controller_file": str(path)}
    if section == "sim_node":
        values["controller_placement"] = "embedded"
    pfile = tmp_path / "params.yaml"
    pfile.write_text(yaml.safe_dump({f"/**/{section}": {"ros__parameters": values}}))
    env = {**os.environ, **domain.env()}
    p = subprocess.run([sys.executable, "-m", module, "--ros-args", "-r", "__ns:=/amb", "--params-file", str(pfile)],
                       env=env, capture_output=True, text=True, timeout=STARTUP_S)
    lines = p.stderr.strip().splitlines()
    assert p.returncode == 2, p.stderr
    assert len(lines) == 1 and lines[0].startswith(f"{section}: controller file {path}: {expected}"), lines


def test_hil_after_a_drop_and_restore_grades_as_the_embedded_loop_at_the_benchs_speed(params, domain, observer,
                                                                                      start_bench, tmp_path):
    """The issue's sequence with the user's commands: `amb-bench fail` (a real drop: 50 ms on the catcher
    bearings, the rotor slows down), `amb-bench qualify` while the power is off is refused (one line, exit
    3), `amb-bench restore`, `amb-bench qualify`: the lines sit around the speed the bench measures (which
    the observer's own truth rows confirm, below 200 Hz), and G_s equals the embedded measurement of
    the same request at that speed -- the sweep starts from a settled rotor (re-centred, integrator
    holding the weight). Tolerance: each run repeats from one period to the next within 1e-4 (measured
    7e-5), so what differs is the start: the unbalance phase at the excitation's start (the running
    speed is off a bin by < 0.1 % of a line spacing, so its leakage into the neighbouring kept line
    depends on that phase) and what is left of the slow integrator mode after the restore, which leaks
    as 1/f: measured 0.27-0.46 % on the three lowest lines (50-150 Hz), < 0.15 % above (limits 1 %
    and 0.3 %), the peak within 0.5 %. Before the fix the lines were placed around 200 Hz and the grade
    after a drop was B-D; a bench whose power was cut was silently restored and measured at once."""
    start_bench({"sim_node.startup_subscribers": 0})
    env = {**os.environ, **domain.env()}

    def bench_cmd(*args):
        return subprocess.run([sys.executable, "-m", "sim_node.bringup", *args], env=env, capture_output=True,
                              text=True, timeout=1200)
    slow = ("--wait", "600", "--timeout", "600")                  # a loaded machine: the first service answer
    run = bench_cmd("restore", *slow)
    assert run.returncode == 0, run.stdout + run.stderr
    run = bench_cmd("fail", "--no-recorder-wait", *slow)
    assert run.returncode == 0 and "power cut at t=" in run.stdout, run.stdout + run.stderr
    t_cut = float(run.stdout.split("power cut at t=")[1].split()[0])
    observer.wait_sim_time(t_cut + 0.05)
    run = bench_cmd("qualify", *FEW, "--no-restore", "--timeout", "600")
    assert run.returncode == 3, run.stderr
    assert run.stderr.strip().splitlines()[-1].startswith("amb-bench qualify: the rotor is not levitated: the "
                                                          "amplifier power is off"), run.stderr
    run = bench_cmd("restore", *slow)
    assert run.returncode == 0, run.stdout + run.stderr
    out = tmp_path / "hil.json"
    run = bench_cmd("qualify", *FEW[:-4], "--periods", "2", "--settle-periods", "1", "--json", str(out),
                    "--no-restore", "--timeout", "600")
    assert run.returncode == 0, run.stderr[-3000:]
    hil = json.loads(out.read_text())
    speed = hil["orbit"]["speed_hz"]
    rows = observer.rows()
    from amb_plant.truth import COLUMN
    after = rows[rows[:, COLUMN["t"]] > t_cut + 0.05]
    seen_hz = after[:, COLUMN["rotor_speed"]] / (2 * np.pi)
    assert speed == pytest.approx(float(np.median(seen_hz)), rel=1e-4)
    assert speed < 199.9                                     # the drop's friction slowed the rotor
    resp = hil["response"]["x1"]
    f = np.array(resp["f_hz"])
    g = np.array(resp["gs_abs"]) * np.exp(1j * np.radians(resp["gs_deg"]))
    emb = qualify(params.with_overrides({"rotor.spin_speed_hz": speed}), None, QualifyOptions(
        channels=("x1",), resolution_hz=50, f_min_hz=50, f_max_hz=2000, periods=2, settle_periods=1, liftoff=False,
        restore=False, amplitude_V=hil["sensitivity"]["x1"]["excitation_peak_V"], levitate_s=0.05,
        orbit_s=0.005)).sensitivity["x1"]
    np.testing.assert_allclose(f, emb.f_hz, rtol=1e-12)
    assert hil["sensitivity"]["x1"]["repeatability"] < 1e-3        # the measurement itself repeats
    np.testing.assert_allclose(g[:3], emb.g_s[:3], rtol=1e-2)
    np.testing.assert_allclose(g[3:], emb.g_s[3:], rtol=3e-3)
    assert hil["sensitivity"]["x1"]["zone"] == emb.zone == "A"
    assert hil["sensitivity"]["x1"]["peak"] == pytest.approx(emb.peak, rel=5e-3)

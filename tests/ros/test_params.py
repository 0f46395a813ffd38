"""Parameters: the nodes take the paper's values from paper.yaml, every parameter has a descriptor, a bad
value in the file stops the node with one line, a bad value at run time is refused."""
from __future__ import annotations

import os
import subprocess
import sys
import time

import numpy as np
import pytest
import yaml

from amb_params import DEFAULT_PARAMETERS_FILE
from sim_node.network import default_params_file
from _graph import STARTUP_S


def test_bench_file_takes_the_paper_values_from_the_one_parameter_file(params):
    """The ROS parameters file does not repeat paper.yaml's numbers; the nodes default to them."""
    from controller_node.controller_ros import controller_specs
    tree = yaml.safe_load(default_params_file().read_text())
    ctrl = tree["/**/controller_node"]["ros__parameters"]
    physics = {"kp", "ki_per_s", "kd_s", "tau_d_s", "amplifier_gain_A_per_V", "setpoint_V", "current_limit_A",
               "bias_current_A", "sample_rate_hz"}
    assert not physics & set(ctrl)
    defaults = {s.name: s.default for s in controller_specs(params)}
    c = params.controller
    assert (defaults["kp"], defaults["ki_per_s"], defaults["kd_s"], defaults["tau_d_s"]) == (c.kp, c.ki, c.kd, c.tau_d)
    assert defaults["amplifier_gain_A_per_V"] == c.amplifier_gain and defaults["setpoint_V"] == c.setpoint
    assert defaults["current_limit_A"] == c.current_limit and defaults["bias_current_A"] == params.amb.bias_current
    assert defaults["sample_rate_hz"] == c.sample_rate
    assert tree["/**"]["ros__parameters"]["use_sim_time"] is True


def _run_node(module, tmp_path, domain, section, values):
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump({f"/**/{section}": {"ros__parameters": values}}))
    env = {**os.environ, **domain.env()}
    # the bad file alone: rcl keeps the first file's value when a later file changes its type
    p = subprocess.run([sys.executable, "-m", module, "--ros-args", "-r", "__ns:=/amb", "--params-file", str(path)],
                       env=env, capture_output=True, text=True, timeout=STARTUP_S)
    return p.returncode, p.stderr.strip().splitlines()


@pytest.mark.parametrize("module,section,values,expected", [
    ("controller_node.node", "controller_node", {"kp": -1.0},
     "controller_node: parameter 'kp' = -1.0 is out of range: accepted [0, 1000] V/V"),
    ("controller_node.node", "controller_node", {"current_limit_A": 2.0},
     "controller_node: parameter 'current_limit_A' = 2.0 is out of range: accepted (0, 1] A"),
    ("controller_node.node", "controller_node", {"levitated_fraction": "high"},
     "controller_node: parameter 'levitated_fraction' = 'high' has the wrong type: expected double; "
     "accepted [0.01, 1]"),
    ("sim_node.sim", "sim_node", {"catcher": "tdcb"},
     "sim_node: parameter 'catcher' = 'tdcb' is not accepted: accepted ddcb | sdcb"),
    ("sim_node.sim", "sim_node", {"sample_rate_hz": 10.0},
     "sim_node: parameter 'sample_rate_hz' = 10.0 is out of range: accepted [1000, 1e+06] Hz"),
    ("sim_node.sim", "sim_node", {"physics_overrides": ["rotor.mass_kg=-2"]},
     "sim_node: physics parameters: rotor.mass_kg = -2"),
])
def test_bad_value_in_the_file_stops_the_node_with_one_line(tmp_path, domain, module, section, values, expected):
    code, lines = _run_node(module, tmp_path, domain, section, values)
    assert code == 2
    assert len(lines) == 1, lines
    assert lines[0].startswith(expected), lines[0]


def _param_client(observer, node):
    from rcl_interfaces.srv import DescribeParameters, GetParameters, SetParameters
    n = observer.node
    clients = {name: n.create_client(kind, f"/amb/{node}/{name}") for name, kind in
               (("set_parameters", SetParameters), ("get_parameters", GetParameters),
                ("describe_parameters", DescribeParameters))}
    for c in clients.values():
        assert c.wait_for_service(timeout_sec=STARTUP_S)
    return clients


def _call(client, request, timeout=30.0):
    future = client.call_async(request)
    deadline = time.monotonic() + timeout
    while not future.done():
        assert time.monotonic() < deadline, "no answer"
        time.sleep(0.01)
    return future.result()


def _set(clients, name, value):
    from rcl_interfaces.srv import SetParameters
    from rclpy.parameter import Parameter
    req = SetParameters.Request(parameters=[Parameter(name, value=value).to_parameter_msg()])
    return _call(clients["set_parameters"], req).results[0]


def _get(clients, name):
    from rcl_interfaces.srv import GetParameters
    from rclpy.parameter import parameter_value_to_python
    res = _call(clients["get_parameters"], GetParameters.Request(names=[name]))
    return parameter_value_to_python(res.values[0])


def test_run_time_changes_are_checked(observer, start_bench):
    start_bench(nodes=("controller_node",))
    cl = _param_client(observer, "controller_node")
    r = _set(cl, "kp", 3.0)
    assert r.successful
    assert _get(cl, "kp") == 3.0
    r = _set(cl, "kp", -1.0)
    assert not r.successful and "kp" in r.reason and "-1.0" in r.reason and "1000" in r.reason
    assert _get(cl, "kp") == 3.0, "the old value is kept"
    r = _set(cl, "current_limit_A", 1.5)
    assert not r.successful and "bias_current_A" in r.reason
    r = _set(cl, "sample_rate_hz", 50000.0)
    assert not r.successful and "read-only" in r.reason
    r = _set(cl, "kp", "fast")
    assert not r.successful
    assert _get(cl, "kp") == 3.0

    from rcl_interfaces.msg import ParameterType
    from rcl_interfaces.srv import DescribeParameters
    from controller_node.controller_ros import controller_specs
    from amb_plant import load_parameters
    names = [s.name for s in controller_specs(load_parameters())]
    descs = _call(cl["describe_parameters"], DescribeParameters.Request(names=names)).descriptors
    for spec, d in zip(controller_specs(load_parameters()), descs):
        assert d.name == spec.name and d.description
        assert d.read_only == spec.read_only
        if d.type == ParameterType.PARAMETER_DOUBLE:
            assert len(d.floating_point_range) == 1, spec.name
            assert d.description.endswith("]"), f"{spec.name}: unit in the description"
    structural = {d.name for d in descs if d.read_only}
    assert {"sample_rate_hz", "bias_current_A", "integral_preload"} <= structural


def test_sim_node_refuses_unknown_choices_at_run_time(observer, start_bench):
    start_bench(nodes=("sim_node",))
    cl = _param_client(observer, "sim_node")
    r = _set(cl, "timeout_action", "explode")
    assert not r.successful and "power_loss | wait | shutdown" in r.reason
    assert _get(cl, "timeout_action") == "power_loss"
    r = _set(cl, "catcher", "sdcb")
    assert not r.successful and "read-only" in r.reason
    r = _set(cl, "controller_timeout_s", 0.5)
    assert r.successful and _get(cl, "controller_timeout_s") == 0.5


def test_the_command_current_limit_cannot_be_raised_above_i0_at_run_time(observer, start_bench):
    """The HIL contract's guard (refuse |i_c| > I0, README) cannot be switched off by `ros2 param set`:
    command_current_limit_A is bounded by I0 from paper.yaml (read here as text); lowering it is allowed."""
    from rcl_interfaces.srv import DescribeParameters
    amb = yaml.safe_load(DEFAULT_PARAMETERS_FILE.read_text())["amb"]
    i0 = amb["bias_current_A"] * amb["command_current_limit_per_bias"]
    start_bench(nodes=("sim_node",))
    cl = _param_client(observer, "sim_node")
    for bad in (1000.0, 2.0 * i0, float(np.nextafter(i0, 2.0 * i0))):
        r = _set(cl, "command_current_limit_A", bad)
        assert not r.successful, bad
        assert _get(cl, "command_current_limit_A") == i0, "the guard is kept"
    d = _call(cl["describe_parameters"], DescribeParameters.Request(names=["command_current_limit_A"])).descriptors[0]
    assert d.floating_point_range[0].to_value == i0
    r = _set(cl, "command_current_limit_A", 0.5 * i0)
    assert r.successful and _get(cl, "command_current_limit_A") == 0.5 * i0


def test_an_integer_for_a_double_parameter_is_taken_when_in_range(observer, start_bench):
    """`ros2 param set /amb/controller_node kp 3` sends an INTEGER (issue 19, item 11): it is taken
    as the double 3.0 (the parameter keeps its type), out of range it is refused with the range,
    and a double parameter of another node (sim_node, its own callbacks) takes one too."""
    from rcl_interfaces.msg import ParameterType
    from rcl_interfaces.srv import GetParameters
    start_bench(nodes=("controller_node", "sim_node"))
    cl = _param_client(observer, "controller_node")
    r = _set(cl, "kp", 3)
    assert r.successful, r.reason
    res = _call(cl["get_parameters"], GetParameters.Request(names=["kp"]))
    assert res.values[0].type == ParameterType.PARAMETER_DOUBLE and res.values[0].double_value == 3.0
    r = _set(cl, "kp", 5000)
    assert not r.successful and "kp" in r.reason and "5000" in r.reason and "1000" in r.reason
    assert _get(cl, "kp") == 3.0, "the old value is kept"
    r = _set(cl, "kp", True)
    assert not r.successful, "a bool is no number"
    sim = _param_client(observer, "sim_node")
    r = _set(sim, "controller_timeout_s", 2)
    assert r.successful, r.reason
    assert _get(sim, "controller_timeout_s") == 2.0

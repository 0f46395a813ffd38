"""The launch file for machines with ROS 2 (no launch/launch_ros here): evaluated against stand-ins
of the launch API, it must start the very nodes `amb-bench up` starts, in namespace amb, with the
same parameters file and the same network environment (closed to other machines by default:
LOCALHOST discovery and the installed Fast DDS loopback profile; open with SUBNET)."""
import importlib.util
import runpy
import sys
import types
from importlib.metadata import entry_points
from pathlib import Path

import pytest

from sim_node.network import LOCALHOST_PROFILE, PROFILE_VARS

ROOT = Path(__file__).resolve().parents[2]
LAUNCH = ROOT / "sim_node" / "launch" / "bench.launch.py"


class _Recorded:
    def __init__(self, *args, **kwargs):
        self.args, self.kwargs = args, kwargs


@pytest.fixture
def launch_api(monkeypatch, tmp_path):
    """Stand-in modules recording what the launch file builds."""
    share = tmp_path / "share" / "sim_node"
    (share / "config").mkdir(parents=True)
    mods = {}
    for name in ("launch", "launch.actions", "launch.conditions", "launch.event_handlers", "launch.events",
                 "launch.substitutions", "launch_ros", "launch_ros.actions", "ament_index_python",
                 "ament_index_python.packages"):
        mods[name] = types.ModuleType(name)
        monkeypatch.setitem(sys.modules, name, mods[name])
    mods["launch"].LaunchDescription = _Recorded
    for attr in ("DeclareLaunchArgument", "EmitEvent", "RegisterEventHandler", "SetEnvironmentVariable",
                 "UnsetEnvironmentVariable"):
        setattr(mods["launch.actions"], attr, type(attr, (_Recorded,), {}))
    mods["launch.conditions"].IfCondition = type("IfCondition", (_Recorded,), {})
    mods["launch.event_handlers"].OnProcessExit = type("OnProcessExit", (_Recorded,), {})
    mods["launch.events"].Shutdown = type("Shutdown", (_Recorded,), {})
    mods["launch.substitutions"].LaunchConfiguration = type("LaunchConfiguration", (_Recorded,), {})
    mods["launch.substitutions"].PythonExpression = type("PythonExpression", (_Recorded,), {})
    mods["launch_ros.actions"].Node = type("Node", (_Recorded,), {})
    mods["ament_index_python.packages"].get_package_share_directory = lambda pkg: str(share)
    return share


def _evaluate():
    spec = importlib.util.spec_from_file_location("bench_launch", LAUNCH)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.generate_launch_description()


def test_launch_file_starts_the_bench_nodes_with_the_bench_parameters(launch_api):
    from sim_node.bringup import NODES, default_params_file
    desc = _evaluate()
    items = desc.args[0]
    nodes = [i for i in items if type(i).__name__ == "Node"]
    assert {n.kwargs["name"] for n in nodes} == set(NODES) == {"sim_node", "controller_node", "daq_node",
                                                               "foxglove_bridge"}
    scripts = {ep.name: ep.value for ep in entry_points(group="console_scripts")}
    for n in nodes:
        kw = n.kwargs
        assert kw["namespace"] == "amb" and kw["name"] == kw["executable"]
        # the executable is the package's console script, the module amb-bench runs
        assert scripts[kw["executable"]] == NODES[kw["name"]] + ":main"
        assert NODES[kw["name"]].split(".")[0] == kw["package"]
        assert type(kw["parameters"][0]).__name__ == "LaunchConfiguration"
        assert kw["parameters"][0].args == ("params_file",)
    args = {a.args[0]: a.kwargs["default_value"] for a in items if type(a).__name__ == "DeclareLaunchArgument"}
    assert Path(args["params_file"]) == launch_api / "config" / "bench.yaml"
    assert args["catcher"] == "ddcb" and args["daq"] == "true"
    # the installed file is the one amb-bench uses (setup.py installs config/*.yaml into share)
    assert default_params_file().name == "bench.yaml"
    assert (ROOT / "sim_node" / "config" / "bench.yaml").read_text() == default_params_file().read_text()


def _substitute(value, arguments: dict):
    """A launch substitution as launch would evaluate it: LaunchConfiguration -> the argument's text,
    PythonExpression -> eval of its pieces joined (launch evaluates it with the math module)."""
    kind = type(value).__name__
    if kind == "LaunchConfiguration":
        return arguments[value.args[0]]
    if kind == "PythonExpression":
        import math
        return eval("".join(_substitute(v, arguments) for v in value.args[0]), {"math": math})
    return value


@pytest.mark.parametrize("daq,expected", [("true", 1), ("True", 1), ("false", 0), ("False", 0)])
def test_launch_file_holds_sample_0_for_the_recorder_with_daq_node_as_amb_bench_does(launch_api, daq, expected):
    """amb-bench up sets sim_node.startup_recorders = 1 when it starts daq_node (Bench); the launch
    file must do the same for daq:=true, or a ros2-launched bench's first bag misses its start."""
    from sim_node.bringup import Bench
    nodes = {n.kwargs["name"]: n for n in _evaluate().args[0] if type(n).__name__ == "Node"}
    overrides = nodes["sim_node"].kwargs["parameters"][1]
    assert _substitute(overrides["startup_recorders"], {"daq": daq}) == expected
    with_daq = Bench(nodes=("sim_node", "controller_node", "daq_node"))
    without = Bench(nodes=("sim_node", "controller_node"))
    assert with_daq.sets.get("sim_node.startup_recorders") == 1
    assert without.sets.get("sim_node.startup_recorders", 0) == 0


NETWORK_VARS = ("ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_STATIC_PEERS") + PROFILE_VARS


def _env_actions(items):
    """({name: value} set, [names] unset) by the launch description, and the index of its first Node."""
    sets = {a.args[0]: a.args[1] for a in items if type(a).__name__ == "SetEnvironmentVariable"}
    unsets = [a.args[0] for a in items if type(a).__name__ == "UnsetEnvironmentVariable"]
    last_env = max((i for i, a in enumerate(items) if "EnvironmentVariable" in type(a).__name__), default=-1)
    first_node = min(i for i, a in enumerate(items) if type(a).__name__ == "Node")
    assert last_env < first_node, "the environment is set before any node starts"
    return sets, unsets


def test_launch_file_closes_the_bench_by_default(launch_api, monkeypatch):
    for var in NETWORK_VARS:
        monkeypatch.delenv(var, raising=False)
    sets, unsets = _env_actions(_evaluate().args[0])
    profile = str(launch_api / "config" / LOCALHOST_PROFILE)          # the installed copy
    assert sets == {"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST", **{v: profile for v in PROFILE_VARS}}
    assert unsets == []


def test_launch_file_keeps_an_explicit_setting_and_opens_with_subnet(launch_api, monkeypatch):
    from sim_node.network import localhost_profile_file
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "SUBNET")
    for var in PROFILE_VARS:                                           # as the Makefile exports them
        monkeypatch.setenv(var, str(localhost_profile_file()))
    sets, unsets = _env_actions(_evaluate().args[0])
    assert sets == {} and sorted(unsets) == sorted(PROFILE_VARS)
    # a profiles file of the user's own is left alone, closed or open
    for rng in ("LOCALHOST", "SUBNET"):
        monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", rng)
        monkeypatch.setenv(PROFILE_VARS[0], "/home/me/my_fastdds.xml")
        monkeypatch.delenv(PROFILE_VARS[1], raising=False)
        assert _env_actions(_evaluate().args[0]) == ({}, [])


def test_setup_installs_the_loopback_profile_next_to_the_parameters(monkeypatch):
    import setuptools
    seen = {}
    monkeypatch.setattr(setuptools, "setup", lambda **kw: seen.update(kw))
    monkeypatch.chdir(ROOT / "sim_node")
    runpy.run_path("setup.py")
    config = dict(seen["data_files"])["share/sim_node/config"]
    assert "config/bench.yaml" in config and f"config/{LOCALHOST_PROFILE}" in config

"""The launch file for machines with ROS 2 (no launch/launch_ros here): evaluated against stand-ins
of the launch API, it must start the very nodes `amb-bench up` starts, in namespace amb, with the
same parameters file."""
import importlib.util
import sys
import types
from importlib.metadata import entry_points
from pathlib import Path

import pytest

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
    for attr in ("DeclareLaunchArgument", "EmitEvent", "RegisterEventHandler"):
        setattr(mods["launch.actions"], attr, type(attr, (_Recorded,), {}))
    mods["launch.conditions"].IfCondition = type("IfCondition", (_Recorded,), {})
    mods["launch.event_handlers"].OnProcessExit = type("OnProcessExit", (_Recorded,), {})
    mods["launch.events"].Shutdown = type("Shutdown", (_Recorded,), {})
    mods["launch.substitutions"].LaunchConfiguration = type("LaunchConfiguration", (_Recorded,), {})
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
    assert {n.kwargs["package"] for n in nodes} == set(NODES) == {"sim_node", "controller_node", "daq_node"}
    scripts = {ep.name: ep.value for ep in entry_points(group="console_scripts")}
    for n in nodes:
        kw = n.kwargs
        assert kw["namespace"] == "amb" and kw["name"] == kw["package"]
        # the executable is the package's console script, the module amb-bench runs
        assert scripts[kw["executable"]] == NODES[kw["package"]] + ":main"
        assert type(kw["parameters"][0]).__name__ == "LaunchConfiguration"
        assert kw["parameters"][0].args == ("params_file",)
    args = {a.args[0]: a.kwargs["default_value"] for a in items if type(a).__name__ == "DeclareLaunchArgument"}
    assert Path(args["params_file"]) == launch_api / "config" / "bench.yaml"
    assert args["catcher"] == "ddcb" and args["daq"] == "true"
    # the installed file is the one amb-bench uses (setup.py installs config/*.yaml into share)
    assert default_params_file().name == "bench.yaml"
    assert (ROOT / "sim_node" / "config" / "bench.yaml").read_text() == default_params_file().read_text()

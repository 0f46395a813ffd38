"""The ROS install path installs everything the packages' code imports (docs/bench.md, "With a ROS 2 Jazzy
install").

On a ROS machine `rosdep install` reads the package.xml files and `pip install -r
requirements-ros.txt` adds what has no rosdep key; `make setup` instead installs everything into
one venv, so a missing declaration would never show in the other tests. Every third-party module
that a package's code imports must therefore be declared in that package's package.xml (as its
rosdep key) or be listed, pinned as in constraints.txt, in requirements-ros.txt.
"""
from __future__ import annotations

import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from _imports import absolute_imports

ROOT = Path(__file__).resolve().parents[2]
SRC = ROOT / "ros_ws" / "src"

# import name -> rosdep key (python.yaml of rosdistro); ROS packages are their own keys
ROSDEP = {"numpy": "python3-numpy", "scipy": "python3-scipy", "yaml": "python3-yaml",
          "matplotlib": "python3-matplotlib", "tqdm": "python3-tqdm", "psutil": "python3-psutil"}
ROS_PACKAGES = {"rclpy", "std_msgs", "std_srvs", "sensor_msgs", "geometry_msgs", "rosgraph_msgs",
                "diagnostic_msgs", "rcl_interfaces", "builtin_interfaces", "tf2_msgs", "launch",
                "launch_ros", "ament_index_python"}
# import name -> PyPI distribution, for modules without a rosdep key
PIP_ONLY = {"numba": "numba", "mcap": "mcap", "mcap_ros2": "mcap-ros2-support", "rosbags": "rosbags",
            "dask": "dask", "distributed": "distributed", "pyarrow": "pyarrow", "foxglove": "foxglove-sdk",
            "websockets": "websockets", "control": "control", "SALib": "SALib"}


def _packages():
    out = {}
    for link in sorted(SRC.iterdir()):
        root = ET.parse(link / "package.xml").getroot()
        out[root.findtext("name")] = (link.resolve(), root)
    return out


PACKAGES = _packages()
WORKSPACE_MODULES = {p.parent.name for d, _ in PACKAGES.values() for p in d.glob("*/__init__.py")}


def _third_party_imports(pkg_dir: Path) -> dict[str, str]:
    found = {}
    for path, mod in absolute_imports(pkg_dir, skip_parts=("test", "build")):
        top = mod.split(".")[0]
        if path.name != "setup.py" and top not in sys.stdlib_module_names and top not in WORKSPACE_MODULES:
            found.setdefault(top, str(path.relative_to(pkg_dir)))
    return found


def _pins(path: Path) -> dict[str, str]:
    out = {}
    for line in path.read_text().splitlines():
        line = line.split("#")[0].strip()
        if "==" in line:
            name, version = line.split("==")
            out[name.split("[")[0].strip().lower()] = version.strip()
    return out


@pytest.mark.parametrize("name", sorted(PACKAGES))
def test_every_import_is_declared_for_rosdep_or_pip(name):
    pkg_dir, root = PACKAGES[name]
    declared = {e.text.strip() for e in root.iter() if e.tag.endswith("depend") and e.text}
    ros_pip = _pins(ROOT / "requirements-ros.txt")
    missing = []
    for mod, where in _third_party_imports(pkg_dir).items():
        if mod in ROS_PACKAGES:
            ok = mod in declared
        elif mod in ROSDEP:
            ok = ROSDEP[mod] in declared
        elif mod in PIP_ONLY:
            ok = PIP_ONLY[mod].lower() in ros_pip
        else:
            ok = False
        if not ok:
            missing.append(f"{mod} (imported by {where})")
    assert not missing, f"{name}: not installed on the ROS path: {missing}"


def test_ros_pip_requirements_are_pinned_as_the_venv():
    ros_pip = _pins(ROOT / "requirements-ros.txt")
    constraints = _pins(ROOT / "constraints.txt")
    assert ros_pip, "requirements-ros.txt lists nothing"
    for dist, version in ros_pip.items():
        assert constraints.get(dist) == version, f"{dist}=={version}: constraints.txt pins {constraints.get(dist)}"


def test_docs_give_the_install_steps_of_the_ros_path():
    text = (ROOT / "docs" / "bench.md").read_text()
    assert "rosdep install --from-paths ros_ws/src" in text
    assert "pip install -r requirements-ros.txt" in text

"""The workspace's packages form a DAG, their package.xml says what their code imports, and the
lower packages work with the higher ones absent.

Layering (docs/architecture.md): amb_common (amb_params, amb_ros) <- controller_node (amb_control,
controller_node) <- sim_node (amb_plant, sim_node) <- daq_node (amb_daq, daq_node). colcon cannot
order a cycle, and a module that imports a package its package.xml does not name works here only
because `make setup` installs every package into one venv; on a ROS machine it breaks.
"""
from __future__ import annotations

import graphlib
import subprocess
import sys
import textwrap
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from _imports import absolute_imports

ROOT = Path(__file__).resolve().parents[2]
SRC = ROOT / "ros_ws" / "src"
DEPEND_TAGS = ("depend", "build_depend", "exec_depend", "test_depend", "buildtool_depend")


def _packages() -> dict[str, Path]:
    """Workspace package name -> its directory (the symlinks in ros_ws/src, as colcon sees them)."""
    out = {}
    for link in sorted(SRC.iterdir()):
        root = ET.parse(link / "package.xml").getroot()
        out[root.findtext("name")] = link.resolve()
    return out


PACKAGES = _packages()


def _python_packages(pkg_dir: Path) -> set[str]:
    """Top-level Python packages a ROS package ships (directories with an __init__.py)."""
    return {p.parent.name for p in pkg_dir.glob("*/__init__.py")}


OWNER = {mod: name for name, d in PACKAGES.items() for mod in _python_packages(d)}


def _declared(name: str) -> set[str]:
    root = ET.parse(PACKAGES[name] / "package.xml").getroot()
    return {e.text.strip() for tag in DEPEND_TAGS for e in root.findall(tag)} & set(PACKAGES)


def _imported(name: str) -> dict[str, list[str]]:
    """Workspace package -> files of ``name`` importing it (every import statement, lazy ones too)."""
    found: dict[str, list[str]] = {}
    for path, mod in absolute_imports(PACKAGES[name]):
        owner = OWNER.get(mod.split(".")[0])
        if owner is not None and owner != name:
            found.setdefault(owner, []).append(str(path.relative_to(ROOT)))
    return found


def test_the_four_packages_are_in_the_workspace():
    assert set(PACKAGES) == {"amb_common", "controller_node", "sim_node", "daq_node"}
    assert OWNER == {"amb_params": "amb_common", "amb_ros": "amb_common",
                     "amb_control": "controller_node", "controller_node": "controller_node",
                     "amb_plant": "sim_node", "sim_node": "sim_node",
                     "amb_daq": "daq_node", "daq_node": "daq_node"}


def test_package_dependencies_form_a_dag_with_the_layering_of_the_readme():
    graph = {name: _declared(name) for name in PACKAGES}
    order = list(graphlib.TopologicalSorter(graph).static_order())     # CycleError on a cycle
    assert graph == {"amb_common": set(), "controller_node": {"amb_common"},
                     "sim_node": {"amb_common", "controller_node"}, "daq_node": {"amb_common", "sim_node"}}
    assert order == ["amb_common", "controller_node", "sim_node", "daq_node"]


@pytest.mark.parametrize("name", sorted(PACKAGES))
def test_package_xml_names_exactly_the_workspace_packages_the_code_imports(name):
    imported = _imported(name)
    declared = _declared(name)
    undeclared = {k: v for k, v in imported.items() if k not in declared}
    assert not undeclared, f"{name} imports packages its package.xml does not name: {undeclared}"
    assert set(imported) == declared, f"{name}: declared {sorted(declared)}, imported {sorted(imported)}"


_BLOCKED_RUN = textwrap.dedent("""
    import importlib, pkgutil, sys

    BLOCKED = set(sys.argv[1].split(","))

    class Blocker:
        '''Makes the higher packages unimportable, as on a machine where only the lower ones exist.'''
        def find_spec(self, name, path=None, target=None):
            if name.split(".")[0] in BLOCKED:
                raise ImportError(f"blocked for this test: {name}")
            return None

    sys.meta_path.insert(0, Blocker())
    names = []
    for top in sys.argv[2].split(","):
        pkg = importlib.import_module(top)
        names.append(top)
        for info in pkgutil.walk_packages(pkg.__path__, top + "."):
            importlib.import_module(info.name)
            names.append(info.name)
    if "controller_node" in sys.argv[2]:
        # the controller core on the paper's parameters: one sample carries the rotor's weight
        from amb_params import load_parameters
        from controller_node.controller_core import ControllerCore
        core = ControllerCore(load_parameters())
        current, zeta = core.step(0, 0.0, [2.5, 2.5, 2.5, 2.5])
        assert list(zeta) == [1.0] * 4
    assert not BLOCKED & {n.split(".")[0] for n in sys.modules}
    print(" ".join(names))
""")


@pytest.mark.parametrize("name,blocked", [
    ("amb_common", ("controller_node", "sim_node", "daq_node")),
    ("controller_node", ("sim_node", "daq_node")),
])
def test_lower_packages_import_with_the_higher_ones_unimportable(name, blocked):
    """Every module of the package imports (and the controller core runs a sample) in a process
    where the packages above it raise ImportError."""
    mods = sorted(m for m, owner in OWNER.items() if owner == name)
    hidden = sorted(m for m, owner in OWNER.items() if owner in blocked)
    run = subprocess.run([sys.executable, "-c", _BLOCKED_RUN, ",".join(hidden), ",".join(mods)],
                         capture_output=True, text=True, timeout=120, cwd="/")
    assert run.returncode == 0, run.stderr[-3000:]
    imported = run.stdout.split()
    expected = {p.relative_to(PACKAGES[name]).with_suffix("").as_posix().replace("/", ".").removesuffix(".__init__")
                for m in mods for p in (PACKAGES[name] / m).rglob("*.py")}
    assert set(imported) == expected

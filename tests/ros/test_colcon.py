"""ros_ws is a colcon workspace that builds and tests with colcon from PyPI, as on a ROS machine.

Build, install and log bases go to a temporary directory so the test leaves the tree clean
(`make colcon` builds in ros_ws/build, ros_ws/install as usual).
"""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

WS = Path(__file__).resolve().parents[2] / "ros_ws"


def _colcon():
    exe = Path(sys.executable).with_name("colcon")
    return str(exe) if exe.exists() else shutil.which("colcon")


@pytest.mark.skipif(_colcon() is None, reason="colcon is not installed")
def test_colcon_build_then_test(tmp_path, domain):
    colcon = _colcon()
    bases = ["--build-base", str(tmp_path / "build"), "--install-base", str(tmp_path / "install")]
    # the packages' own tests run on a domain of the locked pool (not one the other worker holds)
    env = {**os.environ, **domain.env()}
    log = ["--log-base", str(tmp_path / "log")]
    # one listing (a colcon start-up is 1.5-2.5 s): the topological one names every package too
    ordered = subprocess.run([colcon, *log, "list", "--names-only", "--topological-order"], cwd=WS,
                             capture_output=True, text=True, env=env)
    assert ordered.returncode == 0, ordered.stderr
    assert {"amb_common", "sim_node", "controller_node", "daq_node"} <= set(ordered.stdout.split()), \
        "symlinks in src/ followed"
    assert ordered.stdout.split() == ["amb_common", "controller_node", "sim_node", "daq_node"], \
        "colcon orders the packages by their package.xml dependencies (a DAG)"
    build = subprocess.run([colcon, *log, "build", *bases], cwd=WS, capture_output=True, text=True, env=env,
                           timeout=900)
    assert build.returncode == 0, build.stdout + build.stderr
    install = tmp_path / "install"
    for pkg, exe in (("sim_node", "sim_node"), ("sim_node", "amb-bench"), ("controller_node", "controller_node")):
        assert (install / pkg / "lib" / pkg / exe).exists(), f"ros2 run {pkg} {exe} finds it"
    assert (install / "amb_common" / "share" / "ament_index" / "resource_index" / "packages" / "amb_common").exists()
    share = install / "sim_node" / "share" / "sim_node"
    assert (share / "config" / "bench.yaml").exists() and (share / "launch" / "bench.launch.py").exists()
    assert (share / "config" / "fastdds_localhost.xml").exists(), "the loopback-only transport profile is installed"
    assert (install / "controller_node" / "share" / "ament_index" / "resource_index" / "packages" /
            "controller_node").exists()
    test = subprocess.run([colcon, *log, "test", *bases], cwd=WS, capture_output=True, text=True, env=env,
                          timeout=900)
    assert test.returncode == 0, test.stdout + test.stderr
    result = subprocess.run([colcon, "test-result", "--test-result-base", str(tmp_path / "build"), "--verbose"],
                            cwd=WS, capture_output=True, text=True, env=env)
    assert result.returncode == 0, result.stdout + result.stderr
    assert "0 errors, 0 failures" in result.stdout

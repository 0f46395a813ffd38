"""Shared fixtures of the daq tests: a real drop from amb_plant (compiled once per session) and
helpers to run daq_node as a process on a private ROS domain."""
from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))


@pytest.fixture(scope="session")
def params():
    from amb_plant import load_parameters
    return load_parameters()


@pytest.fixture(scope="session")
def ddcb_drop(params):
    from amb_plant.scenario import run_drop
    return run_drop(params, "ddcb", seed=1, after_drop=0.25)


@pytest.fixture(scope="session")
def sdcb_drop(params):
    from amb_plant.scenario import run_drop
    return run_drop(params, "sdcb", seed=1, after_drop=0.25)


@pytest.fixture(scope="session")
def instruments():
    from amb_daq.params import load_instruments
    return load_instruments()


@pytest.fixture()
def ros_domain():
    """A private ROS domain per test (other test processes on this machine stay apart)."""
    return 1 + (os.getpid() * 7 + int(time.monotonic() * 1000)) % 100


def node_env(domain):
    env = dict(os.environ)
    env["ROS_DOMAIN_ID"] = str(domain)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["PYTHONUNBUFFERED"] = "1"
    return env


def start_daq_node(domain, *ros_args, preexec_fn=None, log=None):
    exe = Path(sys.executable).with_name("daq_node")
    cmd = [str(exe), "--ros-args", "-p", "use_sim_time:=true"]
    for a in ros_args:
        cmd += ["-p", a]
    out = open(log, "w") if log else subprocess.DEVNULL
    return subprocess.Popen(cmd, env=node_env(domain), stdout=out, stderr=subprocess.STDOUT,
                            preexec_fn=preexec_fn)


@pytest.fixture()
def ros_context(ros_domain):
    import rclpy
    ctx = rclpy.context.Context()
    rclpy.init(context=ctx, domain_id=ros_domain)
    yield ctx
    rclpy.try_shutdown(context=ctx)

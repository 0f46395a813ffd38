"""Shared fixtures of the daq tests: a real drop from amb_plant (compiled once per session),
helpers to run daq_node as a process on a private ROS domain, and a check at the end of the
session that every bag the tests wrote is in log-time order (read with the mcap library's reader,
in file order)."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))

from _graph import DAQ_DOMAINS, Domain  # noqa: E402  (tests/ros, put on the path by tests/conftest.py)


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
    """A private ROS domain per test, 1-100, held with the file lock of tests/ros/_graph.py until
    the test ends (the other xdist worker and other test runs on this machine stay apart)."""
    d = Domain(DAQ_DOMAINS)
    yield d.id
    d.release()


def node_env(domain):
    env = dict(os.environ)
    env["ROS_DOMAIN_ID"] = str(domain)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["PYTHONUNBUFFERED"] = "1"
    return env


def start_daq_node(domain, *ros_args, preexec_fn=None, log=None, cwd=None, env=None):
    exe = Path(sys.executable).with_name("daq_node")
    cmd = [str(exe), "--ros-args", "-p", "use_sim_time:=true"]
    for a in ros_args:
        cmd += ["-p", a]
    out = open(log, "w") if log else subprocess.DEVNULL
    return subprocess.Popen(cmd, env={**node_env(domain), **(env or {})}, stdout=out, stderr=subprocess.STDOUT,
                            preexec_fn=preexec_fn, cwd=cwd)


def out_of_order(mcap_path) -> list[tuple[int, str, int, int]]:
    """Messages whose log time is earlier than that of a message before them in the file:
    [(index in the file, topic, log time, latest log time before it)], read with the mcap
    library's reader in file order (what ``mcap doctor --strict-message-order`` checks)."""
    from mcap.reader import make_reader
    bad, latest = [], None
    with open(mcap_path, "rb") as f:
        reader = make_reader(f)
        for i, (_schema, channel, message) in enumerate(reader.iter_messages(log_time_order=False)):
            if latest is not None and message.log_time < latest:
                bad.append((i, channel.topic, message.log_time, latest))
            latest = message.log_time if latest is None else max(latest, message.log_time)
    return bad


@pytest.fixture(scope="session", autouse=True)
def every_bag_is_in_log_time_order(tmp_path_factory):
    """After the session: every bag under the session's tmp directories (the tests write theirs
    there) holds its messages in log-time order in the file."""
    yield
    base = tmp_path_factory.getbasetemp()
    bags = [p for p in base.rglob("*_0.mcap") if (p.parent / "metadata.yaml").exists()]
    problems = {}
    for mcap_path in bags:
        bad = out_of_order(mcap_path)
        if bad:
            problems[str(mcap_path)] = (len(bad), bad[:3])
    assert not problems, f"bags with messages out of log-time order: {problems}"


@pytest.fixture()
def ros_context(ros_domain):
    import rclpy
    ctx = rclpy.context.Context()
    rclpy.init(context=ctx, domain_id=ros_domain)
    yield ctx
    rclpy.try_shutdown(context=ctx)

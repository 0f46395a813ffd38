"""Fixtures of the ROS tests: the real nodes as separate processes over DDS, on a private domain."""
from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))

from _graph import bench  # noqa: E402


@pytest.fixture()
def start_bench(domain):
    """start_bench(sets, nodes) -> a running Bench; every bench is stopped at teardown."""
    started = []

    def start(sets=None, nodes=("sim_node", "controller_node")):
        b = bench(domain, sets, nodes)
        started.append(b)
        return b.start()

    yield start
    for b in started:
        b.stop()


def assert_alive(b):
    ended = b.check()
    if ended is not None:
        name, code = ended
        raise AssertionError(f"{name} exited with code {code}: {b.procs[name].last_error()}\n" +
                             "\n".join(b.procs[name].tail))

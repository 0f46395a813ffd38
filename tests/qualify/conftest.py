"""Qualification tests: the analytic loop model (_analytic) is imported from here."""
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))

import pytest  # noqa: E402


@pytest.fixture()
def start_bench(domain):
    """start_bench(sets, nodes) -> a running Bench on the test's private domain, stopped at teardown."""
    from _graph import bench
    started = []

    def start(sets=None, nodes=("sim_node", "controller_node")):
        b = bench(domain, sets, nodes)
        started.append(b)
        return b.start()

    yield start
    for b in started:
        b.stop()

"""Shared fixtures. Tests run from the repo root with the packages installed by `make setup`."""
import os
import sys
from pathlib import Path

import pytest

# the DDS helpers (tests/ros/_graph.py) serve the ROS and the fault suites
sys.path.insert(0, str(Path(__file__).parent / "ros"))

os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")


@pytest.fixture(scope="session")
def params():
    from amb_plant import load_parameters
    return load_parameters()


@pytest.fixture()
def domain():
    """A private ROS domain id from the file-locked pool of tests/ros/_graph.py (DDS suites)."""
    from _graph import Domain
    d = Domain()
    yield d
    d.release()


@pytest.fixture()
def observer(domain):
    """An rclpy observer node on the private domain, closed at teardown."""
    from _graph import Observer
    obs = Observer(domain)
    yield obs
    obs.close()

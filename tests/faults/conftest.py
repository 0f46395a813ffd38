"""Fixtures of the fault tests: a private ROS domain (the pool of tests/ros/_graph.py), an observer
node on it, and benches that are always stopped at teardown (SIGINT, SIGTERM, SIGKILL)."""
from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))

from _faults import Domain, Observer  # noqa: E402


@pytest.fixture()
def domain():
    d = Domain()
    yield d
    d.release()


@pytest.fixture()
def observer(domain):
    obs = Observer(domain)
    yield obs
    obs.close()


@pytest.fixture()
def benches():
    """A list the test appends its Bench objects to; all are stopped at teardown."""
    started = []
    yield started
    for b in started:
        b.stop()

"""Fixtures of the fault tests: benches that are always stopped at teardown (SIGINT, SIGTERM,
SIGKILL). The private domain and the observer node come from tests/conftest.py."""
from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))


@pytest.fixture()
def benches():
    """A list the test appends its Bench objects to; all are stopped at teardown."""
    started = []
    yield started
    for b in started:
        b.stop()

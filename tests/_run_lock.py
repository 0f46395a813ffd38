"""The ``alone`` marker: a test that must have no other test beside it on the other xdist worker
(a figure of CPU time, memory or scheduling that a neighbour would disturb).

A readers/writer lock over the run's workers, writer first: every test holds the run's lock
shared for its whole protocol (set-up, call, tear-down, so module and session fixtures it builds
are inside); an ``alone`` test first closes the turnstile (no new test starts), waits for the
running ones, then holds the lock exclusively. One lock per run (xdist's ``testrunuid``); a serial
run takes no lock. Loaded by tests/conftest.py; ``-p _run_lock`` loads it on its own.
"""
from __future__ import annotations

import fcntl
from contextlib import contextmanager
from pathlib import Path

import pytest

LOCK_DIR = Path("/tmp/amb_bench_test_runs")
MARKER = "alone(reason): run with no other test beside it (CPU, memory or timing figures a neighbour would disturb)"


def register(config) -> None:
    config.addinivalue_line("markers", MARKER)


@contextmanager
def run_lock(config, exclusive: bool):
    uid = getattr(config, "workerinput", {}).get("testrunuid")
    if uid is None:                                     # not an xdist worker: nothing runs beside it
        yield
        return
    LOCK_DIR.mkdir(exist_ok=True)
    with open(LOCK_DIR / f"{uid}.turnstile", "a") as gate, open(LOCK_DIR / f"{uid}.lock", "a") as lock:
        fcntl.flock(gate, fcntl.LOCK_EX)
        if not exclusive:
            fcntl.flock(gate, fcntl.LOCK_UN)
        fcntl.flock(lock, fcntl.LOCK_EX if exclusive else fcntl.LOCK_SH)
        try:
            yield
        finally:
            fcntl.flock(lock, fcntl.LOCK_UN)
            fcntl.flock(gate, fcntl.LOCK_UN)


def pytest_configure(config):
    register(config)


@pytest.hookimpl(wrapper=True)
def pytest_runtest_protocol(item, nextitem):
    with run_lock(item.config, exclusive=item.get_closest_marker("alone") is not None):
        return (yield)

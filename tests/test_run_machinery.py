"""The machinery of `make test`'s two xdist workers: an ``alone`` test (tests/_run_lock.py) has no
other test beside it; a session fixture's work shared with tests/_run_once.py is done once per
run, not once per worker. (The locked ROS domains: tests/daq/test_domains.py.)"""
from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

HERE = Path(__file__).parent

# each test of the run below appends "<name> start|end <monotonic s> <worker>" to a shared file;
# the alone test comes first (one worker takes it while the other takes the first plain ones:
# without the lock they overlap) and every test lasts 0.3 s
_RUN = '''
import os, time
import pytest

LOG = os.environ["AMB_TEST_TRACE"]


def _trace(name, what):
    with open(LOG, "a") as f:
        f.write(f"{name} {what} {time.monotonic():.6f} {os.environ['PYTEST_XDIST_WORKER']}\\n")


def _busy(name):
    _trace(name, "start")
    time.sleep(0.3)                  # the test's work (a stand-in), not a wait for a condition
    _trace(name, "end")


@pytest.mark.alone("the test of the marker")
def test_alone():
    _busy("alone")


@pytest.mark.parametrize("i", range(6))
def test_plain(i):
    _busy(f"plain{i}")
'''


def test_an_alone_test_runs_with_no_other_test_beside_it(tmp_path):
    """Two workers, one alone test and six plain ones: the alone test's [start, end] overlaps no
    other test's, and both workers ran tests."""
    (tmp_path / "test_run.py").write_text(textwrap.dedent(_RUN))
    trace = tmp_path / "trace.txt"
    run = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "_run_lock", "-n", "2", "-p", "no:cacheprovider",
                          str(tmp_path / "test_run.py")], capture_output=True, text=True, timeout=300,
                         env={**os.environ, "AMB_TEST_TRACE": str(trace),
                              "PYTHONPATH": str(HERE)}, cwd=tmp_path)
    assert run.returncode == 0, run.stdout[-2000:] + run.stderr[-2000:]
    spans: dict[str, list[float]] = {}
    workers = set()
    for line in trace.read_text().splitlines():
        name, _what, t, worker = line.split()
        spans.setdefault(name, []).append(float(t))
        workers.add(worker)
    assert workers == {"gw0", "gw1"}, workers
    assert len(spans) == 7 and all(len(s) == 2 for s in spans.values()), spans
    a0, a1 = spans.pop("alone")
    beside = [n for n, (s0, s1) in spans.items() if s0 < a1 and a0 < s1]
    assert not beside, f"ran beside the alone test: {beside} ({spans}, alone {a0}..{a1})"


# two modules (loadscope puts them on two workers), each with a test that needs the session
# fixture; every call of its work appends a line to a file outside the run
_ONCE_CONFTEST = '''
import os
import pytest
from _run_once import shared_dir


def _make(path):
    with open(os.environ["AMB_TEST_TRACE"], "a") as f:
        f.write(os.environ["PYTEST_XDIST_WORKER"] + "\\n")
    (path / "result.txt").write_text("42")


@pytest.fixture(scope="session")
def result(tmp_path_factory):
    return (shared_dir(tmp_path_factory, "result", _make) / "result.txt").read_text()
'''
_ONCE_TEST = '''
import os


def test_uses_the_result(result):
    assert result == "42"
    with open(os.environ["AMB_TEST_TRACE"] + ".users", "a") as f:
        f.write(os.environ["PYTEST_XDIST_WORKER"] + "\\n")
'''


def test_a_shared_session_result_is_made_once_for_both_workers(tmp_path):
    """Both workers' tests get the result; its work ran once."""
    (tmp_path / "conftest.py").write_text(textwrap.dedent(_ONCE_CONFTEST))
    for name in ("test_one.py", "test_two.py"):
        (tmp_path / name).write_text(textwrap.dedent(_ONCE_TEST))
    trace = tmp_path / "made.txt"
    run = subprocess.run([sys.executable, "-m", "pytest", "-q", "-n", "2", "--dist", "loadscope", "-p", "no:cacheprovider",
                          "--basetemp", str(tmp_path / "run"), str(tmp_path / "test_one.py"), str(tmp_path / "test_two.py")],
                         capture_output=True, text=True, timeout=300, cwd=tmp_path,
                         env={**os.environ, "AMB_TEST_TRACE": str(trace), "PYTHONPATH": str(HERE)})
    assert run.returncode == 0, run.stdout[-2000:] + run.stderr[-2000:]
    users = Path(f"{trace}.users").read_text().split()
    assert sorted(users) == ["gw0", "gw1"], f"one test per worker: {users}"
    assert len(trace.read_text().split()) == 1, f"made by: {trace.read_text().split()}"

"""Shared fixtures and the run's machinery. Tests run from the repo root with the packages
installed by `make setup`; `make test` runs them on two pytest-xdist workers (``-n 2 --dist
loadscope``: a module's tests stay on one worker, so a module fixture - the soak's six cycles, a
dask cluster, a bench - is built once, not once per worker).

What two workers (or two runs) must not share is kept apart here and in the suites' helpers:
ROS domains are file-locked (tests/ros/_graph.py: 215-232 for the DDS suites, 1-100 for the DAQ
tests), TCP ports are taken from the kernel (port 0), bags and files go to each test's tmp_path.
The numba cache is compiled once, by the controller, before the workers start
(:func:`pytest_configure`), so the two workers do not both compile the model cold. A test marked
``alone`` runs with nothing beside it (tests/_run_lock.py).
"""
import os
import subprocess
import sys
import time
from pathlib import Path

# One BLAS thread per process, before anything loads numpy (set here, it reaches the xdist workers,
# the warm-up and every command a test starts; a value of your own is kept). Two workers share the
# two cores, and OpenBLAS's own pool (a thread per core, spinning between calls) then fights them
# for the CPU around every small solve: the fit-statistics test (2440 bootstrap fits, each a few
# lstsq of 8 points by 3 terms and an L-BFGS-B) took 20-21 s with it and 9-10.5 s with one thread,
# alternated runs at load average 6-7 (amb-calibrate, which the calibration tests run, fits the same
# way in its driver). Numba's compiled plant does not call BLAS: the physics suite took 120 s either way.
# Dask's nanny gives its workers the same setting (distributed's pre-spawn-environ).
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import pytest  # noqa: E402

# the DDS helpers (tests/ros/_graph.py) serve the ROS and the fault suites; _run_lock is here
sys.path.insert(0, str(Path(__file__).parent / "ros"))
sys.path.insert(0, str(Path(__file__).parent))

import _run_lock  # noqa: E402
from _run_lock import pytest_runtest_protocol  # noqa: E402,F401  (the alone marker's hook, active here)

os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")

#: loads (a cold cache: compiles) every compiled function a drop uses, in a process of its own
WARM_UP = "from amb_plant.campaign.engine import warm_up; warm_up()"


def _distributed(config) -> bool:
    """True on the xdist controller of a run with workers (not on a worker, not a serial run)."""
    return (not hasattr(config, "workerinput") and getattr(config.option, "dist", "no") != "no"
            and bool(getattr(config.option, "numprocesses", 0)))


def pytest_configure(config):
    _run_lock.register(config)
    if _distributed(config):
        t0 = time.monotonic()
        done = subprocess.run([sys.executable, "-c", WARM_UP], capture_output=True, text=True)
        tail = done.stderr.strip().splitlines()[-1:] if done.returncode else []
        print(f"numba cache warmed in {time.monotonic() - t0:.0f} s before the workers start"
              + (f" (warm-up failed, exit {done.returncode}: {tail})" if tail else ""), flush=True)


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

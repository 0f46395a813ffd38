"""A DAQ test's ROS domain (1-100) is its own while it runs: the other xdist worker of `make test`
and other test runs on this machine cannot take it (tests/ros/_graph.py's file locks)."""
from __future__ import annotations

import subprocess
import sys

from _graph import DAQ_DOMAINS, LOCK_DIR


def test_a_daq_tests_domain_is_locked_while_it_runs(ros_domain):
    """Another process cannot take the domain the fixture handed out (the other xdist worker's
    tests, a second run): its lock file is held exclusively, and the id is in the DAQ range."""
    assert ros_domain in DAQ_DOMAINS
    probe = ("import fcntl, sys\n"
             f"f = open({str(LOCK_DIR / f'{ros_domain}.lock')!r}, 'a')\n"
             "try:\n    fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)\nexcept OSError:\n    sys.exit(3)\n")
    assert subprocess.run([sys.executable, "-c", probe]).returncode == 3, "the domain is free to others"

"""amb-bench demo refuses an --after-drop it cannot honour with one line and exit code 2, before any
work: no node started, no bag directory created (issue 19 item 5: 0 means "until stopped" for
daq_node.post_trigger_s, so the demo waited for a bag that never closed)."""
from __future__ import annotations

import os
import subprocess
import sys

import pytest


@pytest.mark.parametrize("value", ["0", "nan", "3601"])
def test_demo_refuses_an_after_drop_outside_its_range(tmp_path, domain, value):
    bags = tmp_path / "bags"
    env = {**os.environ, **domain.env()}
    # a demo that took the value would start the bench: the timeout turns that into a failure
    p = subprocess.run([sys.executable, "-m", "sim_node.bringup", "demo", "--after-drop", value, "--bags", str(bags)],
                       env=env, capture_output=True, text=True, timeout=60)
    assert p.returncode == 2, (p.returncode, p.stdout, p.stderr)
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1, lines
    assert lines[0].startswith(f"amb-bench demo: --after-drop {float(value)!r} is refused: accepted (0, 3600] s"), lines
    assert p.stdout == ""
    assert not bags.exists(), "nothing written"


@pytest.mark.parametrize("argv, option, accepted", [
    (["fail", "--wait", "-2"], "--wait", "(0, inf)"),
    (["fail", "--timeout", "-1"], "--timeout", "(0, inf)"),
    (["restore", "--timeout", "0"], "--timeout", "(0, inf)"),
    (["demo", "--timeout", "-5"], "--timeout", "(0, inf)"),
    (["demo", "--seed", "-1"], "--seed", "[0, 2147483647]"),
    (["qualify", "--timeout", "nan"], "--timeout", "(0, inf)"),
    (["up", "--stop-grace", "-1"], "--stop-grace", "[0, inf)"),
])
def test_amb_bench_waits_and_seed_are_refused_before_any_work(tmp_path, domain, argv, option, accepted):
    """A wait that cannot be honoured (negative, zero, nan) or a seed sim_node would refuse only after
    the benches started is refused by amb-bench itself: exit 2, the option, the value and the range
    named, nothing started (a bench or a service wait would outlast the subprocess timeout)."""
    env = {**os.environ, **domain.env()}
    p = subprocess.run([sys.executable, "-m", "sim_node.bringup", *argv], cwd=tmp_path,
                       env=env, capture_output=True, text=True, timeout=60)
    assert p.returncode == 2, (p.returncode, p.stdout, p.stderr)
    last = p.stderr.strip().splitlines()[-1]
    assert f"argument {option}: '{argv[-1]}' is refused: accepted" in last and accepted in last, last
    assert p.stdout == "" and "Traceback" not in p.stderr
    assert not (tmp_path / "bags").exists(), "nothing written"


@pytest.mark.parametrize("argv, words", [
    (["up", "--set", "kp=3"], ["--set 'kp=3'", "node.parameter=value"]),
    (["up", "--set", "nosuch_node.kp=1"], ["'nosuch_node'", "not one of the bench's nodes"]),
    (["up", "--params", "/nonexistent.yaml"], ["--params '/nonexistent.yaml'", "does not exist"]),
    (["demo", "--set", "nosuch.x=1"], ["'nosuch'", "not one of the bench's nodes"]),
    (["demo", "--params", "/nonexistent.yaml"], ["--params '/nonexistent.yaml'", "does not exist"]),
])
def test_amb_bench_refuses_a_bad_set_or_params_file_before_any_node_starts(tmp_path, domain, argv, words):
    """Outside testers: these exited 1 after 'starting sim_node, ...' (up), or inside the demo's bench
    processes with a traceback; an unknown node in --set was silently ignored. One line, exit 2,
    nothing started or written."""
    env = {**os.environ, **domain.env()}
    p = subprocess.run([sys.executable, "-m", "sim_node.bringup", *argv], cwd=tmp_path, env=env,
                       capture_output=True, text=True, timeout=60)
    lines = p.stderr.strip().splitlines()
    assert p.returncode == 2 and len(lines) == 1, (p.returncode, p.stdout, p.stderr)
    assert all(w in lines[0] for w in words), lines
    assert "starting" not in p.stdout and not (tmp_path / "bags").exists()

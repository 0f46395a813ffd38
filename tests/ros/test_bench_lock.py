"""A second `amb-bench up` on a domain is refused while the first one's nodes are still starting
(outside tester's finding: the graph check alone let a second bench in 12 s after the first on a
busy machine, before the first one's nodes were on the graph, and the two shared one loop)."""
from __future__ import annotations

import os
import signal
import subprocess
import sys

from _graph import STARTUP_S


def _stop(bench: subprocess.Popen) -> None:
    """Ctrl-C an amb-bench (it stops its nodes), SIGKILL if it outlasts the start-up allowance."""
    bench.send_signal(signal.SIGINT)
    try:
        bench.communicate(timeout=STARTUP_S)
    except subprocess.TimeoutExpired:
        bench.kill()
        bench.communicate()


def test_a_second_amb_bench_up_is_refused_while_the_first_is_still_starting(domain):
    env = {**os.environ, **domain.env()}
    cmd = [sys.executable, "-m", "sim_node.bringup", "up", "--no-daq"]
    first = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        # amb-bench prints its first line once it took the domain and before any node starts
        line = first.stdout.readline()
        assert line, "the first amb-bench ended at once"
        # held there, as a loaded machine holds it: its nodes are not on the graph yet
        os.kill(first.pid, signal.SIGSTOP)
        second = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        try:
            text, _ = second.communicate(timeout=60)
        except subprocess.TimeoutExpired:
            second.send_signal(signal.SIGINT)
            text, _ = second.communicate(timeout=STARTUP_S)
            raise AssertionError(f"a second bench came up beside the first: {text}") from None
        finally:
            os.kill(first.pid, signal.SIGCONT)
        out = [ln for ln in text.splitlines() if ln.strip()]
        assert second.returncode == 2, out
        assert len(out) == 1 and "refused" in out[0] and f"ROS_DOMAIN_ID={domain.id}" in out[0], out
    finally:
        _stop(first)
    # the lock goes with the process: a new bench on the domain is not refused by it
    again = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        line = again.stdout.readline()
        assert "refused" not in line, line
    finally:
        _stop(again)


def test_a_second_amb_bench_qualify_on_a_domain_is_refused_in_one_line(domain):
    """Outside tester: two `amb-bench qualify` at once replaced each other's excitation and one of
    them waited forever. The first holds the domain's qualification lock (here a process that takes
    it as amb-bench qualify does and waits); the second is refused at once, exit 3, one line, before
    it touches the bench (none runs on this domain)."""
    env = {**os.environ, **domain.env()}
    holder = subprocess.Popen([sys.executable, "-c", "import os, sys\nfrom sim_node.graph_client import hold_domain_lock\n"
                               "assert hold_domain_lock(os.environ['ROS_DOMAIN_ID'], 'qualify')\nprint('held', flush=True)\n"
                               "sys.stdin.read()"], env=env, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        run = subprocess.run([sys.executable, "-m", "sim_node.bringup", "qualify", "--channels", "x1", "--timeout", "5"],
                             env=env, capture_output=True, text=True, timeout=STARTUP_S)
        lines = run.stderr.strip().splitlines()
        assert run.returncode == 3, run.stderr
        assert len(lines) == 1 and lines[0].startswith(
            f"amb-bench qualify: refused: another amb-bench qualify is measuring the bench on "
            f"ROS_DOMAIN_ID={domain.id}"), lines
    finally:
        holder.communicate("")

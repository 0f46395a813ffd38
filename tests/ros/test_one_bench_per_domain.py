"""One bench per ROS domain: a second `amb-bench up` on a domain that has one is refused (one line
naming the domain, exit 2, no node started) and the first bench goes on as before; a second writer
on a loop topic (what a second bench, or a stray controller, would add) is an ERROR on
/diagnostics from sim_node and controller_node, and the ERROR clears when that writer leaves.

Before the refusal the second bench started a second plant and controller on the first one's
topics: both controllers saw both sample streams and `amb-bench fail` answered `success: false ...
no sensor samples arriving?` (issue 14, item 2).
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading

from amb_plant.truth import TRUTH_COLUMNS
from _graph import STARTUP_S, orbit_radius

SIM_STATUS = "amb/sim_node: lockstep"
CONTROLLER_STATUS = "amb/controller_node: loop"
ERROR = b"\x02"


class _Cli:
    """The amb-bench command as the user runs it, its output collected line by line."""

    def __init__(self, domain, *args):
        env = {**os.environ, **domain.env(), "PYTHONUNBUFFERED": "1"}
        self.p = subprocess.Popen([sys.executable, "-m", "sim_node.bringup", *args], env=env,
                                  stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                                  start_new_session=True)
        self.lines: list[str] = []
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self):
        for line in self.p.stdout:
            self.lines.append(line.rstrip("\n"))

    def wait(self, timeout):
        rc = self.p.wait(timeout)
        self._reader.join(5)
        return rc, self.lines

    def close(self):
        if self.p.poll() is None:
            self.p.send_signal(signal.SIGINT)
            try:
                self.p.wait(60)
            except subprocess.TimeoutExpired:
                self.p.kill()
                self.p.wait(10)


def _statuses(observer, name):
    with observer.lock:
        msgs = list(observer.diagnostics)
    return [(s.level, s.message, {kv.key: kv.value for kv in s.values}) for m in msgs for s in m.status
            if s.name == name]


def test_a_second_amb_bench_up_is_refused_naming_the_domain_and_the_first_bench_goes_on(params, domain,
                                                                                        observer):
    first = _Cli(domain, "up", "--no-daq")
    started = [first]
    try:
        ok, message = observer.trigger("restore")              # answers once levitated
        assert ok, message

        second = _Cli(domain, "up", "--no-daq")
        started.append(second)
        try:
            rc, lines = second.wait(60)
        except subprocess.TimeoutExpired:
            raise AssertionError(f"the second amb-bench up is still running: {second.lines}") from None
        out = [ln for ln in lines if ln.strip()]
        assert rc == 2, lines
        assert len(out) == 1, f"one clear line: {lines}"
        assert "refused" in out[0] and f"ROS_DOMAIN_ID={domain.id}" in out[0], out
        assert "/amb/sim_node" in out[0] or "/amb/sensor_voltage" in out[0], out
        assert not any(ln.startswith("[") for ln in lines), "no node of the second bench started"

        # the first bench is unaffected: still levitated, one plant, one controller, fail cuts
        assert first.p.poll() is None
        t0 = observer.sim_time()
        observer.wait_sim_time(t0 + 0.01)
        rows = observer.rows()
        late = rows[rows[:, 0] > observer.sim_time() - 0.01]
        for cb in ("left", "right"):
            assert orbit_radius(late, TRUTH_COLUMNS, cb).max() < 0.3 * params.radial_clearance
        assert observer.node.count_publishers("/amb/sensor_voltage") == 1
        assert observer.node.count_publishers("/amb/control_current") == 1
        fail = _Cli(domain, "fail")
        started.append(fail)
        rc, lines = fail.wait(STARTUP_S)
        assert rc == 0 and "success: true" in lines and any(ln.startswith("message: power cut at t=")
                                                             for ln in lines), lines
    finally:
        # never leave a bench behind on the domain (it outlives the domain's lock)
        for cli in reversed(started):
            cli.close()
    rc, lines = first.wait(5)
    assert rc == 0, lines


def test_a_second_writer_on_a_loop_topic_is_an_error_on_diagnostics(domain, observer, start_bench):
    from std_msgs.msg import Float64MultiArray
    from amb_ros import lockstep as LS

    start_bench()
    ok, message = observer.trigger("restore")
    assert ok, message
    for name in (SIM_STATUS, CONTROLLER_STATUS):
        observer.wait_for(lambda name=name: any(v.get("publishers_sensor_voltage") == "1"
                                                for _, _, v in _statuses(observer, name)), 20,
                          f"{name} counting one sensor_voltage writer")
    assert not any(lv == ERROR for name in (SIM_STATUS, CONTROLLER_STATUS) for lv, _, _ in _statuses(observer, name))

    for topic in ("/amb/sensor_voltage", "/amb/control_current"):
        key = "publishers_" + topic.rsplit("/", 1)[-1]
        # a tiny second writer (it never publishes: being on the graph is what a second bench is)
        pub = observer.node.create_publisher(Float64MultiArray, topic, LS.LOOP_QOS)
        try:
            for name in (SIM_STATUS, CONTROLLER_STATUS):
                observer.wait_for(lambda name=name: any(lv == ERROR and f"2 publishers on {topic}" in m
                                                        and v.get(key) == "2"
                                                        for lv, m, v in _statuses(observer, name)), 20,
                                  f"{name}: ERROR naming 2 publishers on {topic}")
        finally:
            observer.node.destroy_publisher(pub)
        # the writer gone, the ERROR goes too (not sticky)
        with observer.lock:
            seen = len(observer.diagnostics)

        def recovered(name):
            with observer.lock:
                msgs = list(observer.diagnostics[seen:])
            return any(s.name == name and s.level != ERROR and
                       {kv.key: kv.value for kv in s.values}.get(key) == "1" for m in msgs for s in m.status)
        for name in (SIM_STATUS, CONTROLLER_STATUS):
            observer.wait_for(lambda name=name: recovered(name), 20, f"{name} back to one writer on {topic}")
    assert "power_cut" not in observer.kinds(), "the extra writer never disturbed the loop"

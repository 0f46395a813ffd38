"""Process faults with the real nodes as processes: controller_node SIGKILLed while levitating (the
plant's watchdog cuts the power, daq_node records the drop, a restarted controller takes over);
sim_node SIGKILLed (the controller and the DAQ keep serving and report it, nothing hangs, a restarted
plant is a new session that levitates and drops); amb-bench names a killed node, stops the others
and comes up again; a killed amb-bench leaves no nodes behind.

(A controller that goes silent = power loss, without the DAQ, is tests/ros/test_faults.py; SIGKILL of
daq_node + amb-bag-repair is tests/daq/test_daq_node.py.)
"""
from __future__ import annotations

import json
import signal
import subprocess
import time

import numpy as np

from amb_plant.truth import TRUTH_COLUMNS
from _faults import (CONTROLLER_STATUS, STARTUP_S, RecordingWatch, amb_bench, children_named,
                     deserialize, kill9, metadata_counts, read_bag_raw, start, statuses, window_coverage)

C = {n: i for i, n in enumerate(TRUTH_COLUMNS)}
DAQ = {"daq_node.pre_trigger_s": 0.005, "daq_node.post_trigger_s": 0.02}
# For bags of cuts asked by /amb/fail in a running loop: the bag stays open arrival_slack_s past its
# window (default 0.1 s sim, ~5 s wall here, for a power_cut that comes ~45 ms late after a
# controller timeout: the first test keeps it). A fail-triggered cut's event reaches a subscriber
# with the truth batch of its sample (0.3-1.2 ms ahead of it, measured over the soak's 10 cycles),
# so 20 ms (20 truth batches) keeps ample room; these tests only ask for the bag and its events.
FAIL_DAQ = {**DAQ, "daq_node.arrival_slack_s": 0.02}
RATE = 1e5                          # Hz, the bench's control sample rate (config/bench.yaml via paper.yaml)


def _events(observer, since=0):
    with observer.lock:
        return list(observer.events[since:])


def _check_bag(bag, want_events=("power_cut",)):
    """Every message read back, counts equal to metadata.yaml; returns (messages, metadata)."""
    msgs, meta = read_bag_raw(bag)
    counts = metadata_counts(meta)
    assert {t: len(v) for t, v in msgs.items()} == {t: n for t, n in counts.items() if n}, "metadata counts"
    assert meta["message_count"] == sum(len(v) for v in msgs.values())
    kinds = [json.loads(deserialize(raw, "std_msgs/msg/String").data)["kind"]
             for _, raw in msgs.get("/amb/events", [])]
    for k in want_events:
        assert k in kinds, (bag, kinds)
    return msgs, meta


def _peak_normal_force(msgs):
    peak = 0.0
    for _, raw in msgs["/amb/truth/signals"]:
        m = deserialize(raw, "std_msgs/msg/Float64MultiArray")
        rows = np.asarray(m.data).reshape(m.layout.dim[0].size, m.layout.dim[1].size)
        peak = max(peak, rows[:, [C["left_normal_force"], C["right_normal_force"]]].max())
    return peak


def _first_daq_frame(observer) -> list:
    """[t of daq_node's first /daq/displacement frame (s, sim)] once it arrives (rows t,x1,y1,x2,y2)."""
    from std_msgs.msg import Float64MultiArray
    first: list = []
    observer.node.create_subscription(Float64MultiArray, "/daq/displacement", lambda m: first or first.append(
        float(m.data[0])), 100)
    return first


def test_killed_controller_is_power_loss_the_drop_is_recorded_and_a_new_controller_takes_over(
        tmp_path, domain, observer, benches):
    rec = RecordingWatch(observer)
    b = start(domain, {"sim_node.controller_timeout_s": 1.0, "daq_node.bag_dir": str(tmp_path), **DAQ},
              nodes=("sim_node", "controller_node", "daq_node"))
    benches.append(b)
    daq_t = _first_daq_frame(observer)
    ok, message = observer.trigger("restore")
    assert ok, message
    # the DAQ's pre-trigger ring spans the window before the cut: its first frame is older than
    # pre_trigger_s (a DAQ that only joins at the cut has no window to record - the case here is
    # the late *event*, not a late recorder; on this 2-core machine daq_node's first data came
    # ~30 ms of sim time after the loop started)
    pre = DAQ["daq_node.pre_trigger_s"]
    observer.wait_for(lambda: daq_t and observer.sim_time() >= daq_t[0] + pre + 0.002, STARTUP_S,
                      "daq_node's data to span the pre-trigger window")
    assert kill9(b, "controller_node") == -signal.SIGKILL
    observer.wait_for(lambda: "contact" in observer.kinds(), STARTUP_S, "the rotor to drop after the kill")
    kinds = observer.kinds()
    assert kinds.index("controller_timeout") < kinds.index("power_cut") < kinds.index("contact"), kinds
    timeout = [e for e in _events(observer) if e["kind"] == "controller_timeout"][0]
    assert "amplifier power lost" in timeout["detail"]

    bag = rec.wait_closed(1)
    msgs, meta = _check_bag(bag, ("controller_timeout", "power_cut", "contact"))
    assert meta["custom_data"]["trigger"] == "power_cut"
    assert _peak_normal_force(msgs) > 10.0, "the recorded drop has real impacts (N)"
    # the late trigger still gets its full window (docs/FAULTS.md): every sample of
    # [t_cut - pre, t_cut + post] in the truth and loop rows, as the soak checks for fail-triggered bags
    t_cut = [e for e in _events(observer) if e["kind"] == "power_cut"][0]["t"]
    problems = window_coverage(msgs, t_cut, DAQ["daq_node.pre_trigger_s"], DAQ["daq_node.post_trigger_s"], RATE)
    assert not problems, "\n".join(problems)
    assert b.procs["sim_node"].poll() is None and b.procs["daq_node"].poll() is None

    # a controller started again by hand takes the loop back: power on, levitated
    n = len(_events(observer))
    ctrl = start(domain, nodes=("controller_node",))
    benches.append(ctrl)
    observer.wait_for(lambda: "controller_recovered" in [e["kind"] for e in _events(observer, n)], STARTUP_S,
                      "sim_node to take the new controller's commands")
    # the killed controller's restore server stays in the graph until its DDS lease expires: a
    # request sent while the client is matched with that one may never be answered, so ask once
    # the graph holds the new server only (a wait on the graph, not a retry on a wall-clock
    # timeout that a loaded machine's levitation could outlast)
    observer.wait_for(lambda: observer.node.count_services("/amb/restore") == 1, STARTUP_S,
                      "the killed controller's restore server to leave the graph")
    ok, message = observer.trigger("restore")
    assert ok and "levitated" in message, message
    assert "restore" in [e["kind"] for e in _events(observer, n)], "power back on with the new controller"


def test_killed_plant_the_others_wait_and_report_and_a_new_plant_session_works(tmp_path, domain, observer,
                                                                              benches):
    rec = RecordingWatch(observer)
    b = start(domain, {"controller_node.fail_timeout_s": 3.0, "daq_node.bag_dir": str(tmp_path), **FAIL_DAQ},
              nodes=("sim_node", "controller_node", "daq_node"))
    benches.append(b)
    ok, message = observer.trigger("restore")
    assert ok, message
    ok, message = observer.trigger("/daq/start_recording")
    assert ok, message
    t_kill = time.monotonic()
    assert kill9(b, "sim_node") == -signal.SIGKILL

    # the controller notices: /diagnostics WARN 'no sensor samples for ...'
    observer.wait_for(lambda: any("no sensor samples for" in m for lv, m, _v in statuses(observer, CONTROLLER_STATUS)
                                  if lv == b"\x01"), 15, "controller_node to report the silent plant")
    # nothing hangs: fail answers within fail_timeout_s, the DAQ's stop service finishes the bag
    t0 = time.monotonic()
    ok, message = observer.trigger("fail")
    assert time.monotonic() - t0 < 8.0
    assert ok is False and "no sensor samples arriving?" in message, message
    ok, message = observer.trigger("/daq/stop_recording")
    assert ok and "stopped (service)" in message, message
    first = rec.wait_closed(1, timeout=30)
    _check_bag(first, want_events=())
    assert b.procs["controller_node"].poll() is None and b.procs["daq_node"].poll() is None, \
        "controller_node and daq_node wait for a plant"
    assert time.monotonic() - t_kill < 60

    # sim_node started again: a new session (sample index back to 0), levitates, drops, is recorded
    n = len(_events(observer))
    sim = start(domain, nodes=("sim_node",))
    benches.append(sim)
    ok, message = observer.trigger("restore")
    assert ok and "levitated" in message, message
    # the new plant's events come from a new publisher: allow DDS to deliver them before reading
    observer.wait_for(lambda: len(_events(observer, n)) > 0, 10, "the new plant session's first event")
    new = _events(observer, n)
    assert [e["kind"] for e in new][:1] == ["start"], new
    assert "power_cut" not in [e["kind"] for e in new], \
        "the cut armed while the plant was dead is dropped by the new session (controller reset)"
    ok, message = observer.trigger("fail")
    assert ok and message.startswith("power cut at t="), message
    second = rec.wait_closed(2)
    _check_bag(second, ("power_cut",))
    assert [e["kind"] for e in _events(observer, n)].count("power_cut") == 1
    observer.wait_for(lambda: any(v.get("sessions") == "1" for _, _, v in statuses(observer, CONTROLLER_STATUS)),
                      10, "controller_node to count the new plant session")


def test_amb_bench_names_a_killed_plant_stops_the_others_and_comes_up_again(tmp_path, domain, observer):
    sets = ["--set", f"daq_node.bag_dir={tmp_path}"] + [a for k, v in FAIL_DAQ.items() for a in ("--set", f"{k}={v}")]
    up = amb_bench(domain, "up", *sets, start_new_session=True)
    again = None
    try:
        ok, message = observer.trigger("restore")
        assert ok, message
        (sim,) = children_named(up.pid, "sim_node.sim")
        sim.kill()
        out, _ = up.communicate(timeout=60)
        assert up.returncode == 1, out
        assert "sim_node FAILED with exit code -9" in out, out
        assert "stopped: sim_node exit -9, controller_node exit 0, daq_node exit 0" in out, out

        # up again at once, same domain, same bag directory: no clean-up needed
        rec = RecordingWatch(observer)
        n = len(observer.events)
        again = amb_bench(domain, "up", *sets, start_new_session=True)
        ok, message = observer.trigger("restore")
        assert ok and "levitated" in message, message
        ok, message = observer.trigger("fail")
        assert ok, message
        rec.wait_closed(1)
        assert [e["kind"] for e in _events(observer, n)].count("power_cut") == 1
        again.send_signal(signal.SIGINT)
        out, _ = again.communicate(timeout=60)
        assert again.returncode == 0, out
        assert "stopped: sim_node exit 0, controller_node exit 0, daq_node exit 0" in out, out
    finally:
        for p in (up, again):
            if p is not None and p.poll() is None:
                p.kill()
                p.wait(10)


def test_killed_bring_up_leaves_no_nodes_behind_and_restarts_cleanly(domain, observer):
    up = amb_bench(domain, "up", "--no-daq", start_new_session=True)
    old = []
    again = None
    try:
        ok, message = observer.trigger("restore")
        assert ok, message
        old = children_named(up.pid, "_node")
        assert len(old) == 2, old
        up.kill()                       # amb-bench itself crashes (OOM killer, kill -9, a closed terminal)
        up.wait(10)
        deadline = time.monotonic() + 10.0
        while time.monotonic() < deadline and any(p.is_running() and p.status() != "zombie" for p in old):
            time.sleep(0.2)
        left = [(p.pid, " ".join(p.cmdline()[1:3])) for p in old if p.is_running() and p.status() != "zombie"]
        assert not left, (f"10 s after amb-bench was killed its nodes still run on ROS_DOMAIN_ID={domain.id}: "
                          f"{left}; a new bring-up would share /amb with them")
        again = amb_bench(domain, "up", "--no-daq", start_new_session=True)
        n = len(observer.events)
        ok, message = observer.trigger("restore")
        assert ok, message
        ok, message = observer.trigger("fail")
        assert ok, message
        observer.wait_for(lambda: "contact" in [e["kind"] for e in _events(observer, n)], 60, "the drop")
        assert [e["kind"] for e in _events(observer, n)].count("power_cut") == 1
    finally:
        for p in old:
            try:
                p.kill()
            except Exception:
                pass
        for p in (up, again):
            if p is not None and p.poll() is None:
                p.send_signal(signal.SIGINT)
                try:
                    p.wait(30)
                except Exception:
                    p.kill()


def _controller_saw_silence(observer, since, seconds):
    """controller_node's /diagnostics (1 Hz wall) after index ``since`` report no sensor sample for
    at least ``seconds`` (wall): the plant has not run for that long."""
    with observer.lock:
        msgs = list(observer.diagnostics[since:])
    for m in msgs:
        for s in m.status:
            if s.name == CONTROLLER_STATUS:
                v = {kv.key: kv.value for kv in s.values}
                try:
                    if float(v.get("seconds_since_last_sample", "nan")) >= seconds:
                        return True
                except ValueError:
                    pass
    return False


def test_a_busy_machine_or_a_stalled_plant_is_not_a_silent_controller(domain, observer, benches):
    """The bench started while two CPU hogs (one per core, killed at the end) load the machine, then
    its plant stopped six times for longer than controller_timeout_s (SIGSTOP, at random points of its
    loop: the extreme of a busy machine): the plant does not count its own stalls as the controller's
    silence (issue 19 item 1). No controller_timeout, no power_cut, at start-up or after a SIGCONT
    (before the fix a stop that caught the plant waiting for a reply cut the power)."""
    timeout_s = 1.0
    hogs = [subprocess.Popen(["yes"], stdout=subprocess.DEVNULL) for _ in range(2)]
    try:
        b = start(domain, {"sim_node.controller_timeout_s": timeout_s})
        benches.append(b)
        ok, message = observer.trigger("restore")
        assert ok and "levitated" in message, message
        sim = b.procs["sim_node"].proc
        for _ in range(6):
            n = len(observer.diagnostics)
            t_before = observer.sim_time()
            sim.send_signal(signal.SIGSTOP)
            try:
                observer.wait_for(lambda: _controller_saw_silence(observer, n, 1.5 * timeout_s), 60,
                                  "controller_node to report the stopped plant's silence")
            finally:
                sim.send_signal(signal.SIGCONT)
            observer.wait_for(lambda: observer.sim_time() > t_before + 0.01, 60, "the loop to go on after SIGCONT")
    finally:
        for h in hogs:
            h.kill()
            h.wait(10)
    kinds = observer.kinds()
    logs = "\n".join(f"[{name}] {line}" for name in ("sim_node", "controller_node") for line in b.procs[name].tail)
    assert "controller_timeout" not in kinds and "power_cut" not in kinds, f"{kinds}\n{logs}"
    assert b.check() is None

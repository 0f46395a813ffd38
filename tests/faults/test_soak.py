"""Soak: six drop-restore cycles in one bring-up (sim_node + controller_node + daq_node).

One module-scoped run, judged by several tests: one cut and one bag per cycle; the resident memory
of each node does not grow from cycle to cycle beyond noise; every bag reads back with the counts of
its metadata and holds every message the plant published in its window (checked against an
independent subscriber); the lockstep sequence has no missing sample at the plant; every bag holds
every lockstep sample of its window (/amb/truth/loop, equal to what the plant published) and every
event.

Six cycles, not ten (the module ran 136 s alone on CI, the other worker idle): every per-cycle
check (one cut, one restore, one bag, every sample and event of its window) is made on each
cycle as before, and the bag's window (PRE, POST) is unchanged, so a leak of one bag's messages per
cycle is as large as it was. What six cycles cost is the memory trend's margin, see
SLOPE_MIB_PER_CYCLE.
"""
from __future__ import annotations

import json
import math
import re
import time

import numpy as np
import pytest

from amb_plant.truth import TRUTH_COLUMNS
from _faults import (Domain, Observer, RecordingWatch, deserialize, metadata_counts, read_bag_raw, rss_mib,
                     start)

CYCLES = 6
PRE, POST = 0.005, 0.03             # s of sim time around each cut in each bag
# s of sim time a bag stays open past its window (and the ring keeps beyond PRE) for late topics.
# daq_node's default, 0.1 s, covers a power_cut that reaches it ~45 ms late after a controller
# timeout (docs/FAULTS.md); here every cut comes from /amb/fail in the running loop, and its event
# reached an rclpy subscriber 0.3-1.2 ms *before* the truth batch holding the cut sample (10 cycles,
# load average 3-4 on 2 cores). 20 ms is 20 truth batches (~1 s wall at ~2000 lockstep samples/s);
# it shortens each cycle from ~0.18 to ~0.10 s of sim time. A straggler later than that would
# show as a missing sample or event in the window checks below: the checks get stricter, not looser.
SLACK = 0.02
NODES = ("sim_node", "controller_node", "daq_node")
C = {n: i for i, n in enumerate(TRUTH_COLUMNS)}
# memory, judged on the 5 RSS samples from cycle 2 on (before the cuts of cycles 2-5 and after the
# last): a leak of the order of one bag's messages (~1-2 MiB per cycle; a bag is 1.1-1.2 MiB on
# disk, compressed) must show. Observed over 10 cycles: sim_node +0.1, controller_node +0.2,
# daq_node +0.24 MiB/cycle; the daq_node's is glibc heap retention in steps (its live Python and
# malloc bytes grow ~5 KiB/cycle over 20 cycles; docs/FAULTS.md, soak). Over 5 samples one step of
# S weighs at most 0.3 S in the least-squares slope (0.17 S over 9): a 6-cycle run (load average
# 8.5 on 2 cores) gave daq_node 0.38 MiB/cycle with a 1.4 MiB step between its 1st and 2nd sample
# (sim_node 0.03, controller_node 0.03); two such steps in four cycles would give 0.7. A leak of
# 1 MiB/cycle or more fails at the same bound as before; the margin left for the allocator's steps
# is smaller than over ten cycles.
SLOPE_MIB_PER_CYCLE = 1.0
RATE = 1e5                          # Hz, the bench's control sample rate (config/bench.yaml via paper.yaml)
SPREAD_MIB = 8.0

# the memory figures and the recorder's windows are judged on a machine the other xdist worker
# does not load at the same time (tests/_run_lock.py)
pytestmark = pytest.mark.alone("resident memory per cycle and every sample in each bag's window")


@pytest.fixture(scope="module")
def soak(tmp_path_factory):
    bags = tmp_path_factory.mktemp("soak_bags")
    domain = Domain()
    obs = Observer(domain)
    rec = RecordingWatch(obs)
    loop = _LoopBatches(obs)
    # the plant and the DAQ first: the loop starts when the controller answers, so starting it
    # once every subscriber has matched the truth topic means nobody misses the first samples
    b = start(domain, {"daq_node.bag_dir": str(bags), "daq_node.pre_trigger_s": PRE,
                       "daq_node.post_trigger_s": POST, "daq_node.arrival_slack_s": SLACK},
              nodes=("sim_node", "daq_node"))
    ctrl = None
    cycles, rss = [], []
    codes = {}
    try:
        obs.wait_for(lambda: obs.node.count_subscribers("/amb/truth/signals") >= 2
                     and obs.node.count_publishers("/amb/truth/signals") >= 1
                     and obs.node.count_subscribers("/amb/truth/loop") >= 2, 120, "truth topics matched")
        time.sleep(1.0)
        ctrl = start(domain, nodes=("controller_node",))
        procs = {**b.procs, **ctrl.procs}
        ok, message = obs.trigger("restore")
        assert ok, message
        for i in range(CYCLES):
            rss.append({n: rss_mib(procs[n].proc.pid) for n in NODES})
            ok, message = obs.trigger("fail")
            assert ok, f"cycle {i}: {message}"
            t_cut = float(re.search(r"power cut at t=([0-9.]+)", message).group(1))
            bag = rec.wait_closed(i + 1)
            ok, message = obs.trigger("restore")
            assert ok, f"cycle {i}: {message}"
            cycles.append(dict(t_cut=t_cut, bag=bag, restore=message))
        rss.append({n: rss_mib(procs[n].proc.pid) for n in NODES})
        obs.wait_sim_time(obs.sim_time() + 0.002)
        with obs.lock:
            batches = list(obs.batches)
            loop_batches = list(loop.batches)
            events = list(obs.events)
            joints = list(obs.joints)
            states = list(rec.states)
    finally:
        for x in (b, ctrl):
            if x is not None:
                codes.update(x.stop())
        obs.close()
        domain.release()
    return dict(cycles=cycles, rss=rss, batches=batches, loop=loop_batches, events=events, joints=joints,
                states=states, codes=codes)


class _LoopBatches:
    """/amb/truth/loop batches as rows, on the observer's node (one message per 100 samples)."""

    def __init__(self, obs):
        from std_msgs.msg import Float64MultiArray
        from amb_ros import lockstep as LS
        self.obs = obs
        self.batches: list[np.ndarray] = []
        obs.node.create_subscription(Float64MultiArray, "/amb/truth/loop", self._on, LS.TRUTH_QOS)

    def _on(self, msg):
        d = msg.layout.dim
        rows = np.array(msg.data).reshape(int(d[0].size), int(d[1].size))
        with self.obs.lock:
            self.batches.append(rows)


def _rows(raw) -> np.ndarray:
    m = deserialize(raw, "std_msgs/msg/Float64MultiArray")
    return np.asarray(m.data).reshape(int(m.layout.dim[0].size), int(m.layout.dim[1].size))


def test_one_cut_one_restore_one_bag_per_cycle_and_a_clean_stop(soak):
    kinds = [e["kind"] for e in soak["events"]]
    assert kinds.count("power_cut") == CYCLES and kinds.count("restore") == CYCLES
    assert len({c["bag"] for c in soak["cycles"]}) == CYCLES
    assert "controller_timeout" not in kinds and "integrator_failure" not in kinds
    assert soak["codes"] == {n: 0 for n in NODES}, f"every node stops on SIGINT with 0: {soak['codes']}"


def test_memory_of_each_node_does_not_grow_from_cycle_to_cycle(soak):
    rss = soak["rss"]                # before each cut (levitated, same phase), and after the last cycle
    report = {n: [round(r[n], 1) for r in rss] for n in NODES}
    print(f"RSS MiB per cycle: {report}")
    for n in NODES:
        series = np.array([r[n] for r in rss[2:]])      # cycles 0-1: caches, first bag, first numba paths
        slope = np.polyfit(np.arange(series.size), series, 1)[0]
        assert slope < SLOPE_MIB_PER_CYCLE, f"{n} grows {slope:.2f} MiB/cycle: {report}"
        assert series.max() - series.min() < SPREAD_MIB, f"{n} RSS spread over the cycles: {report}"


def _batch_stamp(rows):
    return int(round(rows[-1, 0] * 1e9))


def test_every_bag_reads_back_and_holds_what_was_published_in_its_window(soak):
    by_stamp = {_batch_stamp(rows): rows for rows in soak["batches"]}
    for i, cyc in enumerate(soak["cycles"]):
        msgs, meta = read_bag_raw(cyc["bag"])
        counts = metadata_counts(meta)
        got = {t: len(v) for t, v in msgs.items()}
        assert got == {t: n for t, n in counts.items() if n}, f"cycle {i}: metadata counts vs messages"
        assert meta["message_count"] == sum(got.values())
        assert meta["custom_data"]["trigger"] == "power_cut"
        assert abs(float(meta["custom_data"]["trigger_time"]) - cyc["t_cut"]) < 2e-5

        # truth batches: exactly the ones the plant published between the first and last in the bag
        stamps = [t for t, _ in msgs["/amb/truth/signals"]]
        published = sorted(s for s in by_stamp if stamps[0] <= s <= stamps[-1])
        assert stamps == published, f"cycle {i}: truth batches missing from the bag"
        for t, raw in msgs["/amb/truth/signals"][:: max(1, len(stamps) // 5)]:
            m = deserialize(raw, "std_msgs/msg/Float64MultiArray")
            np.testing.assert_array_equal(np.asarray(m.data).reshape(m.layout.dim[0].size, -1), by_stamp[t])


def test_the_lockstep_sequence_has_no_missing_sample(soak):
    rows = np.concatenate(soak["batches"])
    t = rows[:, C["t"]]
    ts = t[1] - t[0]
    k = np.rint(t / ts).astype(np.int64)
    assert k[0] == 0 and np.array_equal(k, np.arange(k.size)), "every sample from 0 on, once, in order"
    assert np.allclose(t, k * ts, rtol=0, atol=1e-12)
    loop = np.concatenate(soak["loop"])
    assert np.array_equal(loop[:, 1], np.arange(loop.shape[0])), "the loop batches: every sample, once, in order"
    n = min(loop.shape[0], k.size)
    np.testing.assert_allclose(loop[:n, 0], t[:n], rtol=0, atol=1e-12)


def test_every_bag_holds_every_lockstep_sample_and_event_of_its_window(soak):
    problems = []
    events = soak["events"]
    published = {int(rows[0, 1]): rows for rows in soak["loop"]}
    sent = np.concatenate(soak["loop"])
    for i, cyc in enumerate(soak["cycles"]):
        msgs, _meta = read_bag_raw(cyc["bag"])
        # the bag's window; batches that reach into it are kept whole (their rows may overhang it)
        lo, hi = (cyc["t_cut"] - PRE) * 1e9, (cyc["t_cut"] + POST) * 1e9
        want = [e["kind"] for e in events if lo <= round(e["t"] * 1e9) <= hi]
        have = [json.loads(deserialize(r, "std_msgs/msg/String").data)["kind"] for _, r in msgs["/amb/events"]]
        if have != want:
            problems.append(f"cycle {i} /amb/events: {len(have)} in the bag, {len(want)} published in its window")
        stamps = [t for t, _ in msgs["/amb/truth/signals"]]
        if stamps[0] > (cyc["t_cut"] - PRE) * 1e9 + 1.0e6 or stamps[-1] < (cyc["t_cut"] + POST) * 1e9 - 1.0e6:
            problems.append(f"cycle {i} /amb/truth/signals: {stamps[0] * 1e-9:.5f}..{stamps[-1] * 1e-9:.5f} s does "
                            f"not cover the window {cyc['t_cut'] - PRE:.5f}..{cyc['t_cut'] + POST:.5f} s")
        # the loop: every sample of [t_cut - PRE, t_cut + POST], once, as the plant published it
        first = math.ceil(round((cyc["t_cut"] - PRE) * RATE, 6))
        last = math.floor(round((cyc["t_cut"] + POST) * RATE, 6))
        parts = [_rows(raw) for _, raw in msgs.get("/amb/truth/loop", [])]
        if not parts:
            problems.append(f"cycle {i} /amb/truth/loop: no samples")
            continue
        for rows in parts:
            if not np.array_equal(rows, published.get(int(rows[0, 1]))):
                problems.append(f"cycle {i} /amb/truth/loop: batch from k={int(rows[0, 1])} differs from the "
                                f"published one")
        rows = np.concatenate(parts)
        k = rows[:, 1].astype(np.int64)
        inside = k[(k >= first) & (k <= last)]
        sent_inside = sent[(sent[:, 1] >= first) & (sent[:, 1] <= last), 1].astype(np.int64)
        if not np.array_equal(k, np.arange(k[0], k[0] + k.size)):
            problems.append(f"cycle {i} /amb/truth/loop: k not contiguous ({k.size} rows, k {k[0]}..{k[-1]})")
        if not np.array_equal(inside, np.arange(first, last + 1)) or inside.size != sent_inside.size:
            problems.append(f"cycle {i} /amb/truth/loop: {inside.size} of the window's {last - first + 1} samples "
                            f"(published {sent_inside.size}; k {k[0]}..{k[-1]}, window {first}..{last})")
        closed = [st for st in soak["states"] if st.get("bag") == cyc["bag"] and st.get("state") == "closed"]
        if not closed or closed[-1].get("missing_samples") or closed[-1].get("lost"):
            problems.append(f"cycle {i}: recorder status {closed[-1] if closed else None}")
    assert not problems, "\n".join(problems)

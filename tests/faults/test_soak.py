"""Soak: ten drop-restore cycles in one bring-up (sim_node + controller_node + daq_node).

One module-scoped run, judged by several tests: one cut and one bag per cycle; the resident memory
of each node does not grow from cycle to cycle beyond noise; every bag reads back with the counts of
its metadata and holds every message the plant published in its window (checked against an
independent subscriber); the lockstep sequence has no missing sample, at the plant and in the bags.
"""
from __future__ import annotations

import json
import math
import re

import numpy as np
import pytest

from amb_plant.truth import TRUTH_COLUMNS
from _faults import (Domain, Observer, RecordingWatch, deserialize, loop_index, metadata_counts,
                     read_bag_raw, rss_mib, start)

CYCLES = 10
PRE, POST = 0.005, 0.03             # s of sim time around each cut in each bag
NODES = ("sim_node", "controller_node", "daq_node")
C = {n: i for i, n in enumerate(TRUTH_COLUMNS)}
# memory: a leak of a whole bag's messages (~1-2 MiB per cycle) or of one cycle's truth must show;
# allocator noise on this 2-core machine is ~1 MiB between cycles
SLOPE_MIB_PER_CYCLE = 0.5
SPREAD_MIB = 8.0


@pytest.fixture(scope="module")
def soak(tmp_path_factory):
    bags = tmp_path_factory.mktemp("soak_bags")
    domain = Domain()
    obs = Observer(domain)
    rec = RecordingWatch(obs)
    b = start(domain, {"daq_node.bag_dir": str(bags), "daq_node.pre_trigger_s": PRE,
                       "daq_node.post_trigger_s": POST}, nodes=NODES)
    cycles, rss = [], []
    codes = None
    try:
        ok, message = obs.trigger("restore")
        assert ok, message
        for i in range(CYCLES):
            rss.append({n: rss_mib(b.procs[n].proc.pid) for n in NODES})
            ok, message = obs.trigger("fail")
            assert ok, f"cycle {i}: {message}"
            t_cut = float(re.search(r"power cut at t=([0-9.]+)", message).group(1))
            bag = rec.wait_closed(i + 1)
            ok, message = obs.trigger("restore")
            assert ok, f"cycle {i}: {message}"
            cycles.append(dict(t_cut=t_cut, bag=bag, restore=message))
        rss.append({n: rss_mib(b.procs[n].proc.pid) for n in NODES})
        obs.wait_sim_time(obs.sim_time() + 0.002)
        with obs.lock:
            batches = list(obs.batches)
            events = list(obs.events)
            joints = list(obs.joints)
            states = list(rec.states)
    finally:
        codes = b.stop()
        obs.close()
        domain.release()
    return dict(cycles=cycles, rss=rss, batches=batches, events=events, joints=joints, states=states,
                codes=codes)


def test_one_cut_one_restore_one_bag_per_cycle_and_a_clean_stop(soak):
    kinds = [e["kind"] for e in soak["events"]]
    assert kinds.count("power_cut") == CYCLES and kinds.count("restore") == CYCLES
    assert len({c["bag"] for c in soak["cycles"]}) == CYCLES
    assert "controller_timeout" not in kinds and "integrator_failure" not in kinds
    assert soak["codes"] == {n: 0 for n in NODES}, f"every node stops on SIGINT with 0: {soak['codes']}"


def test_memory_of_each_node_does_not_grow_from_cycle_to_cycle(soak):
    rss = soak["rss"]                # before each cut (levitated, same phase), and after the last cycle
    report = {n: [round(r[n], 1) for r in rss] for n in NODES}
    for n in NODES:
        series = np.array([r[n] for r in rss[2:]])      # cycles 0-1: caches, first bag, first numba paths
        slope = np.polyfit(np.arange(series.size), series, 1)[0]
        assert slope < SLOPE_MIB_PER_CYCLE, f"{n} grows {slope:.2f} MiB/cycle: {report}"
        assert series.max() - series.min() < SPREAD_MIB, f"{n} RSS spread over the cycles: {report}"


def _batch_stamp(rows):
    return int(round(rows[-1, 0] * 1e9))


def test_every_bag_reads_back_and_holds_what_was_published_in_its_window(soak):
    by_stamp = {_batch_stamp(rows): rows for rows in soak["batches"]}
    events = soak["events"]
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
        # the window is covered: from the pre-trigger to the post-trigger end
        assert stamps[0] <= (cyc["t_cut"] - PRE) * 1e9 + 1.0e6 and stamps[-1] >= (cyc["t_cut"] + POST) * 1e9 - 1.0e6
        # events: every one published in the window
        lo, hi = (cyc["t_cut"] - PRE) * 1e9, max(t for t, _ in msgs["/amb/truth/signals"])
        want = [e["kind"] for e in events if lo <= e["t"] * 1e9 <= hi]
        have = [json.loads(deserialize(r, "std_msgs/msg/String").data)["kind"] for _, r in msgs["/amb/events"]]
        assert have == want, f"cycle {i}: events in the bag {have} != published {want}"


def test_the_lockstep_sequence_has_no_missing_sample(soak):
    rows = np.concatenate(soak["batches"])
    t = rows[:, C["t"]]
    ts = t[1] - t[0]
    k = np.rint(t / ts).astype(np.int64)
    assert k[0] == 0 and np.array_equal(k, np.arange(k.size)), "every sample from 0 on, once, in order"
    assert np.allclose(t, k * ts, rtol=0, atol=1e-12)


@pytest.mark.xfail(strict=True, reason="daq_node drops /amb/sensor_voltage and /amb/control_current "
                   "samples (100 kHz sim, ~3 kHz wall, one Python executor callback each) without counting "
                   "them: bags report 0 lost but miss 5-15 % of the lockstep samples")
def test_every_bag_holds_every_lockstep_sample_of_its_window(soak):
    problems = []
    for i, cyc in enumerate(soak["cycles"]):
        msgs, _meta = read_bag_raw(cyc["bag"])
        first = math.ceil(round((cyc["t_cut"] - PRE) * 1e5, 6))
        for topic in ("/amb/sensor_voltage", "/amb/control_current"):
            k = np.array([loop_index(raw) for _, raw in msgs.get(topic, [])])
            if k.size == 0:
                problems.append(f"cycle {i} {topic}: no samples")
                continue
            want = np.arange(first, k[-1] + 1)
            missing = np.setdiff1d(want, k)
            if missing.size or k[0] != first:
                problems.append(f"cycle {i} {topic}: {missing.size} of {want.size} samples missing "
                                f"(k {k[0]}..{k[-1]}, window from {first})")
    assert not problems, "\n".join(problems)

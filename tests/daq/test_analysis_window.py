"""amb-analyze analyses one drop: from its cut to the first restore or next cut, with the heat
made since THIS cut, and says n/a (with the reason) for every window the record does not cover.

The record is real: a DDCB rotor levitated by the embedded PID, cut, dropped for 30 ms, restored
(PID pre-loaded, power on), levitated again for 80 ms and cut a second time, as `amb-bench fail`,
`restore`, `fail` do on the bench. The heat states E_r, E_b of eq. 23 run on through all of it,
so at the second cut they already hold the first drop's heat and the races' drag heat while
levitated. Bags are written by the DAQ session and read back with rosbags; the report is made by
the user's command (`amb-analyze`), and the expected values come from the bag's truth rows by
another route: the heat as the integral of the rub and bearing power over the window, the peak
radius and temperature rise as plain maxima over the rows up to the restore.
"""
from __future__ import annotations

import json
import subprocess
import sys
from dataclasses import replace
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from amb_daq.offline import record_drop

FIRST_DROP_S, LEVITATED_S, SECOND_DROP_S = 0.03, 0.08, 0.21


@pytest.fixture(scope="module")
def two_drops(params):
    """DropResult-like records: the whole drop -> restore -> drop, and the second drop alone."""
    from amb_control import static_control_current
    from amb_plant.model.plant import Recorder
    from amb_plant.scenario import DropResult, levitate, prepare_levitated
    from amb_plant.truth import truth_rows
    plant, ctrl = prepare_levitated(params, "ddcb", seed=2, immediate_cut=True)
    levitate(plant, ctrl, 0.05)
    rec = Recorder(1e-5, plant.t)
    levitate(plant, ctrl, 0.005, rec)

    def cut():
        ctrl.relay.request_cut(immediate=True)
        ctrl.step(plant)                 # the relay opens at this sample
        assert ctrl.relay.state == "cut"
        return plant.t
    t_cut1 = cut()
    plant.advance(t_cut1 + FIRST_DROP_S, rec)
    t_restore = plant.t
    ctrl.pid.reset(static_control_current(params))
    ctrl.relay.restore()
    levitate(plant, ctrl, LEVITATED_S, rec)
    t_cut2 = cut()
    plant.advance(t_cut2 + SECOND_DROP_S, rec)
    t, y, aux = rec.arrays()
    truth = truth_rows(params, t, y, aux, np.concatenate(rec.mode_chunks))
    ev = [SimpleNamespace(t=e.t, kind=e.kind, cb=e.cb, detail=e.detail) for e in plant.events]
    ev += [SimpleNamespace(t=t_cut1, kind="power_cut", cb=None, detail="fail"),
           SimpleNamespace(t=t_restore, kind="restore", cb=None, detail="restore"),
           SimpleNamespace(t=t_cut2, kind="power_cut", cb=None, detail="fail")]
    whole = DropResult("ddcb", 2, t_cut1, t, truth, ev, 0.0, 0, 0, 0, 0.0, plant.t, params)
    keep = t >= t_cut2 - 0.005
    second = replace(whole, t_cut=t_cut2, t=t[keep], truth=truth[keep], events=[e for e in ev if e.t >= t_cut2])
    return SimpleNamespace(whole=whole, second=second, t_cut1=t_cut1, t_restore=t_restore, t_cut2=t_cut2)


def _analyze(tmp_path, bag):
    out = tmp_path / "report"
    res = subprocess.run([str(Path(sys.executable).with_name("amb-analyze")), bag, "--out", str(out)],
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    (run,) = json.loads((out / "summary.json").read_text())["runs"]
    return run, (out / "summary.md").read_text()


def _truth(bag):
    rows, cols = [], None
    with AnyReader([Path(bag)], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as r:
        conns = [c for c in r.connections if c.topic == "/amb/truth/signals"]
        for conn, _, raw in r.messages(connections=conns):
            m = r.deserialize(raw, conn.msgtype)
            cols = m.layout.dim[1].label.split(",")
            rows.append(np.asarray(m.data).reshape(int(m.layout.dim[0].size), len(cols)))
    a = np.vstack(rows)
    return {c: a[:, i] for i, c in enumerate(cols)}


def _integral(t, power, t0, t1):
    m = (t >= t0) & (t <= t1)
    return float(np.trapezoid(power[m], t[m]))


def test_heat_at_0p2s_is_the_heat_since_this_cut(two_drops, tmp_path, params):
    """The second drop's bag: heat at 0.2 s = 1/2 int H_r dt and int H_b dt over [t_cut, t_cut +
    0.2 s] (eq. 23), integrated here from the recorded powers (trapezoid on the 10 us rows: the
    impact spikes of H_r span several rows; 1e-3 relative covers the rule's error, measured at
    3e-4). The states already hold a large share of that at the cut, so the session's total
    would fail; amb-drop's summary (amb_plant.metrics) must agree on the same arrays."""
    from amb_plant.metrics import drop_summary
    bag = record_drop(two_drops.second, tmp_path, pre_trigger=0.005)
    run, _ = _analyze(tmp_path, bag)
    col = _truth(bag)
    t, t_cut = col["t"], two_drops.t_cut2
    assert run["t_cut_s"] == pytest.approx(t_cut)
    rub = 0.5 * _integral(t, col["left_rub_power"], t_cut, t_cut + 0.2)
    bearing = _integral(t, col["left_bearing_power"], t_cut, t_cut + 0.2)
    assert run["sim"]["rub_heat_0_2s_J"] == pytest.approx(rub, rel=1e-3)
    assert run["sim"]["bearing_heat_0_2s_J"] == pytest.approx(bearing, rel=1e-3)
    assert np.interp(t_cut, t, col["left_rub_heat"]) > 0.3 * rub            # the states do not start at 0
    assert np.interp(t_cut, t, col["left_bearing_heat"]) > 0.1 * bearing
    whole = two_drops.whole
    s = drop_summary(whole.t - t_cut, whole.truth, params, "ddcb")
    assert s["rub_heat_left_J_0p2s"] == pytest.approx(rub, rel=1e-3)
    assert s["bearing_heat_left_J_0p2s"] == pytest.approx(bearing, rel=1e-3)


def test_analysis_ends_at_the_first_restore(two_drops, tmp_path):
    """The bag of the first cut holds the restore, the levitated stretch and the second drop:
    the analysis stops at the restore (30 ms after the cut). Windows of 0.1-0.2 s are n/a with
    the reason, the open-ended figures are maxima over [cut, restore] only (the second drop's
    larger impacts and the later heating are outside), and summary.md states both lengths."""
    bag = record_drop(two_drops.whole, tmp_path, pre_trigger=0.005)
    run, md = _analyze(tmp_path, bag)
    t_cut, t_restore = two_drops.t_cut1, two_drops.t_restore
    assert run["t_cut_s"] == pytest.approx(t_cut)
    assert run["analysis_end_reason"] == "restore"
    assert run["analysis_end_s"] == pytest.approx(t_restore)
    assert run["analysed_after_cut_s"] == pytest.approx(FIRST_DROP_S, abs=1e-6)
    assert run["record_after_cut_s"] > FIRST_DROP_S + LEVITATED_S + 0.2
    sim, daq = run["sim"], run["daq"]
    for key in ("peak_contact_force_N", "orbit_angular_range_deg", "rub_heat_0_2s_J", "bearing_heat_0_2s_J",
                "intermediate_race_spin_up_s", "intermediate_to_inner_speed_ratio"):
        assert sim[key] is None, key
        assert "analysis ends 0.030 s after the cut (restore)" in sim["not_covered"][key]
    assert sim["inner_race_spin_up_s"] is None and "restore" in sim["not_covered"]["inner_race_spin_up_s"]
    assert daq["inner_race_spin_up_s"] is None and "restore" in daq["not_covered"]["inner_race_spin_up_s"]
    col = _truth(bag)
    t = col["t"]
    m = (t >= t_cut + 0.01) & (t <= t_restore)
    radius = np.hypot(col["left_journal_x"], col["left_journal_y"])
    assert sim["peak_journal_radius_m"] == pytest.approx(radius[m].max())
    assert radius[t > t_restore].max() > radius[m].max()          # the second drop would have counted
    temp = col["left_inner_race_temperature"]
    w = (t >= t_cut) & (t <= t_restore)
    assert sim["max_temperature_rise_K"] == pytest.approx(temp[w].max() - np.interp(t_cut, t, temp))
    assert "record 0.3" in md and "analysed to 0.030 s (restore at t = " in md
    assert "| peak contact force 0-0.2 s (N) | sim | n/a (analysis ends 0.030 s after the cut (restore); " \
           "window 0-0.2 s) |" in md


def test_a_short_bag_reports_what_it_covers(ddcb_drop, tmp_path):
    """A drop whose record ends 0.138 s after the cut: the 0-0.2 s figures are n/a, t_bi (~0.035 s,
    held 20 ms) is there, t_bo and the speed ratio (a fit that needs 0.05-0.15 s at the least) are
    n/a with that reason, and the length is printed."""
    r = ddcb_drop
    keep = r.t <= r.t_cut + 0.138
    short = replace(r, t=r.t[keep], truth=r.truth[keep], events=[e for e in r.events if e.t <= r.t_cut + 0.138])
    run, md = _analyze(tmp_path, record_drop(short, tmp_path, pre_trigger=0.005))
    sim = run["sim"]
    assert run["analysis_end_reason"] == "end of the record"
    assert run["record_after_cut_s"] == pytest.approx(0.138, abs=1e-5)
    for key in ("peak_contact_force_N", "orbit_angular_range_deg", "rub_heat_0_2s_J", "intermediate_race_spin_up_s",
                "intermediate_to_inner_speed_ratio"):
        assert sim[key] is None and "analysis ends 0.138 s after the cut (end of the record)" in sim["not_covered"][key]
    assert 0.02 < sim["inner_race_spin_up_s"] < 0.06
    assert "record 0.138 s after the cut" in md

"""amb-analyze on bags of a DDCB and an SDCB drop: figures exist, and the summary's numbers are
what the bag's messages give when recomputed here independently."""
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from amb_daq.offline import record_drop


@pytest.fixture(scope="module")
def bags(tmp_path_factory, ddcb_drop, sdcb_drop):
    root = tmp_path_factory.mktemp("bags")
    return record_drop(ddcb_drop, root), record_drop(sdcb_drop, root)


def _truth_from_bag(bag):
    rows, cols = [], None
    with AnyReader([Path(bag)], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as r:
        conns = [c for c in r.connections if c.topic == "/amb/truth/signals"]
        for conn, _, raw in r.messages(connections=conns):
            m = r.deserialize(raw, conn.msgtype)
            cols = m.layout.dim[1].label.split(",")
            rows.append(np.asarray(m.data).reshape(int(m.layout.dim[0].size), len(cols)))
        ev = [c for c in r.connections if c.topic == "/amb/events"]
        t_cut = None
        for conn, _, raw in r.messages(connections=ev):
            e = json.loads(r.deserialize(raw, conn.msgtype).data)
            if e["kind"] == "power_cut":
                t_cut = e["t"]
    a = np.vstack(rows)
    return {c: a[:, i] for i, c in enumerate(cols)}, t_cut


def test_report_figures_and_summary_recomputed_from_the_bag(bags, tmp_path, params):
    ddcb, sdcb = bags
    out = tmp_path / "report"
    res = subprocess.run([str(Path(sys.executable).with_name("amb-analyze")), ddcb, "--compare", sdcb,
                          "--out", str(out)], capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    assert str(out) in res.stdout
    for f in ("orbit.png", "contact_force.png", "speeds.png", "heat.png", "temperature.png"):
        p = out / f
        assert p.exists() and p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and p.stat().st_size > 10000
    summary = json.loads((out / "summary.json").read_text())
    md = (out / "summary.md").read_text()
    assert "| peak contact force 0-0.2 s (N) |" in md and "ratio 0.70-0.80" in md
    runs = {r["catcher"]: r for r in summary["runs"]}
    assert set(runs) == {"ddcb", "sdcb"}
    for cb, bag in (("ddcb", ddcb), ("sdcb", sdcb)):
        col, t_cut = _truth_from_bag(bag)
        t = col["t"]
        s = runs[cb]["sim"]
        assert runs[cb]["t_cut_s"] == pytest.approx(t_cut)
        w = (t >= t_cut) & (t <= t_cut + 0.2)
        assert s["peak_contact_force_N"] == pytest.approx(col["left_normal_force"][w].max())
        after = t >= t_cut + 0.01
        assert s["peak_journal_radius_m"] == pytest.approx(
            np.hypot(col["left_journal_x"], col["left_journal_y"])[after].max())
        assert s["rub_heat_0_2s_J"] == pytest.approx(np.interp(t_cut + 0.2, t, col["left_rub_heat"]))
        assert s["bearing_heat_0_2s_J"] == pytest.approx(np.interp(t_cut + 0.2, t, col["left_bearing_heat"]))
        T = col["left_inner_race_temperature"]
        assert s["max_temperature_rise_K"] == pytest.approx(T[t >= t_cut].max() - np.interp(t_cut, t, T))
        ok = params.contact.bore_radius * col["left_inner_race_speed"] >= \
            0.99 * params.rotor.journal_radius * col["rotor_speed"]
        first = t[(t >= t_cut) & ok][0] - t_cut
        assert s["inner_race_spin_up_s"] == pytest.approx(first)
        tail = t >= t[-1] - 0.1
        ratio = col["left_intermediate_race_speed"][tail].mean() / col["left_inner_race_speed"][tail].mean()
        if cb == "sdcb":
            assert ratio == 0.0 and s["intermediate_to_inner_speed_ratio"] is None   # no intermediate race
        else:
            assert s["intermediate_to_inner_speed_ratio"] == pytest.approx(ratio)
    r = summary["comparison"]["ratios_sim"]
    assert r["ratio_peak_contact_force"] == pytest.approx(
        runs["ddcb"]["sim"]["peak_contact_force_N"] / runs["sdcb"]["sim"]["peak_contact_force_N"])
    # the DAQ side exists and is close to the plant for quantities it measures directly
    assert runs["ddcb"]["daq"]["peak_journal_radius_m"] == pytest.approx(
        runs["ddcb"]["sim"]["peak_journal_radius_m"], rel=0.02)

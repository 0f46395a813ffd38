"""amb-analyze on bags of a DDCB and an SDCB drop: figures exist, and the summary's numbers are
what the bag's messages give when recomputed here independently."""
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from amb_daq.offline import record_drop
from amb_plant.metrics import intermediate_race_approach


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


def _spin_up(col, t_cut, params, window=5e-3, band=0.10, hold=0.02):
    """t_bi from the bag's truth by another route than amb_plant.metrics: the 5 ms mean speeds as
    angle travelled / 5 ms (the truth's angle columns, what a stripe sensor counts), then the
    first row from which the surface speeds stay within 10 % for 20 ms, by a plain loop."""
    t = col["t"]
    mean = {}
    for name in ("rotor", "left_inner_race"):
        angle = col[f"{name}_angle"]
        mean[name] = (angle - np.interp(t - window, t, angle)) / window
    journal = params.rotor.journal_radius * mean["rotor"]
    race = params.contact.bore_radius * mean["left_inner_race"]
    inside = (np.abs(journal - race) <= band * np.abs(journal)) & (t - window >= t[0])
    for i in np.flatnonzero((t >= t_cut) & inside):
        stop = np.searchsorted(t, t[i] + hold, side="right")
        if t[i] + hold <= t[-1] and inside[i:stop].all():
            return t[i] - t_cut
    return None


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
        for name in ("rub", "bearing"):       # heat of this drop: E(t_cut + 0.2) - E(t_cut)
            e = col[f"left_{name}_heat"]
            assert s[f"{name}_heat_0_2s_J"] == pytest.approx(np.interp(t_cut + 0.2, t, e) - np.interp(t_cut, t, e))
        T = col["left_inner_race_temperature"]
        assert s["max_temperature_rise_K"] == pytest.approx(T[t >= t_cut].max() - np.interp(t_cut, t, T))
        assert s["inner_race_spin_up_s"] == pytest.approx(_spin_up(col, t_cut, params), abs=1.5e-5)
        # t_bo and the steady ratio: the fitted approach on the speeds this test decoded from the bag
        # (the report must read the same rows), near the viscous torque balance's 0.142 (docs/results.md)
        mid, inner = col["left_intermediate_race_speed"], col["left_inner_race_speed"]
        fit = intermediate_race_approach(t - t_cut, inner, mid)
        if cb == "sdcb":
            assert not np.any(mid != 0.0) and fit is None                   # no intermediate race
            assert s["intermediate_to_inner_speed_ratio"] is None and s["intermediate_race_spin_up_s"] is None
        else:
            assert s["intermediate_to_inner_speed_ratio"] == pytest.approx(fit.steady_ratio)
            assert s["intermediate_race_spin_up_s"] == pytest.approx(fit.t_level)
            assert fit.steady_ratio == pytest.approx(0.142, rel=0.15)
    r = summary["comparison"]["ratios_sim"]
    assert r["ratio_peak_contact_force"] == pytest.approx(
        runs["ddcb"]["sim"]["peak_contact_force_N"] / runs["sdcb"]["sim"]["peak_contact_force_N"])
    # the DAQ side exists and is close to the plant for quantities it measures directly
    assert runs["ddcb"]["daq"]["peak_journal_radius_m"] == pytest.approx(
        runs["ddcb"]["sim"]["peak_journal_radius_m"], rel=0.02)
    assert "record 0.250 s after the cut" in md


def test_spin_up_time_agrees_between_truth_and_stripe_sensors(bags, tmp_path, instruments):
    """One definition for both (5 ms mean speeds, 10 % band held 20 ms). What separates them: the
    sensors update every 1 ms (their t_bi is up to 1 ms late) and their edges span the window
    short by up to one stripe pitch at each end, which moves the mean's centre by up to a pitch
    time (2 pi / 8 stripes / ~1200 rad/s = 0.65 ms) for each part; on the slip ramp a time
    shift moves the crossing by the same time. Tolerance 1 ms + 2 x 0.65 ms = 2.3 ms, and the
    DDCB/SDCB ratio within 2 x 2.3 ms / 35 ms = 0.13. (The old first entry into a 1 % band of the
    instantaneous speed gave 0.037 s from the truth and 0.046 s from the sensors on the demo-like
    DDCB drop; measured now: within 0.8 ms on seeds 0-3 of both catchers.)"""
    ddcb, sdcb = bags
    out = tmp_path / "report"
    res = subprocess.run([str(Path(sys.executable).with_name("amb-analyze")), ddcb, "--compare", sdcb,
                          "--out", str(out)], capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    runs = {r["catcher"]: r for r in json.loads((out / "summary.json").read_text())["runs"]}
    st = instruments.stripe_sensors
    pitch_time = 2 * np.pi / min(st.stripes_rotor, st.stripes_inner_race) / 1200.0
    tol = 1.0 / st.update_rate + 2 * pitch_time
    for cb in ("ddcb", "sdcb"):
        sim, daq = runs[cb]["sim"]["inner_race_spin_up_s"], runs[cb]["daq"]["inner_race_spin_up_s"]
        assert 0.02 < sim < 0.06
        assert abs(sim - daq) <= tol, (cb, sim, daq)
    sim_ratio = runs["ddcb"]["sim"]["inner_race_spin_up_s"] / runs["sdcb"]["sim"]["inner_race_spin_up_s"]
    daq_ratio = runs["ddcb"]["daq"]["inner_race_spin_up_s"] / runs["sdcb"]["daq"]["inner_race_spin_up_s"]
    assert abs(sim_ratio - daq_ratio) <= 2 * tol / 0.035


def _daq_speed(bag, name):
    """(stamps, velocities of joint ``name``) of /daq/speed, decoded with rosbags."""
    t, v = [], []
    with AnyReader([Path(bag)], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as r:
        conns = [c for c in r.connections if c.topic == "/daq/speed"]
        for conn, _, raw in r.messages(connections=conns):
            m = r.deserialize(raw, conn.msgtype)
            t.append(m.header.stamp.sec + m.header.stamp.nanosec * 1e-9)
            v.append(float(m.velocity[list(m.name).index(name)]))
    return np.array(t), np.array(v)


def test_daq_spin_up_and_ratio_beside_the_truth_of_the_same_bag(bags, tmp_path):
    """Issue 19, item 8, against the truth rows of the same bag. /daq/speed of the left
    intermediate race never reads 0 while the truth turns faster than pitch / timeout (one edge per
    timeout): where it has no estimate (a race starting from rest at the cut, until its third
    edge) it is NaN. The report's stripe-sensor steady ratio is then the truth's approach fitted
    over the stretch the sensor sees (from its first estimate after the cut): a stripe estimate at
    t_u is the true speed of a moment at most D = max(window, 2 pitch / w_min) earlier (the last
    pitches at the slowest speed w_min of that stretch), and a delay D moves q by at most
    q_inf D / tau (the approach's slope), so the ratio is within that plus twice the estimator's
    quantisation bound (1/fs over the shortest pitch time). Before the fix the race read 0 until
    its second edge and the fit saw a jump from 0 (t_bo 22 % early, ratio 8 % low on the demo).
    t_bo itself is not compared here: from this 0.25 s record the fit extrapolates to ~0.7 s,
    where a 1 % speed error moves it by ~10 %; on a 0.5 s record the DAQ's 0.703 s is within 2 %
    of the truth's 0.689 s (measured, DDCB seed 1)."""
    ddcb, _ = bags
    out = tmp_path / "report"
    res = subprocess.run([str(Path(sys.executable).with_name("amb-analyze")), ddcb, "--out", str(out)],
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    daq = json.loads((out / "summary.json").read_text())["runs"][0]["daq"]
    custom = yaml.safe_load((Path(ddcb) / "metadata.yaml").read_text())["rosbag2_bagfile_information"]["custom_data"]
    inst = json.loads(custom["instruments"])
    window = inst["stripe_sensors.window_ms"] * 1e-3
    update = 1.0 / inst["stripe_sensors.update_rate_hz"]
    timeout = inst["stripe_sensors.timeout_ms"] * 1e-3
    pitch = 2 * math.pi / inst["stripe_sensors.stripes_intermediate_race"]
    fs = inst["ni9215.sample_rate_hz"]
    col, t_cut = _truth_from_bag(ddcb)
    t = col["t"] - t_cut
    mid_true = col["left_intermediate_race_speed"]
    ts, mid = _daq_speed(ddcb, "cb_left_intermediate_race")
    ts = ts - t_cut
    turning = np.interp(ts, t, mid_true) > pitch / timeout
    assert np.all(mid[turning] != 0.0), "reads 0 while the race turns"
    gap = (ts >= 0) & np.isnan(mid)
    assert gap.any(), "no estimate right after the cut: NaN"
    seen_from = float(ts[(ts > ts[gap][0]) & np.isfinite(mid)][0])
    fit = intermediate_race_approach(t, col["left_inner_race_speed"], mid_true, fit_from=max(0.05, seen_from))
    assert fit is not None and math.isfinite(daq["intermediate_race_spin_up_s"])
    w_min = float(np.min(mid_true[t >= seen_from]))
    delay = max(window, 2 * pitch / w_min, update)
    quantisation = (1 / fs) / (pitch / float(np.max(mid_true)) - 1 / fs)
    tol = fit.steady_ratio * (delay / fit.time_constant + 2 * quantisation)
    assert abs(daq["intermediate_to_inner_speed_ratio"] - fit.steady_ratio) <= tol, (daq, fit, tol)

"""Every raw NI-9215 channel of a real bag carries what its label says, and the DAQ's engineering
topics (/daq/speed, /daq/temperature/*) carry the part their name says.

The bag is written by the DAQ session from a real drop (amb_plant.scenario) and read back with
rosbags' AnyReader (a reader we did not write); each channel is found by its label in the frame's
dim[1] label and checked against the plant's truth by another route than the DAQ's code:

- probe channels: eq. 1, v_s = (0.5 x0 + x) G_s with x0 = 0.25 mm, G_s = 20 V/mm (paper section 2),
  of the displacement at the probe plane z = -/+ l_s obtained from the truth's journal centres at
  the CB planes z = -/+ l_b by the rigid-rotor relation (linear in z);
- stripe channels: the rising edges of the sampled pulse (threshold half the pulse height) give
  the mean speed over a stretch, which must equal the truth angle travelled by that part divided by
  the time between the edges;
- IR channels: the analog output mapped back to degC equals the truth temperature of that race;
- spare channels read 0 V.

Three signal paths: the default, the paper's and the paper's sensors as quadrature pairs.

Instruments for this test: IR thermometers without lag and resolution, updating at 10 kHz, so the
channel follows its race's temperature to a few mK and the left and right races (which heat
differently) cannot be confused within the tolerance; everything else is the default.
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import yaml
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from amb_daq.offline import record_drop
from amb_daq.params import load_instruments

SHARP_IR = {"ir_thermometer.time_constant_ms": 0.0, "ir_thermometer.resolution_C": 0.0,
            "ir_thermometer.update_rate_hz": 10000.0}
#: The signal paths under test: the emulation's default, the paper's (three stripe sensors, IR
#: thermometers beside the boards), and the paper's sensors as quadrature pairs with the IR
#: outputs on the boards (all twelve channels used).
LAYOUTS = {
    "default": {},
    "paper": {"stripe_sensors.on_both_catcher_bearings": False, "ir_thermometer.through_ni9215": False},
    "paper_quadrature": {"stripe_sensors.on_both_catcher_bearings": False, "stripe_sensors.quadrature": True},
}
PARTS = ("rotor", "cb_left_inner_race", "cb_left_intermediate_race", "cb_right_inner_race",
         "cb_right_intermediate_race")          # the plant's joint names (sim_node's JOINT_NAMES)


def _read_bag(bag):
    raw, speed, temps, truth, cols, frames = {}, [], {}, [], None, {}
    with AnyReader([Path(bag)], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as r:
        for conn, _t, data in r.messages():
            if conn.topic.startswith("/daq/raw/"):
                m = r.deserialize(data, conn.msgtype)
                labels = m.layout.dim[1].label.split(",")
                rows = np.asarray(m.data).reshape(int(m.layout.dim[0].size), len(labels))
                raw.setdefault(conn.topic.rsplit("/", 1)[1], (labels, []))[1].append(rows)
            elif conn.topic == "/daq/speed":
                m = r.deserialize(data, conn.msgtype)
                frames.setdefault(conn.topic, set()).add(m.header.frame_id)
                speed.append((m.header.stamp.sec + m.header.stamp.nanosec * 1e-9, list(m.name),
                              np.asarray(m.velocity)))
            elif conn.topic.startswith("/daq/temperature/"):
                m = r.deserialize(data, conn.msgtype)
                frames.setdefault(conn.topic, set()).add(m.header.frame_id)
                temps.setdefault(conn.topic.rsplit("/", 1)[1], []).append(
                    (m.header.stamp.sec + m.header.stamp.nanosec * 1e-9, m.temperature))
            elif conn.topic == "/amb/truth/signals":
                m = r.deserialize(data, conn.msgtype)
                cols = m.layout.dim[1].label.split(",")
                truth.append(np.asarray(m.data).reshape(int(m.layout.dim[0].size), len(cols)))
    custom = yaml.safe_load((Path(bag) / "metadata.yaml").read_text())[
        "rosbag2_bagfile_information"]["custom_data"]
    tr = np.vstack(truth)
    channels = {}
    for board, (labels, parts) in raw.items():
        rows = np.vstack(parts)
        for j, name in enumerate(labels[1:], start=1):
            channels[name] = (board, j - 1, rows[:, 0], rows[:, j])
    return {"channels": channels, "labels": {b: v[0] for b, v in raw.items()},
            "truth": {c: tr[:, i] for i, c in enumerate(cols)}, "speed": speed,
            "temps": {k: np.array(v) for k, v in temps.items()}, "custom": custom, "frames": frames}


@pytest.fixture(scope="module", params=list(LAYOUTS))
def bag(request, tmp_path_factory, ddcb_drop):
    inst = load_instruments(overrides={**SHARP_IR, **LAYOUTS[request.param]})
    return _read_bag(record_drop(ddcb_drop, tmp_path_factory.mktemp("channels"), instruments=inst)), inst


def _truth(tr, part, quantity):
    """Truth column of a part named as the plant's joints: cb_left_inner_race -> left_inner_race_*."""
    return tr[f"{part[3:] if part.startswith('cb_') else part}_{quantity}"]


def _stripe_parts(inst):
    if inst.stripe_sensors.on_both_catcher_bearings:
        return PARTS
    return ("rotor", "cb_left_inner_race", "cb_left_intermediate_race")


def _stripes(inst, part):
    st = inst.stripe_sensors
    if part == "rotor":
        return st.stripes_rotor
    return st.stripes_inner_race if part.endswith("inner_race") else st.stripes_intermediate_race


def test_joint_names_are_the_plants():
    from amb_ros.lockstep import JOINT_NAMES
    assert tuple(JOINT_NAMES) == PARTS


def test_every_channel_is_a_signal_of_the_layout_or_spare(bag):
    """The map holds exactly the layout's signals once each, the rest are spares reading 0 V."""
    data, inst = bag
    names = [n for b in sorted(data["labels"]) for n in data["labels"][b][1:]]
    assert len(names) == 12 and len(set(names)) == 12
    signals = {f"probe_{a}_voltage" for a in ("x1", "y1", "x2", "y2")}
    for part in _stripe_parts(inst):
        signals.add(f"stripe_{part}_voltage")
        if inst.stripe_sensors.quadrature:
            signals.add(f"stripe_{part}_quadrature_voltage")
    if inst.ir_thermometer.through_ni9215:
        signals |= {"ir_cb_left_inner_race_voltage", "ir_cb_right_inner_race_voltage"}
    assert {n for n in names if not n.startswith("spare_")} == signals
    for name in names:
        if name.startswith("spare_"):
            assert np.all(data["channels"][name][3] == 0.0), name


def _rising_edges(t, v, threshold):
    hi = v >= threshold
    return t[1:][hi[1:] & ~hi[:-1]]


def _edge_speeds(edges, pitch, stretch=0.01):
    """(first edge, last edge, mean speed) per stretch of ~``stretch`` s holding >= 3 edges."""
    out = []
    start = 0
    while start < edges.size - 2:
        stop = int(np.searchsorted(edges, edges[start] + stretch))
        stop = max(stop, start + 3)
        e = edges[start:stop]
        if e.size >= 3:
            out.append((e[0], e[-1], pitch * (e.size - 1) / (e[-1] - e[0])))
        start = stop - 1
    return out


def _truth_mean_speed(truth, part, t0, t1):
    angle = _truth(truth, part, "angle")
    t = truth["t"]
    return (np.interp(t1, t, angle) - np.interp(t0, t, angle)) / (t1 - t0)


def test_channel_map_of_the_bag_is_the_frames_labels(bag):
    """custom_data.channel_map names, board by board, the columns the frames carry."""
    data, _ = bag
    recorded = json.loads(data["custom"]["channel_map"])
    assert set(recorded) == set(data["labels"])
    for board, labels in data["labels"].items():
        assert labels[0] == "t" and labels[1:] == list(recorded[board])


def test_probe_channels_hold_eq1_of_the_truth_displacement(bag, params):
    """Tolerance: half an NI-9215 LSB (20 V / 2^16 / 2 = 0.15 mV) plus 1 uV of rounding; the DAQ
    samples at the truth grid's instants (both 100 kHz), so no interpolation error enters."""
    data, inst = bag
    tr = data["truth"]
    ls, lb = params.rotor.sensor_offset, params.rotor.cb_offset
    gain, x0 = 20.0e3, 0.25e-3                      # V/m, m: the paper's G_s and x_0
    for plane, z in (("1", -ls), ("2", ls)):
        for axis in ("x", "y"):
            left, right = tr[f"left_journal_{axis}"], tr[f"right_journal_{axis}"]
            disp = 0.5 * (left + right) + (right - left) / (2 * lb) * z
            name = f"probe_{axis}{plane}_voltage"
            _, _, t, v = data["channels"][name]
            expected = (0.5 * x0 + np.interp(t, tr["t"], disp)) * gain
            lsb = 2 * inst.ni9215.range / 2 ** inst.ni9215.resolution
            assert np.max(np.abs(v - expected)) <= lsb / 2 + 1e-6, name


@pytest.mark.parametrize("part", PARTS)
def test_stripe_channel_edges_give_the_speed_of_its_part(bag, part):
    """Each rising edge is seen at the first sample after it (late by [0, 1/fs)), so over a
    stretch of duration T between first and last edge the edge speed and the truth's mean speed
    (angle travelled / T at the detected edge times) differ by at most 2 w / (fs T), the angle
    the part turns in one sample at each end. The other parts' speeds must miss this bound on
    some stretch (the check tells the channels apart). A quadrature partner's edges give the same
    speed, and it is low at every rising edge of its main channel (every part turns forward)."""
    data, inst = bag
    st = inst.stripe_sensors
    if part not in _stripe_parts(inst):
        assert f"stripe_{part}_voltage" not in data["channels"]
        return
    n = _stripes(inst, part)
    tr = data["truth"]
    fs = inst.ni9215.sample_rate
    names = [f"stripe_{part}_voltage"] + ([f"stripe_{part}_quadrature_voltage"] if st.quadrature else [])
    for name in names:
        _, _, t, v = data["channels"][name]
        assert set(np.unique(v)) <= {0.0, st.pulse_high}, "a stripe channel holds 0 / high V pulses"
        edges = _rising_edges(t, v, 0.5 * st.pulse_high)
        angle = _truth(tr, part, "angle")
        travelled = np.interp(t[-1], tr["t"], angle) - np.interp(t[0], tr["t"], angle)
        assert abs(edges.size - travelled * n / (2 * math.pi)) <= 2
        stretches = _edge_speeds(edges, 2 * math.pi / n)
        assert len(stretches) >= 5
        for t0, t1, w in stretches:
            w_true = _truth_mean_speed(tr, part, t0, t1)
            assert abs(w - w_true) <= 2 * abs(w_true) / (fs * (t1 - t0)) + 1e-9, (name, t0)
        for other in PARTS:
            if other != part:
                assert any(abs(w - _truth_mean_speed(tr, other, t0, t1)) > 2 * abs(w) / (fs * (t1 - t0)) + 1e-9
                           for t0, t1, w in stretches), f"{part} and {other} cannot be told apart"
    if st.quadrature:
        _, _, t, a = data["channels"][names[0]]
        b = data["channels"][names[1]][3]
        hi = a >= 0.5 * st.pulse_high
        rising = np.flatnonzero(hi[1:] & ~hi[:-1]) + 1
        assert rising.size > 10 and np.all(b[rising] == 0.0)


def _held_at_updates(t, truth_t, temperature, update_rate):
    """The race temperature at the last reading update at or before each t (updates at
    m / update_rate, held in between), as the instrument's output holds it."""
    t_update = np.floor(np.asarray(t) * update_rate + 1e-6) / update_rate
    return np.interp(t_update, truth_t, temperature)


def _lsb_in_degc(inst):
    ir = inst.ir_thermometer
    return 2 * inst.ni9215.range / 2 ** inst.ni9215.resolution / 10.0 * (ir.output_high - ir.output_low)


@pytest.mark.parametrize("cb", ("left", "right"))
def test_ir_channel_volts_give_the_temperature_of_its_race(bag, cb):
    """Output 0-10 V over [output_low, output_high] degC; with no lag and resolution the channel
    holds the race temperature of the last 10 kHz update to within half an ADC LSB (0.15 mV =
    1.5 mK over 0-100 degC). The other race's temperature must miss that (left and right heat
    differently by a few mK here), so a swapped label fails."""
    data, inst = bag
    ir = inst.ir_thermometer
    if not ir.through_ni9215:            # the paper's path: no channel for the thermometers
        assert not any(n.startswith("ir_") for n in data["channels"])
        return
    _, _, t, v = data["channels"][f"ir_cb_{cb}_inner_race_voltage"]
    reading = ir.output_low + v / 10.0 * (ir.output_high - ir.output_low)
    tr = data["truth"]
    tol = _lsb_in_degc(inst) / 2 + 1e-9
    expected = _held_at_updates(t, tr["t"], tr[f"{cb}_inner_race_temperature"], ir.update_rate)
    assert np.max(np.abs(reading - expected)) <= tol
    other = "right" if cb == "left" else "left"
    wrong = _held_at_updates(t, tr["t"], tr[f"{other}_inner_race_temperature"], ir.update_rate)
    assert np.max(np.abs(reading - wrong)) > 2 * tol


def test_speed_topic_names_carry_the_speed_of_that_part(bag):
    """/daq/speed at t_u is the edge count over the last 5 ms: it must match the truth's mean
    speed of the named part over [t_u - 5 ms, t_u] to within what the window's ends leave open:
    the counted edges span between W - 2 pitch times and W, so a part accelerating at alpha can
    differ by up to |alpha| x 2 pitch times plus the quantisation 2 w / (fs (W - 2 pitch))."""
    data, inst = bag
    st = inst.stripe_sensors
    tr = data["truth"]
    names = data["speed"][0][1]
    assert sorted(names) == sorted(_stripe_parts(inst))
    fs = inst.ni9215.sample_rate
    checked = 0
    for t_u, nm, vel in data["speed"]:
        assert nm == names
        for part, w in zip(nm, vel):
            n = _stripes(inst, part)
            w_true = _truth_mean_speed(tr, part, t_u - st.window, t_u)
            pitch_time = 2 * math.pi / n / max(abs(w_true), 1e-9)
            few_edges = 3 * pitch_time > st.window or t_u - st.window < tr["t"][0]
            if math.isnan(w):       # no estimate (no edge yet, first edges after a standstill)
                assert few_edges, (part, t_u, "NaN although the window holds edges")
                continue
            assert w >= 0.0          # every part turns forward: magnitude or signed, >= 0
            if few_edges:
                continue            # fewer than three edges in the window: the fallbacks apply
            sl = (tr["t"] >= t_u - st.window - 2 * pitch_time) & (tr["t"] <= t_u)
            alpha = np.max(np.abs(np.gradient(_truth(tr, part, "speed")[sl], tr["t"][sl])))
            tol = alpha * 2 * pitch_time + 2 * abs(w_true) / (fs * (st.window - 2 * pitch_time))
            assert abs(abs(w) - abs(w_true)) <= tol + 1e-6, (part, t_u)
            checked += 1
    assert checked > 100 * len(names)


@pytest.mark.parametrize("cb", ("left", "right"))
def test_temperature_topic_of_a_race_carries_its_temperature(bag, cb):
    """A reading published at update t_u is that race's temperature at t_u: through the sampled
    analog output within half an ADC LSB in degC, or exactly (the thermometer's own reading,
    no lag or resolution here) on the paper's path; the other race misses it."""
    data, inst = bag
    tr = data["truth"]
    series = data["temps"][f"cb_{cb}_inner_race"]
    tol = (_lsb_in_degc(inst) / 2 if inst.ir_thermometer.through_ni9215 else 0.0) + 1e-9
    expected = np.interp(series[:, 0], tr["t"], tr[f"{cb}_inner_race_temperature"])
    assert np.max(np.abs(series[:, 1] - expected)) <= tol
    other = "right" if cb == "left" else "left"
    wrong = np.interp(series[:, 0], tr["t"], tr[f"{other}_inner_race_temperature"])
    assert np.max(np.abs(series[:, 1] - wrong)) > 2 * tol


def test_instrument_headers_name_frames_of_amb_frames(bag, params):
    """/daq/temperature/<cb>_inner_race names its catcher-bearing plane and /daq/speed the rotor's
    nominal frame (the frame of truth/joint_states): frames that /amb/frames carries (its children,
    amb_plant.frames.static_frames, which test_late_joiner checks on the live topic). Issue 19,
    item 10: they named cb_left_inner_race and nothing."""
    from amb_plant.frames import static_frames
    served = {child for _, child, _ in static_frames(params)}
    data, inst = bag
    frames = data["frames"]
    assert frames["/daq/speed"] == {"amb_rotor"}
    temperature_topics = [t for t in frames if t.startswith("/daq/temperature/")]
    assert temperature_topics
    for topic in temperature_topics:
        side = topic.rsplit("/", 1)[1].split("_")[1]          # cb_<side>_inner_race
        assert frames[topic] == {f"cb_{side}"}, topic
    assert set().union(*frames.values()) <= served

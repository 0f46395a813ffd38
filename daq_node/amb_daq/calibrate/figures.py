"""The figures a calibration compares: what the rig's DAQ measures of one drop, by one route.

Both sides of a calibration go through :func:`daq_figures`, which is amb-analyze's instrument
analysis (:func:`amb_daq.report.run_metrics`, its ``daq`` part: :func:`amb_daq.metrics.instrument_metrics`):

- the **recording** (:func:`bag_figures`): a bag read back with rosbags, only the channels a rig
  has - ``/daq/speed`` (stripe sensors), ``/daq/temperature/*`` (IR thermometers),
  ``/daq/displacement`` (eddy-current probes) - and of ``/amb/events`` only the rig's own
  commands (``power_cut``, ``restore``); the truth topics (``/amb/truth/*``) are never read;
- the **model** (:mod:`amb_daq.calibrate.model`): the plant's truth rows of a drop fed through
  the same instrument models (:class:`amb_daq.instruments.DaqFrontEnd`), so a figure of the
  model is measured exactly as the rig measures it (stripe-speed quantisation, the IR
  thermometer's 100 ms lag and so on).

Figures (one catcher bearing, the left one, as amb-analyze):

========================  =============================================================  ====
name                      definition (docs/model.md §10)                                unit
========================  =============================================================  ====
``t_bi_s``                inner-race spin-up time t_bi (stripe speeds within 10 % 20 ms)  s
``t_bo_s``                intermediate-race spin-up time t_bo (95 % of the fitted ratio)  s
``speed_ratio``           fitted steady ratio w_bo / w_bi of the stripe speeds            1
``temperature_rise_K``    max inner-race temperature rise, IR thermometer                 K
``peak_journal_radius_m`` max journal radius at the CB plane from the probes (> 10 ms)    m
========================  =============================================================  ====
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from ..bagread import DISPLACEMENT_TOPIC, EVENTS_TOPIC, SPEED_TOPIC, TEMPERATURE_PREFIX, RunData, load_run
from ..params import load_instruments
from ..report import CB, _cb_extrapolation, run_metrics
from .spec import FIGURES  # noqa: F401  (re-exported: the figures' table)

#: the only events of a recording a rig knows itself: its own power cut and restore commands
RIG_EVENT_KINDS = ("power_cut", "restore")

#: the channels of a bag a calibration reads (and needs at least the speeds of)
DAQ_TOPICS = (SPEED_TOPIC, DISPLACEMENT_TOPIC, f"{TEMPERATURE_PREFIX}cb_{CB}_inner_race", EVENTS_TOPIC)


class RecordingError(ValueError):
    """A bag a calibration cannot use (one line: which bag and what it lacks)."""


def daq_figures(run: RunData) -> dict:
    """{figure name: value (nan when the drop does not show it)} of a run holding DAQ channels."""
    daq = run_metrics(run)["daq"]
    return {name: float(daq.get(key, math.nan)) for name, (key, *_rest) in FIGURES.items()}


def load_recording(bag_dir) -> RunData:
    """The DAQ channels of a bag recorded by daq_node (:data:`DAQ_TOPICS`); RecordingError when it
    has no stripe speeds or no power cut."""
    bag_dir = Path(bag_dir)
    if not (bag_dir / "metadata.yaml").is_file():
        raise RecordingError(f"{bag_dir} is not a bag directory (no metadata.yaml)")
    try:
        run = load_run(bag_dir, topics=set(DAQ_TOPICS), keep_raw=False)
    except Exception as exc:     # rosbags raises its own errors for broken bags; name the bag
        raise RecordingError(f"{bag_dir} cannot be read as a bag: {exc}") from None
    run.events = [e for e in run.events if e.get("kind") in RIG_EVENT_KINDS]
    if run.speed is None or not run.speed.shape[0]:
        raise RecordingError(f"{bag_dir} has no DAQ channels ({SPEED_TOPIC} is empty): record it with daq_node")
    if f"cb_{CB}_inner_race" not in run.speed_names or "rotor" not in run.speed_names:
        raise RecordingError(f"{bag_dir}: {SPEED_TOPIC} has no rotor / cb_{CB}_inner_race stripe sensor")
    if math.isnan(run.t_cut):
        raise RecordingError(f"{bag_dir} holds no power cut (no power_cut event, no t_cut in its custom data)")
    return run


def recording_instruments(run: RunData):
    """The instruments the recording was made with (its ``instruments`` custom data), so the model
    is measured the same way; the paper.yaml ones when the bag does not say."""
    try:
        values = json.loads(run.custom["instruments"])
    except (KeyError, TypeError, ValueError):
        return load_instruments()
    return load_instruments(overrides=values)


def recording_length_s(run: RunData) -> float:
    """Analysed time after the cut the recording holds (s): the model's drops are as long."""
    ends = [float(run.speed_t[-1])]
    for e in run.events:
        if e.get("kind") == "restore" and float(e["t"]) > run.t_cut:
            ends.append(float(e["t"]))
    return min(ends) - run.t_cut


def bag_figures(bag_dir) -> tuple[dict, RunData]:
    """(figures, the run read) of a recorded drop (module docstring)."""
    run = load_recording(bag_dir)
    return daq_figures(run), run


def traces(run: RunData, t_end_s: float, rate_hz: float = 2000.0) -> dict:
    """Decimated DAQ traces of a run for the report's figures: times after the cut (s) of the
    stripe speeds (rad/s), the IR temperature (degC) and the probes' journal centre at the CB
    plane (m), every ``1/rate_hz``."""
    out = {}
    t0 = run.t_cut
    if run.speed is not None and run.speed.shape[0]:
        ts = run.speed_t - t0
        keep = _every(ts, rate_hz, t_end_s)
        out["speed_t"] = ts[keep]
        for name in ("rotor", f"cb_{CB}_inner_race", f"cb_{CB}_intermediate_race"):
            if name in run.speed_names:
                out[f"speed_{name}"] = run.speed[keep, run.speed_names.index(name)]
    temp = run.temperature.get(f"cb_{CB}_inner_race")
    if temp is not None and len(temp[0]):
        tt = temp[0] - t0
        keep = _every(tt, rate_hz, t_end_s)
        out["temperature_t"], out["temperature_C"] = tt[keep], temp[1][keep]
    ext = _cb_extrapolation(run)
    if ext is not None:
        tp = ext[0] - t0
        keep = _every(tp, 20 * rate_hz, t_end_s)
        out["orbit_t"], out["orbit_x"], out["orbit_y"] = tp[keep], ext[1][keep], ext[2][keep]
    return out


def _every(t, rate_hz, t_end_s):
    """Indices of samples from 5 ms before the cut to t_end_s, at most one per 1/rate_hz."""
    idx = np.flatnonzero((t >= -0.005) & (t <= t_end_s + 1e-9))
    if idx.size == 0:
        return idx
    bins = np.floor((t[idx] - t[idx[0]]) * rate_hz).astype(np.int64)
    first = np.concatenate(([True], bins[1:] != bins[:-1]))
    return idx[first]

"""Read a bench bag back with a standard reader (rosbags AnyReader, Jazzy typestore).

:func:`load_run` returns the experiment as arrays: the truth batches concatenated (columns by
the names in each batch's dim[1] label), the control loop's batches (/amb/truth/loop: t, k,
probe volts, currents and switches the plant held) likewise, the DAQ's speeds, temperatures,
displacements and raw frames, the events, and the bag's custom data (catcher, run, trigger time). Nothing here decodes
CDR itself: every message goes through ``AnyReader.deserialize``.

:func:`window_coverage` says from the rows read back (not from what the recorder wrote into
custom_data) whether the truth and loop rows hold every sample of the bag's window
``[t_cut - pre_trigger_s, t_cut + post_trigger_s]``.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from .coverage import runs_from_times, window_coverage as _coverage

TRUTH_TOPIC = "/amb/truth/signals"
LOOP_TOPIC = "/amb/truth/loop"
SPEED_TOPIC = "/daq/speed"
DISPLACEMENT_TOPIC = "/daq/displacement"
EVENTS_TOPIC = "/amb/events"
TEMPERATURE_PREFIX = "/daq/temperature/"
RAW_PREFIX = "/daq/raw/"


def stamp_s(header) -> float:
    return header.stamp.sec + header.stamp.nanosec * 1e-9


def batch_rows(msg) -> tuple[list[str], np.ndarray]:
    """(column names, rows) of a 2-D Float64MultiArray batch (dim[0] rows, dim[1] columns)."""
    dims = msg.layout.dim
    cols = dims[1].label.split(",")
    rows = int(dims[0].size)
    data = np.asarray(msg.data, dtype=float)[msg.layout.data_offset:]
    return cols, data[: rows * len(cols)].reshape(rows, len(cols))


@dataclass
class RunData:
    path: str
    name: str
    custom: dict
    truth_columns: list = field(default_factory=list)
    truth: np.ndarray | None = None                 # rows x columns
    loop_columns: list = field(default_factory=list)
    loop: np.ndarray | None = None                  # rows x columns, one per control sample
    speed_names: list = field(default_factory=list)
    speed_t: np.ndarray | None = None
    speed: np.ndarray | None = None                 # rows x names (rad/s)
    temperature: dict = field(default_factory=dict)  # name -> (t, degC)
    displacement_columns: list = field(default_factory=list)
    displacement: np.ndarray | None = None
    raw: dict = field(default_factory=dict)          # board -> (columns, rows)
    events: list = field(default_factory=list)
    counts: dict = field(default_factory=dict)       # topic -> messages read
    log_times: dict = field(default_factory=dict)    # topic -> np.ndarray of log times (ns)
    types: dict = field(default_factory=dict)        # topic -> msgtype

    def col(self, name) -> np.ndarray:
        return self.truth[:, self.truth_columns.index(name)]

    def loop_col(self, name) -> np.ndarray:
        """A column of the loop rows (``t``, ``k``, ``v_x1``.., ``i_x1``.., ``zeta_x1``..)."""
        return self.loop[:, self.loop_columns.index(name)]

    @property
    def columns(self) -> dict:
        return {n: self.truth[:, i] for i, n in enumerate(self.truth_columns)}

    @property
    def span(self) -> tuple[float, float] | None:
        """(first, last) sim time (s) of the truth rows; None without truth rows."""
        if self.truth is None or not self.truth.shape[0]:
            return None
        t = self.col("t")
        return float(t[0]), float(t[-1])

    @property
    def t_cut(self) -> float:
        """Sim time (s) of the power cut the bag holds: the first ``power_cut`` event within the truth
        rows' span, else (a bag triggered by a cut) the recorder's t_cut / trigger time; NaN for a
        recording without a cut (a manual recording of the levitated rotor)."""
        span = self.span
        for e in self.events:
            if e.get("kind") == "power_cut" and (span is None or span[0] - 1e-9 <= float(e["t"]) <= span[1] + 1e-9):
                return float(e["t"])
        if self.custom.get("trigger", "power_cut") == "power_cut":
            for key in ("t_cut", "trigger_time"):
                if key in self.custom:
                    return float(self.custom[key])
        return math.nan

    @property
    def t_origin(self) -> float:
        """Time zero of the figures (s): the power cut, or the record's start when there is none."""
        t = self.t_cut
        if not math.isnan(t):
            return t
        span = self.span
        return span[0] if span else 0.0

    @property
    def catcher(self) -> str:
        return self.custom.get("catcher", "unknown")


def read_custom_data(bag_dir) -> dict:
    """custom_data of the bag's metadata.yaml (run, catcher, trigger time, geometry, ...)."""
    info = yaml.safe_load((Path(bag_dir) / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    return dict(info.get("custom_data") or {})


def load_run(bag_dir, topics=None, keep_raw=True) -> RunData:
    bag_dir = Path(bag_dir)
    ts = get_typestore(Stores.ROS2_JAZZY)
    truth_parts, loop_parts, speed_t, speed_v, disp_parts = [], [], [], [], []
    temps: dict = {}
    raw: dict = {}
    events = []
    counts: dict = {}
    logs: dict = {}
    types: dict = {}
    truth_cols = disp_cols = loop_cols = None
    names = []
    with AnyReader([bag_dir], default_typestore=ts) as reader:
        custom = read_custom_data(bag_dir)
        conns = [c for c in reader.connections if topics is None or c.topic in topics]
        for c in conns:
            types[c.topic] = c.msgtype
        for conn, t_ns, data in reader.messages(connections=conns):
            topic = conn.topic
            counts[topic] = counts.get(topic, 0) + 1
            logs.setdefault(topic, []).append(t_ns)
            if topic == TRUTH_TOPIC:
                msg = reader.deserialize(data, conn.msgtype)
                truth_cols, rows = batch_rows(msg)
                truth_parts.append(rows)
            elif topic == LOOP_TOPIC:
                msg = reader.deserialize(data, conn.msgtype)
                loop_cols, rows = batch_rows(msg)
                loop_parts.append(rows)
            elif topic == SPEED_TOPIC:
                msg = reader.deserialize(data, conn.msgtype)
                names = list(msg.name)
                speed_t.append(stamp_s(msg.header))
                speed_v.append(np.asarray(msg.velocity, dtype=float))
            elif topic.startswith(TEMPERATURE_PREFIX):
                msg = reader.deserialize(data, conn.msgtype)
                temps.setdefault(topic[len(TEMPERATURE_PREFIX):], []).append(
                    (stamp_s(msg.header), msg.temperature))
            elif topic == DISPLACEMENT_TOPIC:
                msg = reader.deserialize(data, conn.msgtype)
                disp_cols, rows = batch_rows(msg)
                disp_parts.append(rows)
            elif topic.startswith(RAW_PREFIX) and keep_raw:
                msg = reader.deserialize(data, conn.msgtype)
                cols, rows = batch_rows(msg)
                raw.setdefault(topic[len(RAW_PREFIX):], (cols, []))[1].append(rows)
            elif topic == EVENTS_TOPIC:
                msg = reader.deserialize(data, conn.msgtype)
                try:
                    events.append(json.loads(msg.data))
                except ValueError:
                    pass
    run = RunData(str(bag_dir), bag_dir.name, custom)
    if truth_parts:
        run.truth_columns = truth_cols
        run.truth = np.vstack(truth_parts)
    if loop_parts:
        run.loop_columns = loop_cols
        run.loop = np.vstack(loop_parts)
    run.speed_names = names
    run.speed_t = np.asarray(speed_t)
    run.speed = np.vstack(speed_v) if speed_v else np.zeros((0, len(names)))
    run.temperature = {k: (np.array([a for a, _ in v]), np.array([b for _, b in v])) for k, v in temps.items()}
    if disp_parts:
        run.displacement_columns = disp_cols
        run.displacement = np.vstack(disp_parts)
    run.raw = {k: (cols, np.vstack(parts)) for k, (cols, parts) in raw.items()}
    run.events = events
    run.counts = counts
    run.log_times = {k: np.asarray(v, dtype=np.int64) for k, v in logs.items()}
    run.types = types
    return run


def _float(custom, key):
    try:
        return float(custom[key])
    except (KeyError, TypeError, ValueError):
        return math.nan


def record_window(run) -> tuple[float, float] | None:
    """(start, end) s of the window the bag was asked to hold: around the power cut (from the
    bag's events) ``[t_cut - pre_trigger_s, t_cut + post_trigger_s]`` for a triggered bag, the
    recorder's ``window_start_s``/``window_end_s`` for a manual one; None if the bag does not say."""
    c = run.custom
    pre, post = _float(c, "pre_trigger_s"), _float(c, "post_trigger_s")
    if c.get("trigger") == "power_cut" or "window_start_s" not in c:
        t = run.t_cut
        if math.isnan(t) or math.isnan(pre):
            return None
        end = t + post if post > 0 else _float(c, "window_end_s")
        return None if math.isnan(end) else (t - pre, end)
    start, end = _float(c, "window_start_s"), _float(c, "window_end_s")
    return None if math.isnan(start) or math.isnan(end) else (start, end)


def window_coverage(run) -> dict:
    """Whether the bag's truth and loop rows (those it holds) cover its window without a gap.

    ``window_s`` [start, end]; per topic (``truth``, ``loop``) ``covered_from_s``,
    ``covered_to_s``, ``complete``; ``complete`` = both (an absent topic or window: False).
    """
    window = record_window(run)
    out = {"window_s": list(window) if window else None}
    parts = []
    for key, rows, cols in (("truth", run.truth, run.truth_columns), ("loop", run.loop, run.loop_columns)):
        if rows is None or not rows.shape[0]:
            continue
        cov = (_coverage(runs_from_times(rows[:, cols.index("t")]), *window) if window
               else {"covered_from_s": None, "covered_to_s": None, "complete": False})
        out[key] = cov
        parts.append(cov["complete"])
    out["complete"] = bool(window) and bool(parts) and all(parts)
    return out

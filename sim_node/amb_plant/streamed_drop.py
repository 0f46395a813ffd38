"""A drop whose histories are reduced while they are made: fixed-length drops and full coast-downs.

:func:`run_streamed_drop` runs the experiment of :func:`amb_plant.scenario.run_drop` — levitate,
cut at the lowest orbit point, drop — step for step the same (same recorder capacity, same
0.01 s advances, so the same steps and right-hand-side counts; the campaign tests check its
summary against ``amb-drop --json``), but the recorder hands every flushed block of output rows
to a :class:`DropObserver` instead of keeping them all. The observer computes, at the full output
rate (``simulation.output_rate_hz``):

* the whirl classification of both journals (:mod:`amb_plant.whirl`);
* the largest ball load of each ball row at its inner- and outer-race contact, turned into the
  maximum Hertz contact stress (:meth:`amb_plant.elements.hertz.HertzContact.max_pressure`): the
  compiled model reports the largest inner-race load Q_i of a row (aux ``MAX_BALL_LOAD_*``), and
  the outer-race load of that ball is Q_i + F_c with the centrifugal load F_c = m_b (d_p/2) w_c^2
  of the row's cage speed w_c (eq. 20), the same for every ball of the row;
* the largest inner-race temperature, the number of impacts (contact onsets), and in a
  coast-down the time at which the rotor speed falls to ``until_hz``;

and keeps the truth rows for :func:`amb_plant.metrics.drop_summary` (amb-drop's keys):

* a fixed-length drop (``after_drop_s``) keeps every row, as amb-drop does;
* a coast-down keeps every row for the first :data:`HEAD_S` after the cut (all windows of
  drop_summary lie there) and for the last :data:`TAIL_S` (the end-of-run means), and in between
  one row per 1/``history_rate_hz`` bin: the row of the largest left journal radius in the bin,
  so that the peak radius survives the decimation. Memory therefore grows with
  ``history_rate_hz`` (default 1 kHz: 0.7 MB per simulated second), not with the 100 kHz grid.

Event lists are drained after every advance into three compact arrays (time, kind, bearing).
"""
from __future__ import annotations

import math
import time
from array import array
from collections import deque
from dataclasses import dataclass

import numpy as np

from .elements.hertz import ISO76_STATIC_LIMIT_BALL_PA, bearing_layer
from .elements.laws import cage_speeds
from .metrics import max_temperature_rise
from .model import layout as L
from .model.plant import Recorder
from .scenario import DropResult, cut_at_lowest_point, levitate, prepare_levitated
from .summary import summarise
from .truth import CB_NAMES, COLUMN, truth_rows
from .whirl import WhirlClassifier, summarise_windows

#: coast-downs keep the full output rate this long after the cut (s)
HEAD_S = 0.3
#: ... and over this last stretch of the run (s); drop_summary averages over its last 0.1 s
TAIL_S = 0.15
#: rows of the pre-cut record kept before the cut (s), as run_drop's ``pre_trigger``
PRE_TRIGGER_S = 0.005
#: length of one advance after the cut (s), as in run_drop
CHUNK_S = 0.01

EVENT_KINDS = ("contact", "separation", "stick", "slip", "slip_reversal")
_KIND_CODE = {k: i for i, k in enumerate(EVENT_KINDS)}
ROWS = ("inner_bearing", "outer_bearing")


@dataclass(frozen=True)
class Duration:
    """How long a drop runs: ``after_drop_s`` seconds after the cut, or a coast-down until the
    rotor speed falls to ``until_hz`` (at most ``max_s`` seconds), histories decimated to
    ``history_rate_hz``."""

    after_drop_s: float | None = 0.5
    until_hz: float | None = None
    max_s: float | None = None
    history_rate_hz: float = 1000.0

    @property
    def coast_down(self) -> bool:
        return self.until_hz is not None

    @property
    def limit_s(self) -> float:
        return float(self.max_s if self.coast_down else self.after_drop_s)

    def as_dict(self) -> dict:
        if self.coast_down:
            return {"coast_down": {"until_hz": self.until_hz, "max_s": self.max_s,
                                   "history_rate_hz": self.history_rate_hz}}
        return {"after_drop_s": self.after_drop_s}


def metric_keys(catcher_names=CB_NAMES) -> tuple:
    """Keys of :attr:`StreamedDrop.metrics`, in order (the campaign's new columns)."""
    keys = []
    for cb in catcher_names:
        keys += [f"whirl_class_{cb}", f"backward_whirl_s_{cb}", f"forward_whirl_s_{cb}", f"impacts_{cb}"]
        for row in ROWS:
            for contact in ("inner", "outer"):
                keys.append(f"max_contact_stress_{cb}_{row}_{contact}_GPa")
        keys += [f"max_inner_race_temperature_{cb}_C", f"inner_race_temperature_rise_{cb}_K"]
    keys += ["iso76_static_limit_GPa", "t_until_hz_s"]
    return tuple(keys)


@dataclass
class StreamedDrop:
    """Outcome of :func:`run_streamed_drop`.

    ``result``: a :class:`~amb_plant.scenario.DropResult` holding the kept rows (all of them for
    a fixed-length drop), ``summary``: amb-drop's JSON summary of it, ``metrics``: the streamed
    figures (:func:`metric_keys`), ``windows``: whirl windows per bearing, ``events``: (t, kind
    code into EVENT_KINDS, bearing 0/1) arrays, ``history_rows``: rows kept.
    """

    result: DropResult
    summary: dict
    metrics: dict
    windows: dict
    events: dict
    history_rows: int


class StreamingRecorder(Recorder):
    """A :class:`~amb_plant.model.plant.Recorder` that passes each flushed block on to ``sink``
    (t, y, aux, modes) instead of keeping it; everything else, capacity included, unchanged."""

    def __init__(self, dt, start, sink):
        super().__init__(dt, start)
        self._sink = sink

    def flush(self, plant) -> None:
        super().flush(plant)
        if self.t_chunks:
            self._sink(self.t_chunks.pop(), self.y_chunks.pop(), self.aux_chunks.pop(), self.mode_chunks.pop())


class DropObserver:
    """Streaming metrics and history reduction of one drop (module docstring)."""

    def __init__(self, params, catcher, duration: Duration):
        self.params = params
        self.catcher = catcher
        self.duration = duration
        self.t_cut = None
        self._pending = []
        self._kept = []                      # truth blocks kept in full (head, or everything)
        self._decimated = []                 # coast-down: one row per bin after the head
        self._carry = None                   # rows of the decimation bin still open
        self._tail = deque()                 # coast-down: full-rate blocks of the last TAIL_S
        self.whirl = [WhirlClassifier() for _ in CB_NAMES]
        self.max_load = np.zeros((len(CB_NAMES), len(ROWS), 2))   # [cb, row, inner/outer contact]
        self.max_temperature = np.full(len(CB_NAMES), -math.inf)
        self.t_until = None
        self._last_speed = None
        self._until_w = None if duration.until_hz is None else 2 * math.pi * duration.until_hz
        self.rows_seen = 0
        cb = params.cb
        self._geometry = (cb.inner_bearing.ball_diameter, cb.inner_bearing.pitch_diameter,
                          cb.outer_bearing.ball_diameter, cb.outer_bearing.pitch_diameter)
        self._centrifugal = tuple(0.5 * cb[row].pitch_diameter * cb[row].ball_mass for row in ROWS)
        self._contacts = {row: bearing_layer(params, row) for row in ROWS}
        self.event_t = array("d")
        self.event_kind = array("b")
        self.event_cb = array("b")

    # -- input ---------------------------------------------------------------------------------
    def add(self, t, y, aux, modes) -> None:
        """Recorder sink: blocks are queued and processed in :meth:`process` (per advance, so
        that the many small blocks cut at events cost one vectorised pass)."""
        self._pending.append((t, y, aux, modes))

    def drain_events(self, plant) -> None:
        """Move the plant's event log into the compact arrays (the list would grow without end)."""
        for e in plant.events:
            self.event_t.append(e.t)
            self.event_kind.append(_KIND_CODE.get(e.kind, -1))
            self.event_cb.append(e.cb)
        plant.events.clear()

    def process(self) -> None:
        if not self._pending or self.t_cut is None:
            return
        t = np.concatenate([b[0] for b in self._pending])
        y = np.concatenate([b[1] for b in self._pending])
        aux = np.concatenate([b[2] for b in self._pending])
        modes = np.concatenate([b[3] for b in self._pending])
        self._pending.clear()
        rows = truth_rows(self.params, t, y, aux, modes)
        after = t >= self.t_cut
        if np.any(after):
            self._measure(t[after] - self.t_cut, rows[after], aux[after])
        self._keep(t - self.t_cut, rows)
        self.rows_seen += t.size

    # -- streaming metrics ---------------------------------------------------------------------
    def _measure(self, t_rel, rows, aux) -> None:
        w_bi_cols = [rows[:, COLUMN[f"{cb}_inner_race_speed"]] for cb in CB_NAMES]
        w_bo_cols = [rows[:, COLUMN[f"{cb}_intermediate_race_speed"]] for cb in CB_NAMES]
        for k, cb in enumerate(CB_NAMES):
            self.whirl[k].feed(t_rel, rows[:, COLUMN[f"{cb}_journal_x"]], rows[:, COLUMN[f"{cb}_journal_y"]],
                               rows[:, COLUMN[f"{cb}_normal_force"]], rows[:, COLUMN["rotor_angle"]])
            a = k * L.AUX_CB_SIZE
            w_ci, w_co = cage_speeds(w_bi_cols[k], w_bo_cols[k], *self._geometry)
            for r, (q_col, w_c) in enumerate(((L.AUX_MAX_BALL_LOAD_INNER, w_ci), (L.AUX_MAX_BALL_LOAD_OUTER, w_co))):
                if r == 1 and self.catcher == "sdcb":
                    continue
                q_inner = aux[:, a + q_col]
                q_outer = q_inner + self._centrifugal[r] * w_c * w_c
                self.max_load[k, r, 0] = max(self.max_load[k, r, 0], float(np.max(q_inner)))
                self.max_load[k, r, 1] = max(self.max_load[k, r, 1], float(np.max(q_outer)))
            temp = rows[:, COLUMN[f"{cb}_inner_race_temperature"]]
            self.max_temperature[k] = max(self.max_temperature[k], float(np.max(temp)))
        if self._until_w is not None and self.t_until is None:
            tt = t_rel
            w = rows[:, COLUMN["rotor_speed"]]
            if self._last_speed is not None:       # the last sample of the previous block
                tt = np.concatenate([[self._last_speed[0]], tt])
                w = np.concatenate([[self._last_speed[1]], w])
            below = np.flatnonzero(w <= self._until_w)
            if below.size:
                i = int(below[0])
                if i == 0:
                    self.t_until = float(tt[0])
                else:     # linear between the samples on either side of the crossing
                    frac = (w[i - 1] - self._until_w) / (w[i - 1] - w[i])
                    self.t_until = float(tt[i - 1] + frac * (tt[i] - tt[i - 1]))
            self._last_speed = (float(tt[-1]), float(w[-1]))

    # -- history reduction ---------------------------------------------------------------------
    def _keep(self, t_rel, rows) -> None:
        if not self.duration.coast_down:
            self._kept.append(rows)
            return
        head = t_rel < HEAD_S
        if np.any(head):
            self._kept.append(rows[head])
        rest = rows[~head]
        if rest.size == 0:
            return
        self._tail.append(rest)
        t_last = rest[-1, COLUMN["t"]]
        while len(self._tail) > 1 and self._tail[1][0, COLUMN["t"]] <= t_last - TAIL_S:
            self._tail.popleft()
        self._decimate(rest)

    def _decimate(self, rows) -> None:
        if self._carry is not None:
            rows = np.concatenate([self._carry, rows])
        t_rel = rows[:, COLUMN["t"]] - self.t_cut
        bins = np.floor((t_rel - HEAD_S) * self.duration.history_rate_hz).astype(np.int64)
        radius = np.hypot(rows[:, COLUMN["left_journal_x"]], rows[:, COLUMN["left_journal_y"]])
        last = bins[-1]
        closed = bins < last
        self._carry = rows[~closed]
        if np.any(closed):
            b = bins[closed]
            r = radius[closed]
            # per bin the index of the largest radius: sort by (bin, -radius), first of each bin
            order = np.lexsort((-r, b))
            first = order[np.concatenate([[True], np.diff(b[order]) != 0])]
            self._decimated.append(rows[closed][np.sort(first)])

    def history(self) -> np.ndarray:
        """The kept truth rows in time order (module docstring)."""
        blocks = list(self._kept)
        if self.duration.coast_down and self._tail:
            tail = np.concatenate(list(self._tail))
            tail_start = tail[0, COLUMN["t"]]
            mid = [d[d[:, COLUMN["t"]] < tail_start] for d in self._decimated]
            blocks += mid + [tail]
        if not blocks:
            return np.zeros((0, len(COLUMN)))
        return np.concatenate(blocks)

    # -- results -------------------------------------------------------------------------------
    def metrics(self, t_rel, history) -> tuple[dict, dict]:
        out = {}
        windows = {}
        kinds = np.frombuffer(self.event_kind, dtype=np.int8) if len(self.event_kind) else np.zeros(0, np.int8)
        cbs = np.frombuffer(self.event_cb, dtype=np.int8) if len(self.event_cb) else np.zeros(0, np.int8)
        times = np.frombuffer(self.event_t) if len(self.event_t) else np.zeros(0)
        for k, cb in enumerate(CB_NAMES):
            w = self.whirl[k].finish()
            windows[cb] = w
            s = summarise_windows(w)
            out[f"whirl_class_{cb}"] = s["class"]
            out[f"backward_whirl_s_{cb}"] = s["time_s"]["backward whirl"]
            out[f"forward_whirl_s_{cb}"] = s["time_s"]["forward whirl"]
            out[f"impacts_{cb}"] = int(np.count_nonzero((kinds == _KIND_CODE["contact"]) & (cbs == k)))
            for r, row in enumerate(ROWS):
                applies = not (r == 1 and self.catcher == "sdcb")
                for c, contact in enumerate(("inner", "outer")):
                    hz = self._contacts[row].inner_contact if c == 0 else self._contacts[row].outer_contact
                    out[f"max_contact_stress_{cb}_{row}_{contact}_GPa"] = (
                        float(hz.max_pressure(self.max_load[k, r, c])) * 1e-9 if applies else None)
            out[f"max_inner_race_temperature_{cb}_C"] = (float(self.max_temperature[k])
                                                         if math.isfinite(self.max_temperature[k]) else None)
            out[f"inner_race_temperature_rise_{cb}_K"] = max_temperature_rise(t_rel, history, cb)
        out["iso76_static_limit_GPa"] = ISO76_STATIC_LIMIT_BALL_PA * 1e-9
        out["t_until_hz_s"] = self.t_until
        assert tuple(out) == metric_keys(), tuple(out)
        events = {"t": times.copy(), "kind": kinds.copy(), "cb": cbs.copy(), "kinds": EVENT_KINDS}
        return out, {"windows": windows, "events": events}


def run_streamed_drop(params, catcher="ddcb", seed=0, duration: Duration = Duration(), rtol=None, method=None,
                      progress=None) -> StreamedDrop:
    """Levitate, cut at the lowest orbit point, drop for ``duration`` (module docstring).

    ``progress(fraction, t_after_cut)`` is called after every 0.01 s advance.
    """
    if duration.coast_down and not (0.0 < duration.until_hz < params.rotor.spin_speed / (2 * math.pi)):
        raise ValueError(f"coast_down.until_hz = {duration.until_hz!r} must lie below the spin speed "
                         f"{params.rotor.spin_speed / (2 * math.pi):g} Hz")
    plant, ctrl = prepare_levitated(params, catcher, seed, rtol, method)
    observer = DropObserver(params, catcher, duration)
    w0 = time.perf_counter()
    levitate(plant, ctrl, max(params.simulation.levitation - PRE_TRIGGER_S, 0.0))
    recorder = StreamingRecorder(1.0 / params.simulation.output_rate, plant.t, observer.add)
    levitate(plant, ctrl, PRE_TRIGGER_S, recorder)
    t_cut = cut_at_lowest_point(plant, ctrl, recorder)
    observer.t_cut = t_cut
    plant.events.clear()                    # only the drop's events are kept
    levitation_wall = time.perf_counter() - w0
    stats0 = plant.stats.copy()
    w1 = time.perf_counter()
    t_end = t_cut + duration.limit_s
    until_w = None if duration.until_hz is None else 2 * math.pi * duration.until_hz
    w_start = plant.y[L.SPIN_SPEED]
    while plant.t < t_end - 1e-12:
        plant.advance(min(plant.t + CHUNK_S, t_end), recorder)
        observer.drain_events(plant)
        observer.process()
        if progress is not None:
            frac = (plant.t - t_cut) / duration.limit_s
            if until_w is not None and w_start > until_w:
                frac = max(frac, (w_start - plant.y[L.SPIN_SPEED]) / (w_start - until_w))
            progress(min(frac, 1.0), plant.t - t_cut)
        if until_w is not None and plant.y[L.SPIN_SPEED] <= until_w:
            break
    observer.process()
    wall = time.perf_counter() - w1
    d = plant.stats - stats0
    truth = observer.history()
    t = truth[:, COLUMN["t"]].copy()
    result = DropResult(catcher, seed, t_cut, t, truth, [], wall, int(d[0]), int(d[1]), int(d[2]),
                        levitation_wall, plant.t, params)
    summary = summarise(result)
    metrics, extra = observer.metrics(t - t_cut, truth)
    return StreamedDrop(result, summary, metrics, extra["windows"], extra["events"], int(truth.shape[0]))

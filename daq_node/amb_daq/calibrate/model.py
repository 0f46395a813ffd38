"""The model side of a calibration: one drop of the plant, measured by the rig's instruments.

:func:`run_measured_drop` is the function a dask worker runs (:class:`amb_plant.campaign.engine.Engine`,
``function=``): the campaign's own task (:func:`amb_plant.campaign.task.run_task`, the drop with its
amb-drop summary row) and then the drop's truth rows through the DAQ's instrument models
(:class:`amb_daq.instruments.DaqFrontEnd`, the instruments the recording was made with), and the
figures taken from those channels by amb-analyze's analysis (:func:`amb_daq.calibrate.figures.daq_figures`).

A streamed drop keeps its rows from 5 ms before the cut; the IR thermometer (100 Hz readings) and
the stripe sensors (5 ms window) need a little history before the cut, as daq_node has from its
pre-trigger ring. :func:`with_levitated_history` gives it :data:`HISTORY_S` of levitation in
front: the first row held, its angles wound back at their speeds. That is the levitated state:
no contact, no heat, the rotor turning at constant speed and the races at rest.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from amb_plant.campaign.task import DropTask, canonical_hash, parameters_from_tree, run_task
from amb_plant.truth import COLUMN, TRUTH_COLUMNS

from ..bagread import RunData
from ..instruments import TEMPERATURE_NAMES, DaqFrontEnd
from ..params import load_instruments
from .figures import daq_figures, traces

#: levitated history put in front of a model drop (s): as daq_node's default pre-trigger
HISTORY_S = 0.05


@dataclass(frozen=True)
class MeasuredDropTask:
    """A campaign drop and the instruments that measure it (``instruments``: (key, YAML value)
    pairs of the ``daq:`` section). ``length_s``: after the cut, for the traces."""

    drop: DropTask
    instruments: tuple
    length_s: float

    @property
    def key(self) -> str:
        return "measured-" + canonical_hash({"drop": self.drop.key, "instruments": [list(i) for i in self.instruments]})

    @property
    def catcher(self) -> str:
        return self.drop.catcher

    @property
    def seed(self) -> int:
        return self.drop.seed

    @property
    def point(self) -> tuple:
        return self.drop.point


def with_levitated_history(truth: np.ndarray, history_s: float = HISTORY_S) -> np.ndarray:
    """``truth`` with ``history_s`` of the levitated state before its first row (module docstring),
    on the rows' own time step."""
    t = truth[:, COLUMN["t"]]
    dt = float(np.median(np.diff(t))) if t.size > 1 else 1e-5
    n = int(round(history_s / dt))
    if n <= 0:
        return truth
    back = dt * np.arange(n, 0, -1)
    head = np.repeat(truth[:1], n, axis=0)
    head[:, COLUMN["t"]] = t[0] - back
    for name in TRUTH_COLUMNS:
        if name.endswith("angle"):
            speed = truth[0, COLUMN[name[: -len("angle")] + "speed"]]
            head[:, COLUMN[name]] = truth[0, COLUMN[name]] - speed * back
    return np.vstack((head, truth))


def measured_run(truth: np.ndarray, t_cut: float, params, instruments, seed: int) -> RunData:
    """The DAQ channels of a model drop, as a :class:`RunData` like one read from a bag."""
    front = DaqFrontEnd(params, instruments, seed=seed)
    out = front.process(with_levitated_history(truth))
    run = RunData("", f"model seed {seed}", {
        "t_cut": repr(t_cut), "journal_radius_m": repr(params.rotor.journal_radius),
        "bore_radius_m": repr(params.contact.bore_radius), "sensor_offset_m": repr(params.rotor.sensor_offset),
        "cb_offset_m": repr(params.rotor.cb_offset)})
    run.speed_names = list(front.speed_names)
    run.speed_t = out.speed_times
    run.speed = out.speeds
    run.temperature = {name: (out.temperature_times, out.temperatures[:, i]) for i, name in enumerate(TEMPERATURE_NAMES)}
    run.displacement = out.displacement
    run.events = [{"t": t_cut, "kind": "power_cut", "cb": -1, "detail": "model"}]
    return run


def run_measured_drop(task: MeasuredDropTask) -> dict:
    """``{"row": the campaign row, "figures": {figure: value}, "traces": decimated DAQ traces}``."""
    out = run_task(replace(task.drop, save_history=True))
    history = out["history"]
    params = parameters_from_tree(task.drop.params_tree, task.drop.params_hash)
    instruments = load_instruments(overrides=dict(task.instruments))
    run = measured_run(history["truth"], float(history["t_cut"]), params, instruments, task.drop.seed)
    return {"row": out["row"], "figures": daq_figures(run), "traces": traces(run, task.length_s)}

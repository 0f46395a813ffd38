"""What a calibration is asked for, light to import: the figure names and a fitted key.

amb-calibrate checks its input with these before it imports the plant library (numba), dask,
scipy or rosbags (cli.py): bad input is refused in a fraction of a second, one line, exit 2,
before any work. figures.py and fit.py re-export them under their old names.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: figure name -> (key of amb_daq.metrics.instrument_metrics, label, unit, scale for display)
FIGURES = {
    "t_bi_s": ("inner_race_spin_up_s", "inner-race spin-up time t_bi", "s", 1.0),
    "t_bo_s": ("intermediate_race_spin_up_s", "intermediate-race spin-up time t_bo", "s", 1.0),
    "speed_ratio": ("intermediate_to_inner_speed_ratio", "intermediate/inner race speed ratio", "", 1.0),
    "temperature_rise_K": ("max_temperature_rise_K", "max inner-race temperature rise (IR)", "K", 1.0),
    "peak_journal_radius_m": ("peak_journal_radius_m", "peak journal radius at the CB (probes)", "um", 1e6),
}


@dataclass(frozen=True)
class FitKey:
    """One fitted parameter: a paper.yaml key and its search range [low, high] (file units)."""

    key: str
    low: float
    high: float

    def to_unit(self, v):
        return (np.asarray(v, dtype=float) - self.low) / (self.high - self.low)

    def from_unit(self, u):
        return self.low + np.asarray(u, dtype=float) * (self.high - self.low)

"""The inner-race spin-up time t_bi on constructed speed traces with closed-form answers.

Definition (amb_plant.metrics, one for truth and sensors): the first time from which the race's
surface speed R_b w_bi stays within 10 % of the journal's R_r w for 20 ms, both speeds averaged
over the stripe sensors' 5 ms window. The traces: a journal at constant speed, a race whose slip
s = 1 - R_b w_bi / (R_r w) falls linearly from 1 at the cut to 0 at 40 ms and then stays at 2 %.
"""
import math

import numpy as np
import pytest

from amb_daq import metrics as M
from amb_plant.metrics import inner_race_spinup_time, trailing_mean

RR, RB, W = 5.875e-3, 6.0e-3, 1200.0
DT = 1e-5


def _race_speed(t, slip):
    return (1.0 - slip) * RR * W / RB


def _ramp(t):
    return np.where(t < 0.04, 1.0 - t / 0.04, 0.02)


def test_a_transient_match_is_not_counted():
    """Speeds given as window means (window=0, as the stripe sensors give them). An impact makes
    the speeds match for 3 ms at 15 ms (slip 0, which a first entry into a band would take as
    t_bi); the ramp then enters the 10 % band at t = 0.9 x 0.04 = 36 ms and stays: t_bi = 36 ms."""
    t = np.arange(-0.005, 0.1, DT)
    slip = _ramp(t)
    slip[(t >= 0.015) & (t < 0.018)] = 0.0
    w_race = _race_speed(t, slip)
    t_bi = inner_race_spinup_time(t, np.full(t.size, W), w_race, RR, RB, window=0.0)
    assert t_bi == pytest.approx(0.036, abs=DT)


def test_leaving_the_band_before_the_hold_restarts_the_clock():
    """Inside the band from 36 ms, out (slip 20 %) for 2 ms at 50 ms, back in from 52 ms: the
    first stretch lasts 14 ms < 20 ms, so t_bi = 52 ms; a record ending at 70 ms cannot hold the
    second stretch for 20 ms (nan from amb_daq.metrics), one ending at 72 ms just can."""
    t = np.arange(-0.005, 0.1, DT)
    slip = _ramp(t)
    slip[(t >= 0.050) & (t < 0.052)] = 0.2
    w_race = _race_speed(t, slip)
    rotor = np.full(t.size, W)
    assert inner_race_spinup_time(t, rotor, w_race, RR, RB, window=0.0) == pytest.approx(0.052, abs=DT)
    for end, expected in ((0.070, math.nan), (0.072 + 2 * DT, 0.052)):
        keep = t <= end
        got = M.inner_race_spin_up_time(t[keep] + 1.0, rotor[keep], w_race[keep], 1.0, RR, RB, window=0.0)
        assert (math.isnan(got) and math.isnan(expected)) or got == pytest.approx(expected, abs=DT)


def test_truth_speeds_are_averaged_over_the_window_first():
    """Instantaneous speeds (the truth's): the 5 ms trailing mean of the linear ramp is the ramp
    2.5 ms late, so the mean slip reaches 10 % at 36 + 2.5 = 38.5 ms. A 1 ms impact at 20 ms that
    matches the speeds moves the mean slip by 1/5 of the ramp's 0.5 there: never near the band."""
    t = np.arange(-0.01, 0.12, DT)
    slip = _ramp(np.maximum(t, 0.0))
    slip[(t >= 0.020) & (t < 0.021)] = 0.0
    w_race = _race_speed(t, slip)
    rotor = np.full(t.size, W)
    assert inner_race_spinup_time(t, rotor, w_race, RR, RB) == pytest.approx(0.0385, abs=2 * DT)
    # with the whole impact in the window [16.5, 21.5] ms: the ramp's mean (its value at the centre,
    # 19 ms: 0.525) less 1/5 of the ramp's mean over the impact (0.4875 at 20.5 ms)
    mean = trailing_mean(t, w_race, 5e-3)
    i = np.searchsorted(t, 0.0215 - DT / 2)
    assert 1 - mean[i] * RB / (RR * W) == pytest.approx(0.525 - 0.2 * 0.4875, abs=1e-3)

"""What the paper reports (docs/model.md §10), from small ensembles, with bands set by the paper's values,
the ensemble's own spread and closed forms.

The stated model is not tuned to the paper's numbers (docs/results.md): where it differs, the
band says by how much it may, and the quantitative comparison is the ensemble report
(docs/REPORT.md). Seeds 0-3, 0.3 s after the cut. Measured today (DDCB / SDCB): peak contact force
285-344 / 450-453 N, t_bi 34.9-36.1 / 36.8-37.7 ms, t_bo 0.54-0.67 s and steady speed ratio
0.123-0.136 (fitted approach), end speed 198.96 / 198.92 Hz, rub heat 0.086-0.091 / 0.083-0.084 J.
"""
import math

import numpy as np
import pytest

from amb_plant.cli import run_ensemble

SEEDS = range(4)
PAPER_T_BI_S = (0.04, 0.06)          # experiment, simulation
PAPER_T_BO_S = (0.15, 0.2)
PAPER_SPEED_RATIO = 0.17
PAPER_FORCE_RATIO = (0.7, 0.8)       # DDCB / SDCB: "20-30 % lower"


@pytest.fixture(scope="module")
def runs():
    return {cb: run_ensemble(None, {}, cb, SEEDS, 0.3, progress=False) for cb in ("ddcb", "sdcb")}


def values(runs, cb, key):
    return np.array([r[key] for r in runs[cb]], dtype=float)


def med(runs, cb, key):
    return float(np.median(values(runs, cb, key)))


def test_ddcb_lowers_the_peak_contact_force(runs):
    """Paper: 20-30 % lower with the DDCB (softer support). The model gives ~37 % lower: the ratio
    must lie between the paper's upper end (0.8) and 0.5, in every seed pairing's median."""
    ratio = med(runs, "ddcb", "peak_contact_force_left_N") / med(runs, "sdcb", "peak_contact_force_left_N")
    assert 0.5 < ratio < PAPER_FORCE_RATIO[1]
    # the DDCB's highest single-seed peak stays below the SDCB's lowest
    assert values(runs, "ddcb", "peak_contact_force_left_N").max() < values(runs, "sdcb", "peak_contact_force_left_N").min()


def test_inner_race_reaches_the_journal_surface_speed_quickly(runs):
    """Paper: t_bi = 0.06 s (simulation), 0.04 s (experiment). The model's median lies within 30 %
    below the experiment's value and the held-band definition (metrics.py) is robust: the seeds
    agree to 10 % (they differ by < 4 % today; a first-entry definition spread them by 30 %)."""
    for cb in ("ddcb", "sdcb"):
        t = values(runs, cb, "t_inner_race_spinup_s")
        assert 0.7 * PAPER_T_BI_S[0] < np.median(t) < PAPER_T_BI_S[1]
        assert t.max() - t.min() < 0.1 * np.median(t)


def test_intermediate_race_spins_up_later_and_runs_at_a_fraction_of_the_inner_race(runs):
    """Paper: t_bo = 0.2 s (simulation), 0.15 s (experiment), then about 17 % of the inner-race
    speed. The stated model spins the 28 g intermediate race up more slowly: its J_bo and the
    Palmgren drags give a time constant of ~0.26 s (closed form, test_intermediate_race_approach),
    so t_bo = t0 + tau ln 20 ~ 0.7 s, 3-4x the paper's simulation - the band records that
    disagreement, it does not hide it (the old reading, 95 % of the last 0.1 s's mean, gave 0.23 s
    here only because these records are 0.3 s long). The steady ratio is the viscous torque
    balance's 0.142 (docs/results.md), below the paper's 0.17 but within a factor of two. From these 0.3 s
    records it is an extrapolation (they show ~70 % of the approach, and each seed's bouncing drives
    the race differently at first): the seeds' fits spread by ~10 % (0.123-0.136), all below the
    closed form, so the band is 15 % of the median. SDCB has no intermediate race."""
    t_bo = values(runs, "ddcb", "t_intermediate_race_spinup_s")
    assert 2.5 * PAPER_T_BO_S[1] < np.median(t_bo) < 5 * PAPER_T_BO_S[1]
    assert np.median(t_bo) > 4 * med(runs, "ddcb", "t_inner_race_spinup_s")
    ratio = values(runs, "ddcb", "intermediate_to_inner_speed_ratio")
    assert 0.5 * PAPER_SPEED_RATIO < np.median(ratio) < PAPER_SPEED_RATIO
    assert ratio.max() - ratio.min() < 0.15 * np.median(ratio)
    assert all(r["intermediate_to_inner_speed_ratio"] is None for r in runs["sdcb"])


def test_rub_heat_is_at_least_the_kinetic_energy_the_inner_race_gains(params, runs):
    """A body spun up by sliding friction from a driver dissipates at least the kinetic energy it
    gains (equality for a driver at constant speed and no other torque; the Palmgren drag and
    re-slips after each bounce add to it). With the race at the journal's surface speed,
    omega_bi = R_r omega / R_b, the rub heat into one CB (eq. 23: half of int H_r) must lie between
    1/2 and 1 x 1/2 J_bi omega_bi^2 (today 0.71-0.75 x)."""
    j_bi = params.cb.inner_race_polar_moi
    for cb in ("ddcb", "sdcb"):
        omega = 2 * math.pi * med(runs, cb, "rotor_speed_end_hz")
        kinetic = 0.5 * j_bi * (params.rotor.journal_radius * omega / params.contact.bore_radius) ** 2
        share = params.thermal.rub_heat_share_to_bearing
        heat = med(runs, cb, "rub_heat_left_J_0p2s")
        assert share * kinetic < heat < kinetic


def test_rotor_decelerates_by_friction_and_the_ddcb_takes_less_of_its_speed(runs):
    """After 0.3 s both rotors have lost speed (friction at the journal, eq. 10) but less than 1 %,
    and the DDCB, with its lower contact forces (so less friction, eq. 14), less than the SDCB."""
    d = values(runs, "ddcb", "rotor_speed_end_hz")
    s = values(runs, "sdcb", "rotor_speed_end_hz")
    assert np.all((198.0 < d) & (d < 200.0)) and np.all((198.0 < s) & (s < 200.0))
    assert np.median(d) > np.median(s)
    for cb in ("ddcb", "sdcb"):
        assert med(runs, cb, "bearing_heat_left_J_0p2s") > med(runs, cb, "rub_heat_left_J_0p2s") > 0.0

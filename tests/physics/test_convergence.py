"""Convergence: tightening the tolerance tenfold leaves the reported figures in place.

The drop is chaotic (docs/model.md §9), so single runs are compared through ensemble medians over
seeds: the smooth figures (spin-up times, speed ratio, heat energies, end speed) must move less
than 2 %, the chaotic ones (peak force, peak radius, orbit angular range) less than 10 %.
Both may also move by the statistical allowance below.

A median of four seeds is itself uncertain where the figure scatters from seed to seed: the
smooth figures may also move by up to two standard errors of the difference of the two medians
(standard error of a median 1.253 sigma / sqrt(n), sigma the seeds' spread). Measured on DDCB
seeds 0-3: the rub heat at 0.2 s scatters by sigma ~2 % at every tolerance and its median goes
0.0874 / 0.0858 / 0.0853 / 0.0872 J at rtol 1e-6 / 3e-7 / 1e-7 / 1e-8, i.e. it wanders by +-1.2 %
without a trend; the 2 % floor alone would fail it by chance (2.5 % between 1e-6 and 1e-7), while a
figure that really drifts with the tolerance still fails.
"""
import math

import numpy as np
import pytest

from amb_plant.cli import ensemble_statistics, run_ensemble

SEEDS = range(4)
SMOOTH = ("t_inner_race_spinup_s", "t_intermediate_race_spinup_s", "intermediate_to_inner_speed_ratio",
          "rub_heat_left_J_0p2s", "bearing_heat_left_J_0p2s", "rotor_speed_end_hz")
CHAOTIC = ("peak_contact_force_left_N", "peak_journal_radius_left_m", "orbit_angular_range_left_deg")


@pytest.fixture(scope="module")
def ensembles():
    return {rtol: run_ensemble(None, {}, "ddcb", SEEDS, 0.5, rtol=rtol, progress=False) for rtol in (1e-6, 1e-7)}


@pytest.fixture(scope="module")
def medians(ensembles):
    return {rtol: {k: v["median"] for k, v in ensemble_statistics(runs).items()} for rtol, runs in ensembles.items()}


def _median_standard_error(values):
    v = np.asarray(values, dtype=float)
    return 1.253 * float(np.std(v, ddof=1)) / math.sqrt(len(v))


@pytest.mark.parametrize("key", SMOOTH)
def test_smooth_figures_converge(ensembles, medians, key):
    a, b = medians[1e-6][key], medians[1e-7][key]
    se = math.hypot(*(_median_standard_error([r[key] for r in ensembles[rtol]]) for rtol in (1e-6, 1e-7)))
    allowed = max(0.02 * abs(a), 2.0 * se)
    assert abs(b - a) <= allowed, f"{key}: median {a:.6g} -> {b:.6g}, allowed {allowed:.3g} (2 SE = {2 * se:.3g})"


@pytest.mark.parametrize("key", CHAOTIC)
def test_chaotic_figures_converge_in_the_median(ensembles, medians, key):
    """10 %, or two standard errors of the difference of the medians: the peak contact force is
    bimodal over seeds (~285 N or ~344 N, depending on which impact is hardest), so a median of
    four jumps by ~12 % when one seed changes mode between two tolerances."""
    a, b = medians[1e-6][key], medians[1e-7][key]
    se = math.hypot(*(_median_standard_error([r[key] for r in ensembles[rtol]]) for rtol in (1e-6, 1e-7)))
    allowed = max(0.10 * abs(a), 2.0 * se)
    assert abs(b - a) <= allowed, f"{key}: median {a:.6g} -> {b:.6g}, allowed {allowed:.3g} (2 SE = {2 * se:.3g})"


def test_tighter_tolerance_costs_more_steps(medians):
    """The tolerance is really what limits the step (not only stability)."""
    assert medians[1e-7]["steps_accepted"] > 1.2 * medians[1e-6]["steps_accepted"]

"""Convergence: tightening the tolerance tenfold leaves the reported figures in place.

The drop is chaotic (MODEL.md 9), so single runs are compared through ensemble medians over
seeds: the smooth figures (spin-up times, speed ratio, heat energies, end speed) must move less
than 2 %, the chaotic ones (peak force, peak radius, orbit angular range) less than 10 %.
"""
import pytest

from amb_plant.cli import ensemble_statistics, run_ensemble

SEEDS = range(4)
SMOOTH = ("t_inner_race_spinup_s", "t_intermediate_race_spinup_s", "intermediate_to_inner_speed_ratio",
          "rub_heat_left_J_0p2s", "bearing_heat_left_J_0p2s", "rotor_speed_end_hz")
CHAOTIC = ("peak_contact_force_left_N", "peak_journal_radius_left_m", "orbit_angular_range_left_deg")


@pytest.fixture(scope="module")
def medians():
    out = {}
    for rtol in (1e-6, 1e-7):
        runs = run_ensemble(None, {}, "ddcb", SEEDS, 0.5, rtol=rtol, progress=False)
        out[rtol] = {k: v["median"] for k, v in ensemble_statistics(runs).items()}
    return out


@pytest.mark.parametrize("key", SMOOTH)
def test_smooth_figures_converge(medians, key):
    assert medians[1e-7][key] == pytest.approx(medians[1e-6][key], rel=0.02)


@pytest.mark.parametrize("key", CHAOTIC)
def test_chaotic_figures_converge_in_the_median(medians, key):
    assert medians[1e-7][key] == pytest.approx(medians[1e-6][key], rel=0.10)


def test_tighter_tolerance_costs_more_steps(medians):
    """The tolerance is really what limits the step (not only stability)."""
    assert medians[1e-7]["steps_accepted"] > 1.2 * medians[1e-6]["steps_accepted"]

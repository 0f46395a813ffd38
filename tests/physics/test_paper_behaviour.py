"""What the paper reports, qualitatively, from small ensembles (MODEL.md 10).

The stated model is not tuned to the paper's numbers; these tests pin the behaviour that the
DDCB design is about, with tolerances loose enough for the assumptions of MODEL.md 9 (the
quantitative comparison is the ensemble report, docs/REPORT.md).
"""
import pytest

from amb_plant.cli import ensemble_statistics, run_ensemble

SEEDS = range(4)


@pytest.fixture(scope="module")
def stats():
    return {cb: ensemble_statistics(run_ensemble(None, {}, cb, SEEDS, 0.3, progress=False))
            for cb in ("ddcb", "sdcb")}


def med(stats, cb, key):
    return stats[cb][key]["median"]


def test_ddcb_lowers_the_peak_contact_force(stats):
    """Paper: 20-30 % lower with the DDCB (softer support)."""
    assert med(stats, "ddcb", "peak_contact_force_left_N") < 0.9 * med(stats, "sdcb", "peak_contact_force_left_N")


def test_inner_race_reaches_the_journal_surface_speed_quickly(stats):
    """Paper: t_bi = 0.06 s (simulation), 0.04 s (experiment)."""
    for cb in ("ddcb", "sdcb"):
        assert 0.01 < med(stats, cb, "t_inner_race_spinup_s") < 0.1


def test_intermediate_race_runs_at_a_fraction_of_the_inner_race(stats):
    """Paper: about 17 % of the inner-race speed; SDCB has no intermediate race."""
    ratio = med(stats, "ddcb", "intermediate_to_inner_speed_ratio")
    assert 0.05 < ratio < 0.3
    assert "intermediate_to_inner_speed_ratio" not in stats["sdcb"]


def test_rotor_decelerates_and_heat_is_produced(stats):
    for cb in ("ddcb", "sdcb"):
        assert med(stats, cb, "rotor_speed_end_hz") < 200.0
        assert med(stats, cb, "rub_heat_left_J_0p2s") > 0.0
        assert med(stats, cb, "bearing_heat_left_J_0p2s") > 0.0

"""Issue 18 item 6: the restore test restores a rubbing rotor, not one in mid-air, reports the state
at power-on, and its grade is the worst of several cut phases (the bounce depends on the phase)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from amb_plant import load_parameters
from amb_plant.qualify import QualifyOptions, prepare_levitated, restore_test, run_loop


@pytest.fixture(scope="module")
def restored():
    params = load_parameters()
    options = QualifyOptions(restore_phases=3, rub_s=0.02, restore_s=0.05)
    plant, ctrl = prepare_levitated(params, options.catcher, options.seed)
    run_loop(plant, ctrl, int(round(options.levitate_s / ctrl.sample_time)))
    return params, options, restore_test(plant, ctrl, params, options), ctrl.sample_time


def test_the_power_comes_back_to_a_rotor_that_has_rubbed(restored):
    """Every phase: the rotor reached a catcher bearing (under gravity it falls the ~0.1 mm
    clearance in sqrt(2 c / g) = 4.5 ms; with its orbit and the unbalance, within 10 ms), rubbed
    for rub_s from that first contact, touched during it, a journal touches when the power comes
    back (the next impact after rub_s: a bouncing rotor is in flight between impacts), and the
    power-off time is fall + rub. Before the fix the power came back 10 ms after the cut with the journal in flight
    (82 um, no contact at all)."""
    params, options, tr, ts = restored
    c = params.radial_clearance
    fall = math.sqrt(2 * c / abs(params.gravity.gy or params.gravity.gx))
    assert len(tr.phases) == options.restore_phases
    for phase in tr.phases:
        st = phase["at_power_on"]
        assert st["first_contact_s"] is not None and 0.0 < st["first_contact_s"] < 2 * fall + 0.005, st
        assert options.rub_s - ts / 2 <= st["rub_s"] <= options.rub_s + 0.1   # then the next contact
        assert any(st["touching_at_power_on"].values()), st                   # in contact, not in flight
        assert st["power_off_s"] == pytest.approx(st["first_contact_s"] + st["rub_s"], abs=ts)
        assert 0.05 < st["contact_share_while_rubbing"] <= 1.0, st
        assert 0.9 < st["journal_radius_fraction_of_clearance"] < 1.2, st     # on (or pressed into) a race
        assert st["rotor_speed_hz"] < params.rotor.spin_speed / (2 * math.pi), "friction braked the rotor"


def test_the_reported_restore_is_the_worst_cut_phase(restored):
    """The grade does not hang on one bounce phase: it is the worst of the phases (an invariant
    over the run's own per-phase results): all lift off, and the reported settling time is their
    largest."""
    _, _, tr, _ = restored
    assert all(p["lifted_off"] for p in tr.phases), tr.phases
    assert tr.lifted
    assert tr.t_settle_s == max(p["t_settle_s"] for p in tr.phases)
    assert tr.as_json()["at_power_on"] == next(p["at_power_on"] for p in tr.phases
                                               if p["t_settle_s"] == tr.t_settle_s)
    phases = [p["phase_of_revolution"] for p in tr.phases]
    assert np.allclose(phases, [0, 1 / 3, 2 / 3])

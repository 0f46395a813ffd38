"""The contact mode agrees with the geometry on every row of real drops (eq. 11).

A row written as free must not have the journal inside the race (penetration > 0 with no contact
force), and a row in contact must not have it outside (penetration < 0 with a force). Before the
event functions were armed at 0 (integrate/stepper.py), a grazing separation left the journal
exactly on the boundary and a journal pressing straight back in raised no contact event: DDCB
seeds 1-3 had 528-1289 free rows inside the race, up to 356 nm deep (~160 N of missing force).

Tolerance: rows sit on the dense interpolant on which the events are located, and the located
root is bracketed to ~4 machine epsilons of t (~1e-15 s); at journal speeds below 1 m/s that is
below 1e-14 m of penetration. 1e-12 m (1 pm) is a margin of 100 over it and 5 orders of magnitude
below the defect.
"""
import numpy as np
import pytest

from amb_plant.scenario import run_drop
from amb_plant.truth import CB_NAMES, COLUMN

TOL_M = 1e-12


@pytest.mark.parametrize("catcher,seed", [("ddcb", 1), ("ddcb", 2), ("ddcb", 3), ("sdcb", 1), ("sdcb", 2)])
def test_no_free_row_inside_the_race_and_no_contact_row_outside(params, catcher, seed):
    run = run_drop(params, catcher, seed=seed, after_drop=0.5, output_rate=1e6)
    contacts = [e for e in run.events if e.kind == "contact"]
    assert len(contacts) >= 10, "the drop must actually touch down repeatedly"
    for side in CB_NAMES:
        mode = run.truth[:, COLUMN[f"{side}_contact_mode"]]
        pen = run.truth[:, COLUMN[f"{side}_penetration"]]
        force = run.truth[:, COLUMN[f"{side}_normal_force"]]
        free, touching = mode == 0, mode != 0
        assert free.any() and touching.any()
        inside = free & (pen > TOL_M)
        assert not inside.any(), (f"{catcher} seed {seed} {side}: {inside.sum()} free rows inside the race, "
                                  f"deepest {pen[inside].max():.3e} m")
        outside = touching & (pen < -TOL_M)
        assert not outside.any(), (f"{catcher} seed {seed} {side}: {outside.sum()} contact rows outside "
                                   f"the race, {pen[outside].min():.3e} m")
        # free rows carry no contact force; rows in contact carry eq. 11's force (never negative)
        assert np.all(force[free] == 0.0)
        assert np.all(force[touching] >= 0.0)

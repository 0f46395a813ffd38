"""The plant fails loudly: it says why and when, and keeps the last good state."""
import math

import numpy as np
import pytest

from amb_plant import Plant, PlantError, load_parameters
from amb_plant.model import layout as L


@pytest.fixture
def plant(params):
    p = Plant(params, "ddcb", seed=0)
    p.set_input(np.zeros(4), np.zeros(4))
    p.set_spin_speed(params.rotor.spin_speed)
    return p


def test_non_finite_state_stops_with_time_and_reason(plant):
    plant.advance(1e-3)
    y = plant.y.copy()
    y[L.cb_index(0, L.CB_INNER_VX)] = math.nan
    plant.set_state(y)
    with pytest.raises(PlantError) as err:
        plant.advance(2e-3)
    assert "non-finite" in str(err.value)
    assert err.value.t == pytest.approx(1e-3)
    assert plant.t == pytest.approx(1e-3)          # did not advance past the failure


def test_step_limit_is_reported(plant):
    plant.max_steps_per_call = 3
    with pytest.raises(PlantError) as err:
        plant.advance(1e-2)
    assert "step limit" in str(err.value) and err.value.t < 1e-2


@pytest.mark.parametrize("current, zeta", [
    ([0, 0, 0, math.inf], [1, 1, 1, 1]),
    ([0, 0, 0], [1, 1, 1, 1]),
    ([0, 0, 0, 0], [1, 1, math.nan, 1]),
])
def test_bad_inputs_are_refused_and_never_enter_the_state(plant, current, zeta):
    before = plant.u.copy()
    with pytest.raises(ValueError):
        plant.set_input(current, zeta)
    np.testing.assert_array_equal(plant.u, before)


def test_bad_tolerance_and_catcher_are_refused(params):
    with pytest.raises(ValueError, match=r"rtol = 0.5 is out of range: accepted \[1e-13, 1e-2\]"):
        Plant(params, "ddcb", rtol=0.5)
    with pytest.raises(ValueError, match="catcher = 'tdcb' is not accepted: choose ddcb or sdcb"):
        Plant(params, "tdcb")

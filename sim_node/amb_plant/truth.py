"""The simulation's truth as table rows: one layout shared by sim_node, daq_node and analysis.

A truth row is what an ideal instrument would read at one instant. ``TRUTH_COLUMNS`` names the
columns (SI; temperatures in degC); :func:`truth_rows` builds rows from states and outputs
(e.g. a :class:`~amb_plant.model.plant.Recorder`'s arrays) and :func:`truth_row` one row from
a plant. sim_node publishes batches of these rows (``/amb/truth/signals``,
Float64MultiArray, dim[0] = rows, dim[1] = columns, label = the names joined by ',').
"""
from __future__ import annotations

import numpy as np

from .model import layout as L

CB_NAMES = ("left", "right")

_ROTOR_COLUMNS = [
    "t",                    # s (sim time)
    # V: ideal probes from truth_rows; sim_node's truth/signals carry the probe model's output
    # (noise, bandwidth) that the controller saw, when the `probe:` section makes them non-ideal
    "probe_x1_voltage", "probe_y1_voltage", "probe_x2_voltage", "probe_y2_voltage",
    # rad, rad/s: theta_r, the direction of the unbalance; the barycentre is the geometric centre
    # (mean of the two journals) + e_r (cos theta_r, sin theta_r)
    "rotor_angle", "rotor_speed",
    "amb_force_x1", "amb_force_y1", "amb_force_x2", "amb_force_y2",               # N
]
_CB_COLUMNS = [
    "inner_race_angle", "inner_race_speed",          # rad, rad/s
    "intermediate_race_angle", "intermediate_race_speed",
    "journal_x", "journal_y",                        # m, journal (geometric) centre at the CB plane
    "normal_force", "friction_force",                # N (eq. 11, 14; friction > 0 brakes the rotor)
    "contact_force_x", "contact_force_y",            # N, on the journal (eq. 13)
    "penetration", "slip_velocity",                  # m, m/s
    "rub_power", "bearing_power",                    # W (eq. 22)
    "rub_heat", "bearing_heat",                      # J (eq. 23: E_r = 1/2 int H_r, E_b)
    "inner_race_temperature", "intermediate_race_temperature", "housing_temperature",  # degC
    "contact_mode",                                  # 0 free, +-1 slip, 2 stick
]
TRUTH_COLUMNS = tuple(_ROTOR_COLUMNS + [f"{cb}_{c}" for cb in CB_NAMES for c in _CB_COLUMNS])
COLUMN = {name: i for i, name in enumerate(TRUTH_COLUMNS)}


def truth_rows(params, t, y, aux, modes) -> np.ndarray:
    """Rows (n x len(TRUTH_COLUMNS)) from times t (n), states y (n x N_STATE), outputs aux
    (n x N_AUX) and contact modes (n x 2)."""
    t = np.atleast_1d(t)
    y = np.atleast_2d(y)
    aux = np.atleast_2d(aux)
    modes = np.atleast_2d(modes)
    out = np.empty((t.shape[0], len(TRUTH_COLUMNS)))
    ls = params.rotor.sensor_offset
    gain = params.probe.sensitivity
    offset = 0.5 * params.amb.air_gap
    ambient = params.thermal.ambient
    out[:, COLUMN["t"]] = t
    for j, (z, axis) in enumerate(((-ls, "x1"), (-ls, "y1"), (ls, "x2"), (ls, "y2"))):
        if axis[0] == "x":
            disp = y[:, L.X] + z * y[:, L.TILT_Y]
        else:
            disp = y[:, L.Y] - z * y[:, L.TILT_X]
        out[:, COLUMN[f"probe_{axis}_voltage"]] = (offset + disp) * gain
        out[:, COLUMN[f"amb_force_{axis}"]] = aux[:, L.AUX_AMB_FORCE + j]
    out[:, COLUMN["rotor_angle"]] = y[:, L.SPIN_ANGLE]
    out[:, COLUMN["rotor_speed"]] = y[:, L.SPIN_SPEED]
    for k, cb in enumerate(CB_NAMES):
        def col(name):
            return COLUMN[f"{cb}_{name}"]

        def st(off):
            return y[:, L.cb_index(k, off)]
        a = k * L.AUX_CB_SIZE
        out[:, col("inner_race_angle")] = st(L.CB_INNER_ANGLE)
        out[:, col("inner_race_speed")] = st(L.CB_INNER_SPEED)
        out[:, col("intermediate_race_angle")] = st(L.CB_MID_ANGLE)
        out[:, col("intermediate_race_speed")] = st(L.CB_MID_SPEED)
        out[:, col("journal_x")] = aux[:, a + L.AUX_JOURNAL_X]
        out[:, col("journal_y")] = aux[:, a + L.AUX_JOURNAL_Y]
        out[:, col("normal_force")] = aux[:, a + L.AUX_NORMAL_FORCE]
        out[:, col("friction_force")] = aux[:, a + L.AUX_FRICTION_FORCE]
        out[:, col("contact_force_x")] = aux[:, a + L.AUX_FORCE_X]
        out[:, col("contact_force_y")] = aux[:, a + L.AUX_FORCE_Y]
        out[:, col("penetration")] = aux[:, a + L.AUX_PENETRATION]
        out[:, col("slip_velocity")] = aux[:, a + L.AUX_SLIP_VELOCITY]
        out[:, col("rub_power")] = aux[:, a + L.AUX_RUB_POWER]
        out[:, col("bearing_power")] = aux[:, a + L.AUX_BEARING_POWER]
        out[:, col("rub_heat")] = st(L.CB_RUB_HEAT)
        out[:, col("bearing_heat")] = st(L.CB_BEARING_HEAT)
        out[:, col("inner_race_temperature")] = ambient + st(L.CB_TEMP_INNER)
        out[:, col("intermediate_race_temperature")] = ambient + st(L.CB_TEMP_MID)
        out[:, col("housing_temperature")] = ambient + st(L.CB_TEMP_HOUSING)
        out[:, col("contact_mode")] = modes[:, k]
    return out


def truth_row(plant) -> np.ndarray:
    """One row at the plant's current time."""
    return truth_rows(plant.params, np.array([plant.t]), plant.y[None, :], plant.outputs()[None, :],
                      plant.mode[None, :])[0]

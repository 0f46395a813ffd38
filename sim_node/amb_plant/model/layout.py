"""Memory layout of the compiled model: state vector, parameter vector, inputs, outputs.

The compiled right-hand side works on flat float64 arrays; this module is the only place that
says which entry is what. Module-level integers are compile-time constants for numba.

State y (SI): rotor block, then one block per catcher bearing (0 = left at z = -l_b,
1 = right at z = +l_b).

The rotor's (x, y) is its geometric centre (the spin axis, the centre of the journal and probe
surfaces) at the axial station of the mass centre, z = 0, not the barycentre: eq. 6 applies the
unbalance as a force m_r e_r w^2 (cos theta_r, sin theta_r) on it, which is the equation of motion
of the geometric centre (the paper calls its x "the barycenter"). The barycentre is at
(x + e_r cos theta_r, y + e_r sin theta_r); at 200 Hz its orbit leads this one by 41.2 deg.
"""
from __future__ import annotations

import numpy as np

# ---- rotor block ------------------------------------------------------------------------
X, Y, TILT_X, TILT_Y = 0, 1, 2, 3            # geometric centre at z = 0 (m, see above), tilts (rad)
VX, VY, TILT_RATE_X, TILT_RATE_Y = 4, 5, 6, 7
SPIN_ANGLE, SPIN_SPEED = 8, 9                # theta_r (rad), omega = d theta_r/dt (rad/s)
ROTOR_SIZE = 10

# ---- catcher-bearing block (offsets inside the block) -------------------------------------
CB_INNER_X, CB_INNER_Y, CB_INNER_VX, CB_INNER_VY = 0, 1, 2, 3     # inner race centre
CB_INNER_ANGLE, CB_INNER_SPEED = 4, 5                            # theta_bi, dtheta_bi/dt
CB_MID_X, CB_MID_Y, CB_MID_VX, CB_MID_VY = 6, 7, 8, 9             # intermediate race centre
CB_MID_ANGLE, CB_MID_SPEED = 10, 11                              # theta_bo, dtheta_bo/dt
CB_CAGE_INNER, CB_CAGE_OUTER = 12, 13        # cage angles of the inner / outer ball layers
CB_RUB_HEAT, CB_BEARING_HEAT = 14, 15        # E_r = 1/2 int H_r dt, E_b = int H_b dt (J), eq. 23
CB_TEMP_INNER, CB_TEMP_MID, CB_TEMP_HOUSING = 16, 17, 18   # rise above ambient (K)
CB_SIZE = 19
N_CB = 2
N_STATE = ROTOR_SIZE + N_CB * CB_SIZE


def cb_index(cb: int, offset: int) -> int:
    """Index in y of entry ``offset`` of catcher bearing ``cb`` (0 left, 1 right)."""
    return ROTOR_SIZE + cb * CB_SIZE + offset


# ---- inputs u (zero-order hold over an advance) -------------------------------------------
# control currents i_c of the four AMB axes x1, y1, x2, y2 (A), then their power switches zeta,
# then the disturbance forces F_d at the AMB planes (N, x1 y1 x2 y2; the excitation's injection
# point at the plant input, ISO 14839-3; zero unless an excitation drives them)
U_CURRENT = 0
U_ZETA = 4
U_FORCE = 8
N_INPUT = 12

# ---- contact modes (one per catcher bearing) ----------------------------------------------
MODE_FREE = 0          # no rotor-inner race contact
MODE_SLIP_POS = 1      # slipping, slip velocity > 0 (journal surface faster than the race)
MODE_SLIP_NEG = -1     # slipping, slip velocity < 0
MODE_STICK = 2         # rolling without slip (eq. 15), friction from the constraint

# ---- parameter vector p -------------------------------------------------------------------
_P_NAMES = (
    "rotor_mass", "rotor_transverse_moi", "rotor_polar_moi", "unbalance_eccentricity",
    "journal_radius", "amb_offset", "cb_offset", "gravity_x", "gravity_y",
    "amb_k_x", "amb_k_i",
    # magnet force law: 0 linear (eq. 2), 1 the differential pair (amb_plant.elements.amb)
    "amb_nonlinear", "amb_pair_constant", "amb_bias_current", "amb_air_gap", "amb_saturation_flux",
    "amb_flux_per_ampere_turn", "amb_saturation_knee_exponent",
    "contact_stiffness", "contact_damping_factor", "bore_radius", "radial_clearance",
    "mu_dynamic", "mu_static", "stick_relaxation_time",
    "inner_race_mass", "inner_race_moi", "mid_race_mass", "mid_race_moi",
    # inner ball layer (61801 pair)
    "ib_count", "ib_balls", "ib_ball_diameter", "ib_pitch_diameter", "ib_ball_mass", "ib_clearance",
    "ib_damping", "ib_static_load_rating", "ib_k_inner", "ib_k_outer", "ib_k_series",
    "ib_compliance_inner", "ib_compliance_outer",
    "ib_f1", "ib_f0", "ib_viscosity_cst",
    # outer ball layer (61805)
    "ob_count", "ob_balls", "ob_ball_diameter", "ob_pitch_diameter", "ob_ball_mass", "ob_clearance",
    "ob_damping", "ob_static_load_rating", "ob_k_inner", "ob_k_outer", "ob_k_series",
    "ob_compliance_inner", "ob_compliance_outer",
    "ob_f1", "ob_f0", "ob_viscosity_cst",
    "drag_regularisation_speed", "palmgren_load_is_ball_load",
    # thermal network
    "heat_capacity_inner", "heat_capacity_mid", "heat_capacity_housing",
    "conductance_inner", "conductance_outer", "conductance_ambient",
    "rub_share", "drag_share_inner",
    # variant switches
    "single_decker",          # 1: SDCB (intermediate race fixed to the housing), 0: DDCB
    # reciprocals of the entries above, derived when packing (the compiled model multiplies)
    "inv_rotor_mass", "inv_rotor_transverse_moi", "inv_rotor_polar_moi",
    "inv_inner_race_mass", "inv_inner_race_moi", "inv_mid_race_mass", "inv_mid_race_moi",
    "inv_drag_regularisation_speed", "inv_heat_capacity_inner", "inv_heat_capacity_mid",
    "inv_heat_capacity_housing",
)
P = type("P", (), {name: i for i, name in enumerate(_P_NAMES)})
globals().update({"P_" + name.upper(): i for i, name in enumerate(_P_NAMES)})
#: Ball directions of each row in the cage frame, cos(2 pi j / Z) then sin(2 pi j / Z) for
#: j < Z, each block MAX_BALLS long (the accepted range of ``balls`` in the YAML ends there).
#: With them every ball's direction is one independent rotation by the cage angle.
MAX_BALLS = 200
P_IB_DIRECTIONS = len(_P_NAMES)
P_OB_DIRECTIONS = P_IB_DIRECTIONS + 2 * MAX_BALLS
N_PARAM = P_OB_DIRECTIONS + 2 * MAX_BALLS

# ---- auxiliary outputs per catcher bearing (computed with the derivative) -----------------
AUX_NORMAL_FORCE = 0        # F_n (N), eq. 11
AUX_FRICTION_FORCE = 1      # F_t (N), signed: > 0 decelerates the rotor spin
AUX_PENETRATION = 2         # delta (m), eq. 11 (negative: gap)
AUX_SLIP_VELOCITY = 3       # journal surface minus race surface, tangential (m/s)
AUX_FORCE_X = 4             # contact force on the journal, housing frame (N), eq. 13
AUX_FORCE_Y = 5
AUX_RUB_POWER = 6           # H_r (W), eq. 22
AUX_BEARING_POWER = 7       # H_b (W), eq. 22
AUX_TORQUE_INNER = 8        # Palmgren T_i per inner bearing (N m), eq. 21
AUX_TORQUE_OUTER = 9        # Palmgren T_o (N m), eq. 21
AUX_LOADED_INNER = 10       # loaded balls in one inner bearing
AUX_LOADED_OUTER = 11       # loaded balls in the outer bearing
AUX_MAX_BALL_LOAD_INNER = 12    # N
AUX_MAX_BALL_LOAD_OUTER = 13    # N
AUX_STICK_FORCE = 14        # friction needed to hold stick (N), valid in MODE_STICK
AUX_JOURNAL_X = 15          # journal centre at the CB plane (m), housing frame
AUX_JOURNAL_Y = 16
AUX_CB_SIZE = 17
AUX_AMB_FORCE = 2 * AUX_CB_SIZE     # 4 AMB forces x1, y1, x2, y2 (N), then end
N_AUX = AUX_AMB_FORCE + 4

# ---- event functions: two per catcher bearing ---------------------------------------------
N_EVENT = 2 * N_CB
EVENT_CONTACT = 0      # offset: contact onset (free) / separation (in contact)
EVENT_FRICTION = 1     # offset: slip velocity reversal (slip) / stick limit (stick)


def empty_state() -> np.ndarray:
    return np.zeros(N_STATE)

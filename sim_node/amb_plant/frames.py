"""The frames the truth topics name, placed by the paper's geometry (docs/model.md §2; no rclpy).

All frames are fixed to the housing (``amb_housing``): x, y the AMB axes (gravity acts along
-(g_x, g_y), 45 deg between -x and -y), z the bearing axis, origin on it at the rotor's mass-centre
plane, from the left catcher bearing (z = -l_b) to the right one (z = +l_b).

* ``amb_rotor`` - the rotor's nominal frame (centred, not tilted), the frame of
  truth/joint_states: it coincides with the housing frame; the rotor's small displacement and tilt
  (microns, microradians) are data (truth/signals), not a transform;
* ``cb_left`` / ``cb_right`` - the catcher-bearing planes at z = -l_b / +l_b (Table 2, l_b =
  0.163 m), axes parallel to the housing's: the frames of truth/contact_* (the force on the
  journal in housing x, y) and truth/journal_* (the journal centre in the CB plane).
"""
from __future__ import annotations

HOUSING_FRAME = "amb_housing"
ROTOR_FRAME = "amb_rotor"
CB_FRAMES = ("cb_left", "cb_right")


def static_frames(params) -> list[tuple[str, str, tuple[float, float, float]]]:
    """[(parent, child, translation (x, y, z) in m)] of every static frame; rotations are identity."""
    lb = params.rotor.cb_offset
    return [(HOUSING_FRAME, ROTOR_FRAME, (0.0, 0.0, 0.0)),
            (HOUSING_FRAME, CB_FRAMES[0], (0.0, 0.0, -lb)),
            (HOUSING_FRAME, CB_FRAMES[1], (0.0, 0.0, lb))]

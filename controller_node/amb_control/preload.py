"""The control current that carries the rotor's weight: the PID integrator's pre-load.

Each AMB carries half the weight at the centred position (eq. 2 with x = 0), so per axis
k_i i_c = m_r g / 2, with k_i the current gain of eq. 2 (``amb_params.magnet``).
"""
from __future__ import annotations

import numpy as np

from amb_params.magnet import current_gain


def static_control_current(params) -> np.ndarray:
    """Control currents (A, x1 y1 x2 y2) that carry the rotor's weight at the centred position.

    Each AMB carries half the weight: k_i i_c = m_r g / 2 per axis (eq. 2 with x = 0).
    """
    ki = current_gain(params.amb)
    m = params.rotor.mass
    gx, gy = params.gravity.gx, params.gravity.gy
    return np.array([m * gx / 2, m * gy / 2, m * gx / 2, m * gy / 2]) / ki

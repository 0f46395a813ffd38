"""The linearised AMB gains of eq. 2, the one definition the plant and the controller share.

Per axis, at the AMB plane, the biased differential magnet gives F = k_x x + k_i i_c with

    k_x = mu0 A N^2 I0^2 / x0^3    (N/m, the negative stiffness of the biased magnet)
    k_i = mu0 A N^2 I0   / x0^2    (N/A, the current gain)

The plant's magnet (``amb_plant.elements.amb.MagneticBearing``) applies them; the controller
needs k_i for the current that carries the rotor's weight (``amb_control.static_control_current``).
``amb`` is anything with ``mu0`` (H/m), ``pole_area`` A (m^2), ``turns`` N, ``air_gap`` x0 (m) and
``bias_current`` I0 (A) in SI: the ``amb`` section of :class:`amb_params.Parameters` or a magnet.
"""
from __future__ import annotations


def displacement_stiffness(amb) -> float:
    """k_x = mu0 A N^2 I0^2 / x0^3 (N/m), eq. 2."""
    return amb.mu0 * amb.pole_area * amb.turns ** 2 * amb.bias_current ** 2 / amb.air_gap ** 3


def current_gain(amb) -> float:
    """k_i = mu0 A N^2 I0 / x0^2 (N/A), eq. 2."""
    return amb.mu0 * amb.pole_area * amb.turns ** 2 * amb.bias_current / amb.air_gap ** 2

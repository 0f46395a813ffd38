"""Radial active magnetic bearing: linearised force law and equivalent stiffness (eqs. 1-5).

Per axis, at the AMB plane (eq. 2):  F = k_x x + k_i i_c  with

    k_x = mu0 A N^2 I0^2 / x0^3    (N/m, negative stiffness of the biased magnet)
    k_i = mu0 A N^2 I0   / x0^2    (N/A, current gain)

The controller of eq. 1 closes the loop, i_c = -G_s G_a G_c(s) x (= -8000 x G_c with the paper's
gains), G_c(s) = Kp + Ki/s + Kd s / (1 + tau_d s). Eq. 4, with the sign chosen so that k > 0 is
restoring (the paper's print has it inverted):

    k(w) = G_s G_a k_i Re G_c(jw) - k_x,     c(w) = G_s G_a k_i Im G_c(jw) / w,

and the dynamic stiffness of eq. 5 is k_d = sqrt(k^2 + (c w)^2).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from amb_params.magnet import current_gain, displacement_stiffness


@dataclass(frozen=True)
class MagneticBearing:
    """One radial AMB axis (SI): ``pole_area`` A (m^2), ``turns`` N, ``mu0`` (H/m),
    ``air_gap`` x0 (m), ``bias_current`` I0 (A)."""

    pole_area: float
    turns: int
    mu0: float
    air_gap: float
    bias_current: float

    @classmethod
    def from_params(cls, params) -> "MagneticBearing":
        a = params.amb
        return cls(a.pole_area, a.turns, a.mu0, a.air_gap, a.bias_current)

    @property
    def k_x(self) -> float:
        """Displacement (negative) stiffness k_x = mu0 A N^2 I0^2 / x0^3 (N/m), eq. 2."""
        return displacement_stiffness(self)

    @property
    def k_i(self) -> float:
        """Current stiffness k_i = mu0 A N^2 I0 / x0^2 (N/A), eq. 2."""
        return current_gain(self)

    @property
    def bias_flux_density(self) -> float:
        """B0 = mu0 N I0 / (2 x0) (T) of a magnet with two air gaps in series."""
        return self.mu0 * self.turns * self.bias_current / (2.0 * self.air_gap)

    def force(self, displacement: float, control_current: float) -> float:
        """F = k_x x + k_i i_c (N) at the AMB plane, eq. 2 (destabilising for i_c = 0)."""
        return self.k_x * displacement + self.k_i * control_current


def pid_frequency_response(controller, omega):
    """G_c(jw) of the continuous PID with filtered derivative (eq. 3), complex array.

    ``controller`` holds ``kp``, ``ki`` (1/s), ``kd`` (s), ``tau_d`` (s): a parameter section.
    """
    s = 1j * np.asarray(omega, dtype=float)
    return controller.kp + controller.ki / s + controller.kd * s / (1.0 + controller.tau_d * s)


def equivalent_stiffness_damping(params, omega):
    """Eq. 4: equivalent stiffness k (N/m, restoring > 0) and damping c (N s/m) of one axis.

    The loop gain is G_s G_a k_i (8000 k_i with the paper's G_s = 20 kV/m and G_a = 0.4 A/V).
    """
    omega = np.asarray(omega, dtype=float)
    magnet = MagneticBearing.from_params(params)
    loop = params.probe.sensitivity * params.controller.amplifier_gain * magnet.k_i
    g = pid_frequency_response(params.controller, omega)
    return loop * g.real - magnet.k_x, loop * g.imag / omega


def dynamic_stiffness(params, omega):
    """Eq. 5: k_d = sqrt(k^2 + (c w)^2) (N/m)."""
    k, c = equivalent_stiffness_damping(params, omega)
    return np.hypot(k, c * np.asarray(omega, dtype=float))

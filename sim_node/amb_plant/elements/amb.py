"""Radial active magnetic bearing: force laws, coil amplifier and equivalent stiffness (eqs. 1-5).

Per axis, at the AMB plane, the paper's linearised law (eq. 2):  F = k_x x + k_i i_c  with

    k_x = mu0 A N^2 I0^2 / x0^3    (N/m, negative stiffness of the biased magnet)
    k_i = mu0 A N^2 I0   / x0^2    (N/A, current gain)

``amb.force_model: nonlinear`` replaces it by the differential pair it linearises: two opposed
electromagnets with coil currents I0 + i and I0 - i and air gaps x0 - x and x0 + x,

    F = k [ (I0 + i)^2 / (x0 - x)^2 - (I0 - i)^2 / (x0 + x)^2 ],    k = mu0 A N^2 / 4,

whose derivatives at x = 0, i = 0 are k_x and k_i exactly (dF/dx = 4 k I0^2/x0^3, dF/di =
4 k I0/x0^2). Each magnet's force is A B^2 / mu0 with the gap flux density B = mu0 N I / (2 g)
(two gaps in series); with ``saturation_flux_density_T`` B_s > 0 the iron saturates with a knee,
B -> B / (1 + (B/B_s)^n)^(1/n), n = ``saturation_knee_exponent`` (>= 6): linear below the knee (so
the operating-point gains stay eq. 2's), flat at B_s above it. A coil current cannot reverse (unidirectional amplifier): I0 +- i >= 0.
The coils' inductance follows from the same geometry, L(g) = mu0 N^2 A / (2 g), and with
``amplifier_voltage_limit_V`` the current follows the command at most as fast as
L di/dt = V_max - R I allows (:class:`CoilAmplifier`).

The controller of eq. 1 closes the loop, i_c = -G_s G_a G_c(s) x (= -8000 x G_c with the paper's
gains), G_c(s) = Kp + Ki/s + Kd s / (1 + tau_d s). Eq. 4, with the sign chosen so that k > 0 is
restoring (the paper's print has it inverted):

    k(w) = G_s G_a k_i Re G_c(jw) - k_x,     c(w) = G_s G_a k_i Im G_c(jw) / w,

and the dynamic stiffness of eq. 5 is k_d = sqrt(k^2 + (c w)^2).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from amb_params.magnet import current_gain, displacement_stiffness


@njit(cache=True, error_model="numpy")
def pair_force(displacement, control_current, bias_current, air_gap, pair_constant, saturation_flux,
               flux_per_ampere_turn, knee_exponent=8.0):
    """Force (N) of the differential magnet pair on the rotor at ``displacement`` x (m) from centre.

    F = k [(I0 + i)^2 / (x0 - x)^2 - (I0 - i)^2 / (x0 + x)^2] with k = ``pair_constant``
    (mu0 A N^2 / 4), I0 = ``bias_current``, x0 = ``air_gap``; coil currents clipped at >= 0;
    ``saturation_flux`` B_s (T) > 0 scales each magnet's force by q^2, q = (1 + (B/B_s)^n)^(-1/n)
    (n = ``knee_exponent``), with B = ``flux_per_ampere_turn`` (mu0 N / 2, T m / A) I / g. Gaps are kept >= 1e-3 x0 (the
    catcher bearings stop the rotor long before).
    """
    g_min = 1e-3 * air_gap
    g_pos = air_gap - displacement
    g_neg = air_gap + displacement
    if g_pos < g_min:
        g_pos = g_min
    if g_neg < g_min:
        g_neg = g_min
    i_pos = bias_current + control_current
    i_neg = bias_current - control_current
    if i_pos < 0.0:
        i_pos = 0.0
    if i_neg < 0.0:
        i_neg = 0.0
    r_pos = i_pos / g_pos
    r_neg = i_neg / g_neg
    f_pos = pair_constant * r_pos * r_pos
    f_neg = pair_constant * r_neg * r_neg
    if saturation_flux > 0.0:
        b = flux_per_ampere_turn * r_pos / saturation_flux
        q = (1.0 + b ** knee_exponent) ** (-1.0 / knee_exponent)
        f_pos *= q * q
        b = flux_per_ampere_turn * r_neg / saturation_flux
        q = (1.0 + b ** knee_exponent) ** (-1.0 / knee_exponent)
        f_neg *= q * q
    return f_pos - f_neg


@dataclass(frozen=True)
class MagneticBearing:
    """One radial AMB axis (SI): ``pole_area`` A (m^2), ``turns`` N, ``mu0`` (H/m),
    ``air_gap`` x0 (m), ``bias_current`` I0 (A); ``force_model`` linear | nonlinear,
    ``saturation_flux_density`` B_s (T, 0 = none), ``voltage_limit`` (V, 0 = ideal current source)
    and ``coil_resistance`` (ohm) of the amplifier and coils."""

    pole_area: float
    turns: int
    mu0: float
    air_gap: float
    bias_current: float
    force_model: str = "linear"
    saturation_flux_density: float = 0.0
    voltage_limit: float = 0.0
    coil_resistance: float = 0.0
    saturation_knee_exponent: float = 8.0

    @classmethod
    def from_params(cls, params) -> "MagneticBearing":
        a = params.amb
        return cls(a.pole_area, a.turns, a.mu0, a.air_gap, a.bias_current, a.force_model,
                   a.saturation_flux_density, a.amplifier_voltage_limit, a.coil_resistance,
                   a.saturation_knee_exponent)

    @property
    def pair_constant(self) -> float:
        """k = mu0 A N^2 / 4 (N m^2 / A^2) of the differential pair."""
        return self.mu0 * self.pole_area * self.turns ** 2 / 4.0

    @property
    def flux_per_ampere_turn(self) -> float:
        """mu0 N / 2 (T m / A): B = this x I / g in a magnet with two gaps g in series."""
        return self.mu0 * self.turns / 2.0

    def inductance(self, gap: float) -> float:
        """Coil inductance L = mu0 N^2 A / (2 g) (H) of one magnet at air gap g (m)."""
        return self.mu0 * self.turns ** 2 * self.pole_area / (2.0 * gap)

    def nonlinear_force(self, displacement, control_current) -> float:
        """The differential pair's force (N), :func:`pair_force`, whatever ``force_model`` says."""
        return pair_force(float(displacement), float(control_current), self.bias_current, self.air_gap,
                          self.pair_constant, self.saturation_flux_density, self.flux_per_ampere_turn,
                          self.saturation_knee_exponent)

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
        """Force at the AMB plane (N): eq. 2, F = k_x x + k_i i_c, or the pair's with force_model nonlinear."""
        if self.force_model == "nonlinear":
            return self.nonlinear_force(displacement, control_current)
        return self.k_x * displacement + self.k_i * control_current


class CoilAmplifier:
    """The current the coils carry when the amplifier's voltage is limited (four axes).

    Each sample the commanded control current i_cmd is held for ``sample_time`` Ts. An ideal
    current amplifier (``voltage_limit`` 0) delivers it at once. With V_max > 0 the coil currents
    I0 +- i move at most at the rate the supply allows, |dI/dt| <= (V_max - R I) / L(g), L(g) from
    the geometry at the magnet's present gap g = x0 -+ x (the stiffer of the two coils of an
    axis sets the pace; the back-EMF of the moving rotor is neglected): the current ramps toward
    i_cmd and the plant holds the ramp's mean over the sample (the same impulse to first order in
    the step), the ramp's end is where the next sample starts.

    Power off (the axis' amplifier switch zeta = 0, the relay's cut): the supply is gone, the
    coils follow no command and their current decays freely, L di/dt = -R i, by exp(-Ts / tau)
    per sample, tau = L(x0) / R (ASSUMPTION: the inductance at the nominal gap; where the rotor
    sits during the cut is neglected, like the back-EMF). When the power returns the current
    ramps from what is left (about 0 after a few tau) at the rate above: the same in every
    placement (amb-qualify's restore, sim_node's embedded and external placements).
    """

    def __init__(self, magnet: MagneticBearing, sample_time: float):
        self.magnet = magnet
        self.sample_time = float(sample_time)
        self.current = np.zeros(4)          # coil control currents i at the sample instant (A)
        self.active = magnet.voltage_limit > 0.0

    def reset(self, current) -> None:
        self.current = np.array(current, dtype=float)

    @property
    def decay_time_constant(self) -> float:
        """tau = L(x0) / R (s) of a coil current with the power off (inf without resistance)."""
        m = self.magnet
        return m.inductance(m.air_gap) / m.coil_resistance if m.coil_resistance > 0 else math.inf

    def drive(self, command, magnet_displacement, powered=None) -> np.ndarray:
        """Currents to hold over the next sample for commands ``command`` (A) at gaps from
        ``magnet_displacement`` (m at the AMB planes, x1 y1 x2 y2); ``powered``: the four
        amplifier switches zeta (1 on, 0 off; None = all on): an axis switched off decays."""
        command = np.asarray(command, dtype=float)
        if not self.active:
            self.current = command.copy()
            return command
        m = self.magnet
        ts = self.sample_time
        held = np.empty(4)
        tau = self.decay_time_constant
        for j in range(4):
            i0 = self.current[j]
            if powered is not None and powered[j] == 0.0:
                # no supply: L di/dt = -R i over the sample; hold the exponential's mean
                if math.isinf(tau):
                    end, mean = i0, i0
                else:
                    end = i0 * math.exp(-ts / tau)
                    mean = (i0 - end) * tau / ts
                self.current[j] = end
                held[j] = mean
                continue
            x = float(magnet_displacement[j])
            step = command[j] - i0
            # the coil whose current rises needs V_max - R I of headroom; the falling one is driven
            # down by -V_max - R I: the slower of the two sets the rate
            up, down = (m.bias_current + i0, m.bias_current - i0) if step > 0 else (m.bias_current - i0,
                                                                                     m.bias_current + i0)
            g_up = m.air_gap - x if step > 0 else m.air_gap + x
            g_down = m.air_gap + x if step > 0 else m.air_gap - x
            rate_up = max(m.voltage_limit - m.coil_resistance * up, 0.0) / m.inductance(max(g_up, 1e-3 * m.air_gap))
            rate_down = (m.voltage_limit + m.coil_resistance * max(down, 0.0)) / m.inductance(
                max(g_down, 1e-3 * m.air_gap))
            rate = min(rate_up, rate_down)
            reach = abs(step)
            if rate * ts >= reach:
                tau = reach / rate if rate > 0 else 0.0       # time to reach the command
                end = command[j]
                mean = end - step * tau / (2.0 * ts)
            else:
                end = i0 + math.copysign(rate * ts, step)
                mean = 0.5 * (i0 + end)
            self.current[j] = end
            held[j] = mean
        return held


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

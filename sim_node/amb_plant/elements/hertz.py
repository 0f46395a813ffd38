"""Hertz point contact of a ball in a deep-groove race (Hamrock-Brewe closed forms).

The paper (eq. 18) writes the ball-race contacts as Q = k * delta^1.5 but does not give k; it
refers to Harris (Ref. [18]). We compute k from Table 2 with the simplified elliptical-contact
formulas of Hamrock and Brewe (1983), also in Harris & Kotzalas, *Rolling Bearing Analysis*,
ch. 6:

    1/R_x = 2/D + 2/(d_p - D)      (inner race contact)
    1/R_x = 2/D - 2/(d_p + D)      (outer race contact)
    1/R_y = 2/D - 1/(f*D)          (groove of conformity f = r_groove / D)
    1/R   = 1/R_x + 1/R_y
    kappa = 1.0339 (R_y/R_x)^0.636          ellipticity
    Ecal  = 1.0003 + 0.5968 R_x/R_y         elliptic integral of the 2nd kind
    Fcal  = 1.5277 + 0.6023 ln(R_y/R_x)     elliptic integral of the 1st kind
    E'    = 2 / [(1 - nu_a^2)/E_a + (1 - nu_b^2)/E_b]
    delta = Fcal * [ 9/(2 Ecal R) * (Q/(pi kappa E'))^2 ]^(1/3)

Inverting the last line gives Q = k delta^1.5 with

    k = pi kappa E' sqrt(2 Ecal R / 9) * Fcal^(-3/2)     (N/m^1.5).

Contact ellipse and stress (same reference): semi-axes transverse to rolling (a, along y) and
in the rolling direction (b, along x), and the maximum (central) Hertz pressure

    a = (6 kappa^2 Ecal Q R / (pi E'))^(1/3),   b = (6 Ecal Q R / (pi kappa E'))^(1/3)
    p_max = 3 Q / (2 pi a b)

ISO 76 (static load rating) puts the permissible static contact stress of ball bearings at
4.2 GPa (4.6 GPa self-aligning ball, 4.0 GPa roller bearings): :data:`ISO76_STATIC_LIMIT_BALL_PA`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

#: ISO 76 permissible static Hertz contact stress for (non-self-aligning) ball bearings (Pa): the
#: stress at the centre of the most heavily loaded ball-race contact under the static load
#: rating C_0 (a permanent deformation of ~1e-4 ball diameters).
ISO76_STATIC_LIMIT_BALL_PA = 4.2e9


def effective_modulus(e_a: float, nu_a: float, e_b: float, nu_b: float) -> float:
    """E' = 2 / [(1-nu_a^2)/E_a + (1-nu_b^2)/E_b] (Pa), Hamrock-Brewe's convention."""
    return 2.0 / ((1.0 - nu_a ** 2) / e_a + (1.0 - nu_b ** 2) / e_b)


@dataclass(frozen=True)
class HertzContact:
    """One ball-race point contact.

    Attributes (SI): curvature radii ``r_x``, ``r_y`` and their combination ``r_eff`` (m);
    ``kappa`` (ellipticity), ``e_cal`` and ``f_cal`` (elliptic integrals); ``e_prime`` (Pa);
    ``k`` the load-deflection constant of Q = k delta^1.5 (N/m^1.5).
    """

    r_x: float
    r_y: float
    r_eff: float
    kappa: float
    e_cal: float
    f_cal: float
    e_prime: float
    k: float

    def deflection(self, load: float) -> float:
        """Contact approach delta (m) under load Q (N), Hamrock-Brewe."""
        return self.f_cal * (9.0 / (2.0 * self.e_cal * self.r_eff)
                             * (load / (math.pi * self.kappa * self.e_prime)) ** 2) ** (1.0 / 3.0)

    def load(self, deflection: float) -> float:
        """Q = k delta^1.5 (N) for an approach delta (m); zero for delta <= 0."""
        return self.k * deflection ** 1.5 if deflection > 0.0 else 0.0

    def semi_axes(self, load):
        """Contact-ellipse semi-axes (a transverse, b along rolling) (m) under load Q (N).

        Hamrock-Brewe: a = (6 kappa^2 Ecal Q R / (pi E'))^(1/3), b = a / kappa. ``load`` may be a
        number or a numpy array (elementwise); zero load gives zero axes.
        """
        cube = 6.0 * self.e_cal * load * self.r_eff / (math.pi * self.e_prime)
        a = (self.kappa ** 2 * cube) ** (1.0 / 3.0)
        return a, a / self.kappa

    def max_pressure(self, load):
        """Maximum Hertz contact pressure p_max = 3 Q / (2 pi a b) (Pa) under load Q (N).

        Equals (3 Q / (2 pi)) (pi E' / (6 Ecal R))^(2/3) / (kappa^(1/3) Q^(2/3)): written in this
        closed form it is finite (zero) at zero load and works elementwise on numpy arrays.
        """
        scale = (math.pi * self.e_prime / (6.0 * self.e_cal * self.r_eff)) ** (2.0 / 3.0)
        return 3.0 / (2.0 * math.pi) * scale * self.kappa ** (-1.0 / 3.0) * load ** (1.0 / 3.0)


def ball_race_contact(ball_diameter: float, pitch_diameter: float, conformity: float,
                      inner: bool, e_prime: float) -> HertzContact:
    """Hertz constants of a ball of diameter D on the inner (``inner=True``) or outer race.

    Parameters (SI): ``ball_diameter`` D (m), ``pitch_diameter`` d_p (m), ``conformity`` f
    (groove radius / D, > 0.5), ``e_prime`` E' (Pa).
    """
    d, dp = ball_diameter, pitch_diameter
    inv_rx = 2.0 / d + 2.0 / (dp - d) if inner else 2.0 / d - 2.0 / (dp + d)
    inv_ry = 2.0 / d - 1.0 / (conformity * d)
    r_x, r_y = 1.0 / inv_rx, 1.0 / inv_ry
    r_eff = 1.0 / (inv_rx + inv_ry)
    ratio = r_y / r_x
    kappa = 1.0339 * ratio ** 0.636
    e_cal = 1.0003 + 0.5968 / ratio
    f_cal = 1.5277 + 0.6023 * math.log(ratio)
    k = math.pi * kappa * e_prime * math.sqrt(2.0 * e_cal * r_eff / 9.0) * f_cal ** -1.5
    return HertzContact(r_x, r_y, r_eff, kappa, e_cal, f_cal, e_prime, k)


def series_constant(k_inner: float, k_outer: float) -> float:
    """Constant K of a ball squeezed between two races, Q = K delta_total^1.5 (no centrifugal load).

    From delta = (Q/k_i)^(2/3) + (Q/k_o)^(2/3) (eq. 18): K = (k_i^(-2/3) + k_o^(-2/3))^(-3/2).
    """
    return (k_inner ** (-2.0 / 3.0) + k_outer ** (-2.0 / 3.0)) ** -1.5


@dataclass(frozen=True)
class BearingLayer:
    """Stiffness data of one ball layer (61801 inner pair or 61805 outer bearing)."""

    inner_contact: HertzContact
    outer_contact: HertzContact

    @property
    def k_inner(self) -> float:
        return self.inner_contact.k

    @property
    def k_outer(self) -> float:
        return self.outer_contact.k

    @property
    def k_series(self) -> float:
        return series_constant(self.k_inner, self.k_outer)


def bearing_layer(params, layer: str) -> BearingLayer:
    """Hertz constants of ``layer`` ('inner_bearing' or 'outer_bearing') from the parameters."""
    b = params.cb[layer]
    m = params.materials
    e_prime = effective_modulus(m.ball_modulus, m.ball_poisson, m.race_modulus, m.race_poisson)
    return BearingLayer(
        ball_race_contact(b.ball_diameter, b.pitch_diameter, b.groove_conformity_inner, True, e_prime),
        ball_race_contact(b.ball_diameter, b.pitch_diameter, b.groove_conformity_outer, False, e_prime))

"""Amplifier power relay and the paper's drop trigger (section 4).

"When the barycenter of rotor crosses the vertical axis at the lower point, the AMBs' power is
assumed to be cut off." The mass centre is estimated from the two probe planes (eq. 7: the mean
of the two planes for a symmetric probe layout) and projected on the direction of gravity; the
lowest point is a local maximum of that projection. The relay, armed by the fail request, opens
at the first sample after such a maximum (one sample late: the maximum is only known then).
"""
from __future__ import annotations

import math

import numpy as np


def lowest_point_projection(sensor_displacement, gravity_xy) -> float:
    """Distance (m) of the mass-centre estimate along gravity ("down" = -(g_x, g_y))."""
    s = np.asarray(sensor_displacement, dtype=float)
    xc = 0.5 * (s[0] + s[2])
    yc = 0.5 * (s[1] + s[3])
    gx, gy = gravity_xy
    norm = math.hypot(gx, gy)
    if norm == 0.0:
        return xc    # no gravity: use the x axis
    return -(gx * xc + gy * yc) / norm


class PowerRelay:
    """Power state of the four AMB axes and the armed-cut logic.

    States: ``energised`` (normal), ``armed`` (cut requested, waiting for the lowest point),
    ``cut`` (power off). ``immediate=True`` cuts at the next sample instead.
    """

    def __init__(self, gravity_xy, immediate: bool = False):
        self.gravity_xy = tuple(float(g) for g in gravity_xy)
        self.immediate = immediate
        self.state = "energised"
        self.cut_time: float | None = None
        self._history: list[float] = []

    @property
    def zeta(self) -> np.ndarray:
        """Power switches of eq. 6 (1 energised, 0 cut) for x1, y1, x2, y2."""
        return np.zeros(4) if self.state == "cut" else np.ones(4)

    def request_cut(self, immediate: bool | None = None) -> str:
        """Arm the cut. Returns 'armed', or 'already' when armed or cut before."""
        if self.state != "energised":
            return "already"
        self.state = "armed"
        self._history.clear()
        if immediate if immediate is not None else self.immediate:
            self.state = "cut_next"
        return "armed"

    def restore(self) -> None:
        self.state = "energised"
        self.cut_time = None
        self._history.clear()

    def observe(self, t: float, sensor_displacement) -> bool:
        """Feed one sample; returns True when the power is cut at this sample."""
        if self.state == "cut_next":
            self.state = "cut"
            self.cut_time = t
            return True
        if self.state != "armed":
            return False
        self._history.append(lowest_point_projection(sensor_displacement, self.gravity_xy))
        h = self._history
        if len(h) >= 3:
            if h[-2] >= h[-3] and h[-2] > h[-1]:
                self.state = "cut"
                self.cut_time = t
                return True
            del h[0]
        return False

"""Eddy-current probes at the two sensor planes: the volts the controller and the DAQ see.

Eq. 1: v_s = (0.5 x0 + x) G_s, i.e. 2.5 V for the centred rotor with x0 = 0.25 mm and
G_s = 20 V/mm. Optional white noise (rms, V) and a first-order bandwidth (Hz, discretised at
the sample time) model a real probe; both are off by default (ideal probes, as in the paper).
"""
from __future__ import annotations

import math

import numpy as np


class EddyCurrentProbes:
    """Four probe channels (x1, y1, x2, y2).

    ``sensitivity`` G_s (V/m), ``offset`` 0.5 x0 (m), ``noise_rms`` (V), ``bandwidth`` (Hz, 0 =
    ideal), ``sample_time`` (s, for the bandwidth filter), ``rng`` for the noise.
    """

    def __init__(self, sensitivity, offset, noise_rms=0.0, bandwidth=0.0, sample_time=2e-5, rng=None):
        self.sensitivity = float(sensitivity)
        self.offset = float(offset)
        self.noise_rms = float(noise_rms)
        self.alpha = 1.0 if bandwidth <= 0 else 1.0 - math.exp(-2 * math.pi * bandwidth * sample_time)
        self.rng = rng if rng is not None else np.random.default_rng(0)
        self._state = None

    @classmethod
    def from_params(cls, params, sample_time, rng=None):
        pr = params.probe
        return cls(pr.sensitivity, 0.5 * params.amb.air_gap, pr.noise_rms, pr.bandwidth, sample_time, rng)

    def ideal_voltage(self, displacement):
        """Noise-free, full-bandwidth v_s = (0.5 x0 + x) G_s (V) for displacements x (m)."""
        return (self.offset + np.asarray(displacement, dtype=float)) * self.sensitivity

    def displacement(self, voltage):
        """Inverse of :meth:`ideal_voltage`: x = v_s / G_s - 0.5 x0 (m)."""
        return np.asarray(voltage, dtype=float) / self.sensitivity - self.offset

    def sample(self, displacement):
        """One sample of the four probe voltages (V), with bandwidth and noise if configured."""
        v = self.ideal_voltage(displacement)
        if self._state is None or self.alpha == 1.0:
            self._state = v
        else:
            self._state = self._state + self.alpha * (v - self._state)
        out = self._state
        if self.noise_rms > 0:
            out = out + self.rng.normal(0.0, self.noise_rms, size=out.shape)
        return out

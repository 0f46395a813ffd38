"""The synchronous (once-per-revolution) component of a sampled signal, updated sample by sample.

Least-squares fit over the last revolution, N samples long (N Ts = 2 pi / w_b, the "bin" speed
w_b nearest the running speed that makes N whole):

    v_n ~ m + a cos(w_b n Ts) + b sin(w_b n Ts) = m + A cos(w_b n Ts - beta)

Over exactly one period of w_b the three basis functions are orthogonal (sum cos = sum sin =
sum cos sin = 0, sum cos^2 = sum sin^2 = N/2 for N >= 3 equally spaced samples), so the fit is
m = S_0 / N, a = 2 S_c / N, b = 2 S_s / N with the running sums S_0 = sum v, S_c = sum v cos,
S_s = sum v sin over the window: a sliding DFT of one bin. Each sample adds the new value and
removes the one that left the window, with the same tabulated cos/sin (index n mod N), so the
work per sample is constant (no refit over the window) and the sums do not drift.

Running speed from the signal itself: a whirl at w = w_b + dw turns the fitted phasor by
-dw N Ts per revolution, so dw = -arg(P_k conj(P_{k-N})) / (N Ts) with the phasor one revolution
back (kept in a ring). The phase at the newest sample is then

    phi_k = 2 pi (k mod N) / N - beta_k + dw (N - 1) Ts / 2

(the fit's phase belongs to the window centre). The remaining error of this first-order
correction, from the mirror frequency -w that a fit at the wrong bin leaks, is measured at
<= 0.3 deg per 1 % of speed error (1.7 deg at 5 %, over all phases); when the running speed is
more than :data:`RETUNE_FRACTION` off the bin, the fit re-tunes to it (and refills one revolution).

``locked`` says whether the synchronous component carries the signal: its power A^2/2 is at least
:data:`LOCK_SNR` times the power of the rest (residual of the fit, from S_vv = sum v^2). With a
white noise of rms sigma the fitted phase scatters by sqrt(2/N) sigma/A rad (0.05 deg for the
bench's 5 mV probe noise: sigma = 0.18 um on a 12 um whirl, N = 500).
"""
from __future__ import annotations

import math

#: Re-tune the fit when the running speed is this share off the bin speed (phase error at that
#: offset, after the first-order correction: <= 1.7 deg).
RETUNE_FRACTION = 0.05
#: Least ratio of synchronous power to residual power for the fit to count as locked (at 1 the
#: fitted phase scatters by 1/sqrt(N) rad, 2.6 deg for N = 500).
LOCK_SNR = 1.0
#: Accepted window lengths (samples per revolution): below 8 the harmonic is barely sampled,
#: above 2^22 the rings would hold more than 100 MB.
MIN_SAMPLES, MAX_SAMPLES = 8, 1 << 22


class SynchronousFit:
    """Constant + first harmonic of a scalar signal over its last revolution, O(1) per sample.

    ``sample_time`` Ts (s); ``speed`` (rad/s) the expected running speed, where the fit starts
    (the bin is re-tuned to the measured speed when they differ by more than RETUNE_FRACTION).
    After :meth:`update`: ``ready`` (a full revolution seen), ``locked``, ``phase`` (rad, at the
    newest sample: the fitted harmonic is m + A cos(phase)), ``speed`` (rad/s, measured once two
    revolutions are in, else the bin speed), ``amplitude`` A and ``mean`` m (signal units).
    """

    def __init__(self, sample_time: float, speed: float):
        if not (math.isfinite(sample_time) and sample_time > 0):
            raise ValueError(f"sample_time = {sample_time!r} is out of range: accepted (0, inf) s")
        self.sample_time = float(sample_time)
        self.retunes = 0
        self.tune(speed)

    # ---- configuration --------------------------------------------------------------------
    def tune(self, speed: float) -> None:
        """Set the bin nearest ``speed`` (rad/s) and clear the history."""
        ts = self.sample_time
        n = round(2.0 * math.pi / (speed * ts)) if speed > 0 and math.isfinite(speed) else 0
        if not MIN_SAMPLES <= n <= MAX_SAMPLES:
            raise ValueError(
                f"running speed {speed / (2 * math.pi)!r} Hz at the sample rate {1.0 / ts:g} Hz gives "
                f"{n} samples per revolution: accepted [{MIN_SAMPLES}, {MAX_SAMPLES}]")
        self.n = n
        self.bin_speed = 2.0 * math.pi / (n * ts)
        step = 2.0 * math.pi / n
        self._cos = [math.cos(step * i) for i in range(n)]
        self._sin = [math.sin(step * i) for i in range(n)]
        self.reset()

    def reset(self) -> None:
        """Forget the history (a new session: the orbit before it is not the orbit after)."""
        n = self.n
        self._values = [0.0] * n
        self._past_c = [0.0] * n        # S_c, S_s of one revolution ago, per ring index
        self._past_s = [0.0] * n
        self._i = 0                     # ring index of the next sample
        self.count = 0                  # samples since the reset
        self._s0 = self._sc = self._ss = self._svv = 0.0
        self._lag_c = self._lag_s = 0.0
        self._phase_index = 0

    # ---- one sample -----------------------------------------------------------------------
    def update(self, value: float) -> None:
        """Add one sample (constant work; a re-tune, rare, rebuilds the tables)."""
        i = self._i
        old = self._values[i]
        self._values[i] = value
        d = value - old
        self._s0 += d
        self._sc += d * self._cos[i]
        self._ss += d * self._sin[i]
        self._svv += value * value - old * old
        self._lag_c = self._past_c[i]
        self._lag_s = self._past_s[i]
        self._past_c[i] = self._sc
        self._past_s[i] = self._ss
        self._phase_index = i
        self.count += 1
        i += 1
        if i == self.n:
            i = 0
            if self.count >= 2 * self.n and self.locked:
                dw = self.speed - self.bin_speed
                if abs(dw) > RETUNE_FRACTION * self.bin_speed:
                    self.retunes += 1
                    self.tune(self.speed)
                    return
        self._i = i

    # ---- the fit ----------------------------------------------------------------------------
    @property
    def ready(self) -> bool:
        """A full revolution since the last reset or re-tune."""
        return self.count >= self.n

    @property
    def mean(self) -> float:
        return self._s0 / self.n

    @property
    def amplitude(self) -> float:
        return 2.0 * math.hypot(self._sc, self._ss) / self.n

    @property
    def residual_power(self) -> float:
        """Mean square of what the fit leaves (signal units squared), >= 0."""
        n = self.n
        m = self._s0 / n
        a = self.amplitude
        return max(self._svv / n - m * m - 0.5 * a * a, 0.0)

    @property
    def locked(self) -> bool:
        if not self.ready:
            return False
        a = self.amplitude
        return 0.5 * a * a > 0.0 and 0.5 * a * a >= LOCK_SNR * self.residual_power

    @property
    def speed_offset(self) -> float:
        """dw = running speed - bin speed (rad/s); 0 until two revolutions are in."""
        if self.count < 2 * self.n:
            return 0.0
        sc, ss, lc, ls = self._sc, self._ss, self._lag_c, self._lag_s
        # arg(P_k conj(P_{k-N})) with P = a - j b, i.e. the angle of (a_k + j b_k) conj(a_l + j b_l), negated
        turn = math.atan2(ss * lc - sc * ls, sc * lc + ss * ls)
        return -turn / (self.n * self.sample_time)

    @property
    def speed(self) -> float:
        """Running speed (rad/s) measured from the signal (the bin speed until two revolutions)."""
        return self.bin_speed + self.speed_offset

    def estimate(self) -> tuple[float, float]:
        """(phase, speed) together: :attr:`phase` and :attr:`speed` with one running-speed estimate."""
        n = self.n
        dw = self.speed_offset
        phi = self.bin_phase + dw * (n - 1) * self.sample_time / 2
        return math.remainder(phi, 2.0 * math.pi), self.bin_speed + dw

    @property
    def bin_phase(self) -> float:
        """Phase (rad, in (-pi, pi]) at the newest sample of the fit at the bin speed (the plain
        least-squares fit over the window, without the running-speed correction)."""
        beta = math.atan2(self._ss, self._sc)
        return math.remainder(2.0 * math.pi * self._phase_index / self.n - beta, 2.0 * math.pi)

    @property
    def phase(self) -> float:
        """Phase (rad, in (-pi, pi]) of the fitted harmonic at the newest sample: 0 at its maximum.

        The bin phase plus dw (N - 1) Ts / 2. Since dw comes from the phasors of this and the
        previous revolution, this is in effect the mean of their two phases, extrapolated: its
        noise is 1/sqrt(2) of the single window's."""
        return self.estimate()[0]

"""Cost per sample of the power-cut trigger (amb_control.PowerRelay.observe) vs the window length.

The relay fits the last revolution (N samples) by running sums, so its work per sample must not
grow with N; a refit over the window each sample would grow linearly. Measured in one run: the
time per observe() call for windows of 50 to 50,000 samples per revolution (the running speed set
to give N at 100 kHz), while energised (the fit is updated) and while armed (phase and lead too),
and the ratio of the longest window to the shortest. Target: ratio <= 2 (constant work; the
longer rings cost some cache misses). The bench's own case is N = 500 (200 Hz at 100 kHz).
"""
from __future__ import annotations

import math
import time

import numpy as np

from amb_control import PidGains, PowerRelay
from amb_params import load_parameters

RATE = 100_000.0
WINDOWS = (50, 500, 5_000, 50_000)


def whirl(n, samples, seed=0):
    """Probe displacements (x1, y1, x2, y2) of a circular whirl of N samples per revolution with
    5 mV-equivalent noise, as plain lists (only observe() is timed)."""
    rng = np.random.default_rng(seed)
    phase = 2 * math.pi * np.arange(samples) / n
    x, y = 6e-6 * np.cos(phase), 6e-6 * np.sin(phase)
    d = np.column_stack([x, y, x, y]) + rng.normal(0, 2.5e-7, (samples, 4))
    return d.tolist()


def main():
    params = load_parameters(overrides={"controller.cut_reference": "mass_centre"})
    gains = PidGains.from_params(params, RATE)
    bearing = PowerRelay.from_params(params, gains).bearing
    ts = 1.0 / RATE
    rows = []
    for n in WINDOWS:
        relay = PowerRelay((params.gravity.gx, params.gravity.gy), ts, 2 * math.pi * RATE / n, "mass_centre",
                           gains=gains, bearing=bearing)
        data = whirl(n, 2 * n + max(2 * n, 50_000))
        t0 = time.perf_counter()
        for k, d in enumerate(data):
            relay.observe(k * ts, d)
        energised = (time.perf_counter() - t0) / len(data)
        # armed: from a full window to the cut, repeated (restore, refill untimed, arm)
        armed_s, armed_n, k = 0.0, 0, len(data)
        for rep in range(200):
            if armed_n >= 20_000:
                break
            relay.restore()
            fill = whirl(n, 2 * n, seed=rep + 1)
            for d in fill:
                relay.observe(k * ts, d)
                k += 1
            relay.request_cut()
            rest = whirl(n, 2 * n, seed=rep + 1000)
            t0 = time.perf_counter()
            for d in rest:
                k += 1
                armed_n += 1
                if relay.observe(k * ts, d):
                    break
            armed_s += time.perf_counter() - t0
        armed = armed_s / armed_n
        rows.append((n, energised, armed))
        print(f"N = {n:6d} samples/revolution: observe {energised * 1e6:.2f} us/sample energised, "
              f"{armed * 1e6:.2f} us/sample armed ({armed_n} armed samples)", flush=True)
    ratio_e = rows[-1][1] / rows[0][1]
    ratio_a = rows[-1][2] / rows[0][2]
    print(f"longest / shortest window ({WINDOWS[-1]} / {WINDOWS[0]} samples): energised {ratio_e:.2f}x, "
          f"armed {ratio_a:.2f}x; target <= 2 (constant work per sample): "
          f"{'met' if max(ratio_e, ratio_a) <= 2 else 'MISSED'}")


if __name__ == "__main__":
    main()

"""The test's own model of the levitated loop: rigid rotor with gyroscopics at the running speed,
probes at -+l_s, magnets at -+l_a (eq. 2, linear), the paper's PID (Tustin), zero-order hold.

Written here from the paper's equations with scipy only (no code of amb_plant or amb_control),
so a test can hold the measured G_s against it:

    M q'' + G q' = T_a^T (k_x T_a q + k_i i),   q = (x, y, theta_x, theta_y)
    station z: x(z) = x + z theta_y, y(z) = y - z theta_x;  M = diag(m, m, J, J),
    gyroscopic coupling: J theta_x'' = M_x - w J_z theta_y',  J theta_y'' = M_y + w J_z theta_x'
    v = G_probe T_s q (probe volts, deviation), i_k = -C(z) (v_k + e_k) held over [t_k, t_k+1)

The plant is discretised exactly for the held input (scipy cont2discrete, zoh); the controller
G_a (Kp + Ki/s + Kd s / (1 + tau_d s)) with the bilinear (Tustin) map. The loop has no extra
computation delay: the command of sample k acts from t_k (the embedded placement and lockstep
without command_delay_samples). Sensitivity at the probe injection point of axis j, the other
loops closed: G_s,j = [(I + P(z) C(z))^-1]_jj.
"""
from __future__ import annotations

import numpy as np
from scipy import signal


def _stations(z1, z2):
    t = np.zeros((4, 4))
    for s, z in enumerate((z1, z2)):
        t[2 * s] = [1.0, 0.0, 0.0, z]
        t[2 * s + 1] = [0.0, 1.0, -z, 0.0]
    return t


def plant_matrices(params):
    r, a = params.rotor, params.amb
    k_x = a.mu0 * a.pole_area * a.turns ** 2 * a.bias_current ** 2 / a.air_gap ** 3
    k_i = a.mu0 * a.pole_area * a.turns ** 2 * a.bias_current / a.air_gap ** 2
    w = r.spin_speed
    ta = _stations(-r.amb_offset, r.amb_offset)
    ts = _stations(-r.sensor_offset, r.sensor_offset)
    m = np.diag([r.mass, r.mass, r.transverse_moi, r.transverse_moi])
    gyro = np.zeros((4, 4))
    gyro[2, 3] = w * r.polar_moi
    gyro[3, 2] = -w * r.polar_moi
    minv = np.linalg.inv(m)
    stiff = ta.T @ (k_x * ta)                       # forces k_x x_a are destabilising (+)
    a_c = np.block([[np.zeros((4, 4)), np.eye(4)], [minv @ stiff, -minv @ gyro]])
    b_c = np.vstack([np.zeros((4, 4)), minv @ ta.T * k_i])
    c_c = np.hstack([params.probe.sensitivity * ts, np.zeros((4, 4))])
    return a_c, b_c, c_c


def pid_tf(controller, kd=None):
    """num, den (s) of G_a G_c(s), highest power first; ``kd`` replaces Kd."""
    c = controller
    kd = c.kd if kd is None else kd
    ga = c.amplifier_gain
    num = [ga * (c.kp * c.tau_d + kd), ga * (c.kp + c.ki * c.tau_d), ga * c.ki]
    return num, [c.tau_d, 1.0, 0.0]


def sensitivity(params, f_hz, num=None, den=None):
    """G_s (n x 4, complex) at f_hz of the discrete loop with the law num/den (default the paper's PID)."""
    ts = 1.0 / params.controller.sample_rate
    a_c, b_c, c_c = plant_matrices(params)
    ad, bd, cd, _, _ = signal.cont2discrete((a_c, b_c, c_c, np.zeros((4, 4))), ts, method="zoh")
    if num is None:
        num, den = pid_tf(params.controller)
    nz, dz, _ = signal.cont2discrete((num, den), ts, method="bilinear")
    nz = np.ravel(nz)
    z = np.exp(2j * np.pi * np.asarray(f_hz, dtype=float) * ts)
    out = np.empty((z.size, 4), complex)
    eye8 = np.eye(ad.shape[0])
    for n, zz in enumerate(z):
        p = cd @ np.linalg.solve(zz * eye8 - ad, bd)
        cz = np.polyval(nz, zz) / np.polyval(dz, zz)
        out[n] = np.diag(np.linalg.inv(np.eye(4) + p * cz))
    return out


def peak(params, f_lo=5.0, f_hi=20000.0, n=20000, **law):
    """(max |G_s| over all axes, its frequency) on a fine log grid."""
    f = np.geomspace(f_lo, f_hi, n)
    g = np.abs(sensitivity(params, f, **law)).max(axis=1)
    i = int(np.argmax(g))
    return float(g[i]), float(f[i])


def closed_loop_stable(params, num=None, den=None) -> bool:
    """All poles of the discrete closed loop inside the unit circle."""
    ts = 1.0 / params.controller.sample_rate
    a_c, b_c, c_c = plant_matrices(params)
    ad, bd, cd, _, _ = signal.cont2discrete((a_c, b_c, c_c, np.zeros((4, 4))), ts, method="zoh")
    if num is None:
        num, den = pid_tf(params.controller)
    nz, dz, _ = signal.cont2discrete((num, den), ts, method="bilinear")
    ac, bc, cc, dc = signal.tf2ss(np.ravel(nz), dz)
    nc = ac.shape[0]
    n = ad.shape[0]
    big = np.zeros((n + 4 * nc, n + 4 * nc))
    a4, b4, c4 = np.kron(np.eye(4), ac), np.kron(np.eye(4), bc), np.kron(np.eye(4), cc)
    d4 = float(dc[0, 0]) * np.eye(4)
    big[:n, :n] = ad - bd @ d4 @ cd
    big[:n, n:] = -bd @ c4
    big[n:, :n] = b4 @ cd
    big[n:, n:] = a4
    return bool(np.max(np.abs(np.linalg.eigvals(big))) < 1.0)

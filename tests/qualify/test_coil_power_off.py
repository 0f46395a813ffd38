"""The voltage-limited coil with the power off: its current decays freely (L di/dt = -R i) instead
of following the command, and when the power returns it ramps from what is left at the rate the
supply allows (L di/dt = V_max - R I). Expected values from the closed forms with L = mu0 N^2 A /
(2 x0) written out from paper.yaml's entries, not from the amplifier's code."""
from __future__ import annotations

import math

import numpy as np
import pytest

from amb_plant.elements.amb import CoilAmplifier, MagneticBearing
from amb_plant.model import layout as L
from amb_plant.scenario import levitate, prepare_levitated

TS = 1e-5
V_MAX = 48.0
LIMITED = {"amb.amplifier_voltage_limit_V": V_MAX, "amb.coil_resistance_ohm": 1.0}


def _tau(params):
    a = params.amb
    return a.mu0 * a.turns ** 2 * a.pole_area / (2 * a.air_gap) / 1.0      # L(x0) / R, R = 1 ohm


def test_with_the_power_off_the_coil_current_decays_as_l_r_and_ramps_back_at_v_over_l(params):
    """0.8 A in the coils, power off for 3 ms: at each sample instant i = 0.8 exp(-t/tau), tau = L/R =
    8.33 ms, whatever the command says (here 1 A), and the held value is the exponential's mean over
    the sample; power on: the current rises toward the command at (V_max - R (I0 + i)) / L per second,
    between the rates of the ramp's two ends, from what was left (not from the command)."""
    p = params.with_overrides(LIMITED)
    tau = _tau(p)
    assert tau == pytest.approx(8.33e-3, rel=1e-3)
    amp = CoilAmplifier(MagneticBearing.from_params(p), TS)
    amp.reset([0.8, -0.8, 0.4, 0.0])
    off, on = np.zeros(4), np.ones(4)
    for j in range(1, 301):
        held = amp.drive([1.0, 1.0, 1.0, 1.0], np.zeros(4), off)
        t = j * TS
        np.testing.assert_allclose(amp.current, np.array([0.8, -0.8, 0.4, 0.0]) * math.exp(-t / tau), rtol=1e-12)
        # mean of i0 exp(-s/tau) over the sample [t - Ts, t]
        np.testing.assert_allclose(held, np.array([0.8, -0.8, 0.4, 0.0]) * tau / TS
                                   * (math.exp(-(t - TS) / tau) - math.exp(-t / tau)), rtol=1e-9)
    left = amp.current[0]
    assert left == pytest.approx(0.8 * math.exp(-3e-3 / tau), rel=1e-12)
    i0 = p.amb.bias_current
    n = 0
    while amp.current[0] < 1.0 - 1e-12 and n < 10000:
        before = amp.current[0]
        amp.drive([1.0, 0.0, 0.0, 0.0], np.zeros(4), on)
        n += 1
        step = amp.current[0] - before
        assert 0 < step <= (V_MAX - (i0 + before)) / tau * TS + 1e-12      # (V - R I) Ts / L, L = tau R
    rate_hi, rate_lo = (V_MAX - (i0 + left)) / tau, (V_MAX - (i0 + 1.0)) / tau     # A/s, R = 1 ohm
    assert (1.0 - left) / rate_hi / TS <= n <= (1.0 - left) / rate_lo / TS + 1


def test_the_embedded_controller_cut_decays_the_coils_and_restore_ramps_them(params):
    """In the embedded loop (amb-qualify's placement) with a 48 V supply: after an immediate cut the
    coil currents the plant holds follow i_cut exp(-t/tau) although the law (its rotor falling)
    commands the limit; 10 ms later, at power-on, they are at exp(-10 ms / tau) = 30 % of i_cut and
    the first sample changes them by at most (V_max + 2 R I0) Ts / L(x0 + |x|) (the widest gap's L) and
    by at least half the slowest rate: a ramp, not a jump to the command. (Before the fix the coils followed the command with the power off.)"""
    p = params.with_overrides(LIMITED)
    tau = _tau(p)
    plant, ctrl = prepare_levitated(p, "ddcb", 0)
    levitate(plant, ctrl, 0.02)
    ctrl.relay.request_cut(immediate=True)
    k0 = int(round(plant.t / TS))
    held, zeta, start = [], [], []
    for j in range(1100):
        start.append(ctrl.amplifier.current.copy())
        ctrl.step(plant)
        held.append(plant.u[L.U_CURRENT:L.U_CURRENT + 4].copy())
        zeta.append(plant.u[L.U_CURRENT + 4:L.U_CURRENT + 8].copy())
        plant.advance((k0 + j + 1) * TS)
    assert ctrl.relay.state == "cut"
    held, zeta = np.array(held), np.array(zeta)
    first = int(np.flatnonzero(np.all(zeta == 0.0, axis=1))[0])
    assert np.all(zeta[first:] == 0.0) and first < 100
    i_cut = start[first]
    assert np.min(np.abs(i_cut)) > 1e-3                 # the law was holding the rotor: there is current to decay
    held = held[first:first + 1000]
    t_end = np.arange(1, 1001) * TS
    # the sample that starts t after the cut holds the mean over [t, t + Ts] of i_cut exp(-s/tau)
    expected = i_cut[None, :] * (tau / TS) * (np.exp(-(t_end - TS) / tau) - np.exp(-t_end / tau))[:, None]
    np.testing.assert_allclose(held, expected, rtol=1e-9, atol=1e-12)
    left = start[first + 1000]
    np.testing.assert_allclose(left, i_cut * math.exp(-1000 * TS / tau), rtol=1e-9, atol=1e-12)
    assert np.max(np.abs(left)) < 0.31 * np.max(np.abs(i_cut))
    before = ctrl.amplifier.current.copy()
    np.testing.assert_allclose(before, i_cut * math.exp(-(1100 - first) * TS / tau), rtol=1e-9, atol=1e-12)
    ctrl.relay.restore()
    ctrl.law.reset(ctrl.static_current)
    x = np.abs(plant.amb_displacements())
    ctrl.step(plant)
    a = p.amb
    # the fastest a coil current can move: (V_max + R 2 I0) / L at the widest gap x0 + |x| of the axis
    l_min = a.mu0 * a.turns ** 2 * a.pole_area / (2 * (a.air_gap + x))
    bound = (V_MAX + 2 * a.bias_current) / l_min * TS
    moved = np.abs(ctrl.amplifier.current - before)
    assert np.all(moved <= bound), (moved, bound)
    assert np.all(moved > 0.5 * (V_MAX - 2 * a.bias_current) / (l_min * (a.air_gap + x) / (a.air_gap - x)) * TS)


def test_sim_node_decays_the_coils_with_the_power_off_and_ramps_them_at_restore(domain, start_bench):
    """The ROS placement (sim_node + controller_node, 48 V supply in both): truth/loop's held currents
    after `fail` (immediate cut) fall by exp(-Ts/tau) per sample, tau = L(x0)/R, while controller_node
    keeps commanding; after `restore` 10 ms later the first powered sample holds the current that was
    left (i_cut exp(-t_off/tau), the closed form, as in-process) plus at most half a sample of the
    fastest ramp -- not the command. Before the fix the coils followed the command with the power off
    and came back at full current."""
    from sim_node.hil_qualify import BenchClient
    overrides = [f"amb.amplifier_voltage_limit_V={V_MAX}", "amb.coil_resistance_ohm=1.0"]
    start_bench({"sim_node.physics_overrides": overrides, "controller_node.physics_overrides": overrides,
                 "controller_node.immediate_cut": True})
    client = BenchClient("coil_test", domain_id=domain.id)
    try:
        ok, message = client.trigger("restore", 600.0)
        assert ok, message
        ok, message = client.trigger("fail", 600.0)
        assert ok, message
        k_cut = int(message.split("(sample ")[1].split(",")[0])
        client.wait(lambda: client.last_k() >= k_cut + 1000, 600.0, "10 ms after the cut")
        ok, message = client.trigger("restore", 600.0)
        assert ok, message
        on = client.wait(lambda: client.find_event("restore", k_cut * TS), 600.0, "the restore event")
        k_on = int(on["detail"].split("from sample ")[1])
        client.wait(lambda: client.last_k() >= k_on + 5, 600.0, "samples after power-on")
        rows = client.loop_rows(k_cut - 10)
    finally:
        client.close()
    from amb_plant import load_parameters
    p = load_parameters(overrides={k: float(v) for k, v in (o.split("=") for o in overrides)})
    tau = _tau(p)
    k = rows[:, 1].astype(int)
    zeta, held = rows[:, 10:14], rows[:, 6:10]
    off = np.flatnonzero(np.all(zeta == 0.0, axis=1))
    assert off.size and k[off[0]] >= k_cut - 1 and np.array_equal(k[off], k[off[0]] + np.arange(off.size))
    assert k[off[-1]] + 1 == k_on
    first = held[off[0]]
    assert np.min(np.abs(first)) > 1e-3
    # held over sample j of the cut: i_cut tau/Ts (1 - e^-Ts/tau) e^(-j Ts/tau): the ratio is the exponential
    np.testing.assert_allclose(held[off] / first, np.exp(-np.arange(off.size) * TS / tau)[:, None] * np.ones(4),
                               rtol=1e-9)
    i_cut = first * TS / (tau * (1 - math.exp(-TS / tau)))
    left = i_cut * math.exp(-off.size * TS / tau)
    assert np.max(np.abs(left)) < 0.31 * np.max(np.abs(i_cut))
    j_on = int(np.flatnonzero(k == k_on)[0])
    assert np.all(zeta[j_on] == 1.0)
    a = p.amb
    l_min = a.mu0 * a.turns ** 2 * a.pole_area / (2 * 2 * a.air_gap)          # the widest gap is < 2 x0
    assert np.all(np.abs(held[j_on] - left) <= 0.5 * (V_MAX + 2 * a.bias_current) / l_min * TS)

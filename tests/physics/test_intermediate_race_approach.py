"""t_bo and the intermediate race's speed ratio (amb_plant.metrics.intermediate_race_approach).

The intermediate race of the DDCB (eq. 17) is driven by the drag of the two 61801s and braked by
the 61805's: J_bo dw_bo/dt = 2 T_i(w_bi - w_bo) - T_o(w_bo). Both drags are eq. 21's Palmgren
torques; at a drop's speeds their viscous parts T_v = 1e-7 f0 (nu n)^(2/3) d_p^3 (N mm, n in rpm)
dominate (the load parts f1 d_p F (F/C_s)^0.55 are < 1 % of them at the tens of newtons of rolling
contact). Two closed forms follow, computed here from paper.yaml with formulas written in this
file, not with the plant's code:

* the steady ratio q = w_bo / w_bi, where 2 T_vi(w_bi (1 - q)) = T_vo(w_bi q):
  q / (1 - q) = (2 d_pi^3 / d_po^3)^(3/2);
* the time constant of the approach near q: tau = J_bo / (2 dT_vi/dw + dT_vo/dw), with
  dT_v/dw = 2 T_v / (3 w) (T_v grows as w^(2/3)).

The old definition (95 % of the mean over the record's last 0.1 s) read ~0.76 of the record's
length; the fitted one must give the same t_bo from records of different lengths.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from amb_plant import load_parameters
from amb_plant.metrics import APPROACH_LEVEL, intermediate_race_approach
from amb_plant.scenario import run_drop
from amb_plant.truth import COLUMN


def _approach(t, q_inf, tau, t0):
    return q_inf * (1.0 - np.exp(-(t - t0) / tau))


def test_the_fit_recovers_a_first_order_approach_from_any_record_length():
    """A made-up approach (q_inf 0.14, tau 0.25 s, t0 10 ms) with a wobbling inner race: without
    noise the fit returns t_bo = t0 + tau ln 20 to 1e-6 from 0.3, 0.5 and 1 s records alike; with 2 %
    noise on w_bo (the real drops' fit residual is ~1.3 %) within 2.5 % (measured 0.7-1.6 %, the
    0.3 s record, which shows 69 % of q_inf, extrapolating furthest)."""
    t = np.arange(0.0, 1.0, 1e-5)
    w_bi = 1200.0 + 20.0 * np.sin(2 * np.pi * 40.0 * t)
    expected = 0.01 + 0.25 * math.log(1.0 / (1.0 - APPROACH_LEVEL))
    for noise, tol in ((0.0, 1e-6), (0.02, 2.5e-2)):
        rng = np.random.default_rng(3)
        w_bo = w_bi * _approach(t, 0.14, 0.25, 0.01) * (1.0 + noise * rng.standard_normal(t.size))
        for end in (0.3, 0.5, 1.0):
            keep = t <= end
            fit = intermediate_race_approach(t[keep], w_bi[keep], w_bo[keep])
            assert fit.t_level == pytest.approx(expected, rel=tol), (noise, end)
            assert fit.steady_ratio == pytest.approx(0.14, rel=tol)
            assert fit.time_constant == pytest.approx(0.25, rel=tol)


def test_no_figure_without_an_intermediate_race_or_from_a_record_too_short():
    t = np.arange(0.0, 0.5, 1e-4)
    w_bi = np.full_like(t, 1200.0)
    assert intermediate_race_approach(t, w_bi, np.zeros_like(t)) is None              # SDCB
    w_bo = w_bi * _approach(t, 0.14, 0.25, 0.0)
    short = t <= 0.12                                   # 70 ms after the fit's start
    assert intermediate_race_approach(t[short], w_bi[short], w_bo[short]) is None
    early = t <= 0.2                                    # shows 0.078 of 0.14: more than half
    assert intermediate_race_approach(t[early], w_bi[early], w_bo[early]) is not None
    slow = w_bi * _approach(t, 0.14, 5.0, 0.0)          # shows 10 % of its steady ratio
    assert intermediate_race_approach(t, w_bi, slow) is None


@pytest.fixture(scope="module")
def drop():
    params = load_parameters()
    run = run_drop(params, "ddcb", seed=1, after_drop=0.5, output_rate=2e4)
    t = run.t - run.t_cut
    return params, t, run.truth[:, COLUMN["left_inner_race_speed"]], run.truth[:, COLUMN["left_intermediate_race_speed"]]


def _viscous_torque(cb_bearing, speed):
    """Eq. 21's viscous part (N m) of one bearing at relative speed ``speed`` (rad/s)."""
    n_rpm = speed * 60.0 / (2 * math.pi)
    return 1e-7 * cb_bearing["palmgren_f0"] * (cb_bearing["viscosity_mm2_per_s"] * n_rpm) ** (2.0 / 3.0) \
        * cb_bearing["pitch_diameter_mm"] ** 3 * 1e-3


def test_a_real_drop_approaches_the_torque_balance_of_the_two_drags(drop):
    """The fitted steady ratio is the closed form's within 5 %: the load torques lower it by < 1 %,
    and a 0.5 s record (w_bo at ~88 % of q_inf) biases a first-order fit of the n^(2/3)-law
    approach low by a few % (measured: 0.138 vs 0.141 from a 1 s record). The fitted time constant
    lies between 0.7 and 1.02 times the closed form's at q_inf: far from q_inf the 61805 turns
    slowly and its drag's slope 2 T_vo / (3 w_bo) is steeper, so the average approach is faster
    than its last stretch (measured 0.227 s vs 0.26 s)."""
    params, t, w_bi, w_bo = drop
    raw = params.raw["catcher_bearing"]
    inner, outer = raw["inner_bearing"], raw["outer_bearing"]
    k = (2 * inner["pitch_diameter_mm"] ** 3 / outer["pitch_diameter_mm"] ** 3) ** 1.5
    q_closed = k / (1.0 + k)
    fit = intermediate_race_approach(t, w_bi, w_bo)
    assert fit is not None
    assert fit.steady_ratio == pytest.approx(q_closed, rel=0.05)
    w_inner = float(np.mean(w_bi[(t > 0.3) & (t <= 0.5)]))
    w_mid = q_closed * w_inner
    w_rel = w_inner - w_mid
    slope = 2 * (2.0 / 3.0) * _viscous_torque(inner, w_rel) / w_rel + (2.0 / 3.0) * _viscous_torque(outer, w_mid) / w_mid
    tau_closed = raw["intermediate_race_polar_moi_kg_mm2"] * 1e-6 / slope
    assert 0.7 * tau_closed < fit.time_constant < 1.02 * tau_closed
    assert fit.t_level == pytest.approx(fit.start + fit.time_constant * math.log(20.0))


def test_t_bo_does_not_follow_the_record_length(drop):
    """The same drop read over its first 0.3 s and over 0.5 s: t_bo within 6 % (the n^(2/3) law
    makes the approach slow down a little as it goes on: 0.67 vs 0.69 s measured), where the old
    definition (95 % of the last 0.1 s's mean) moved by ~70 % (0.23 vs 0.39 s)."""
    _params, t, w_bi, w_bo = drop
    short = t <= 0.3
    fit_short = intermediate_race_approach(t[short], w_bi[short], w_bo[short])
    fit_long = intermediate_race_approach(t, w_bi, w_bo)
    assert fit_short.t_level == pytest.approx(fit_long.t_level, rel=0.06)

    def last_mean_reading(keep):
        tt, w = t[keep], w_bo[keep]
        level = 0.95 * np.mean(w[tt >= tt[-1] - 0.1])
        return tt[np.flatnonzero((tt >= 0) & (w >= level))[0]]
    assert last_mean_reading(t <= 0.5) > 1.4 * last_mean_reading(short)      # what the fit replaces

"""Butcher tableaus of the embedded explicit Runge-Kutta pairs the stepper offers.

``DOPRI5``: Dormand & Prince (1980) 5(4) pair, 7 stages with first-same-as-last (FSAL); the
5th-order solution is propagated, the 4th-order one estimates the error; dense output by
Shampine's (1986) 4th-order continuous extension.

``BS3``: Bogacki & Shampine (1989) 3(2) pair, 4 stages with FSAL; dense output by the cubic
Hermite interpolant, which is the pair's natural 3rd-order continuous extension.

Each tableau: ``c`` (nodes), ``a`` (s x s), ``b`` (propagated weights), ``e`` (b minus the
embedded weights, so that err = h * sum e_i k_i), ``order`` of the error estimator (the
lower order, used in the step-size law), and ``dense`` (rows: stages; columns: coefficients of
theta, theta^2, theta^3, theta^4), empty for Hermite interpolation.
"""
from __future__ import annotations

import numpy as np

METHOD_DOPRI5 = 0
METHOD_BS3 = 1
METHODS = {"DOPRI5": METHOD_DOPRI5, "BS3": METHOD_BS3}


def _dopri5():
    c = np.array([0.0, 1 / 5, 3 / 10, 4 / 5, 8 / 9, 1.0, 1.0])
    a = np.zeros((7, 7))
    a[1, :1] = [1 / 5]
    a[2, :2] = [3 / 40, 9 / 40]
    a[3, :3] = [44 / 45, -56 / 15, 32 / 9]
    a[4, :4] = [19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729]
    a[5, :5] = [9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656]
    a[6, :6] = [35 / 384, 0.0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84]
    b = a[6].copy()
    b_hat = np.array([5179 / 57600, 0.0, 7571 / 16695, 393 / 640, -92097 / 339200, 187 / 2100, 1 / 40])
    dense = np.array([
        [1.0, -8048581381 / 2820520608, 8663915743 / 2820520608, -12715105075 / 11282082432],
        [0.0, 0.0, 0.0, 0.0],
        [0.0, 131558114200 / 32700410799, -68118460800 / 10900136933, 87487479700 / 32700410799],
        [0.0, -1754552775 / 470086768, 14199869525 / 1410260304, -10690763975 / 1880347072],
        [0.0, 127303824393 / 49829197408, -318862633887 / 49829197408, 701980252875 / 199316789632],
        [0.0, -282668133 / 205662961, 2019193451 / 616988883, -1453857185 / 822651844],
        [0.0, 40617522 / 29380423, -110615467 / 29380423, 69997945 / 29380423],
    ])
    return c, a, b, b - b_hat, 4, dense


def _bs3():
    c = np.array([0.0, 1 / 2, 3 / 4, 1.0])
    a = np.zeros((4, 4))
    a[1, :1] = [1 / 2]
    a[2, :2] = [0.0, 3 / 4]
    a[3, :3] = [2 / 9, 1 / 3, 4 / 9]
    b = np.array([2 / 9, 1 / 3, 4 / 9, 0.0])
    b_hat = np.array([7 / 24, 1 / 4, 1 / 3, 1 / 8])
    return c, a, b, b - b_hat, 2, np.zeros((0, 4))


_TABLEAUS = {METHOD_DOPRI5: _dopri5(), METHOD_BS3: _bs3()}


def tableau(method: int):
    """(c, a, b, e, error_order, dense) of a method id (METHOD_DOPRI5 or METHOD_BS3)."""
    return _TABLEAUS[method]


def method_id(name: str) -> int:
    try:
        return METHODS[name.upper()]
    except KeyError:
        raise ValueError(f"method = {name!r} is not accepted: choose one of {', '.join(METHODS)}") from None

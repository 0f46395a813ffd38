"""Coefficients of the methods the stepper offers (``--method``), with their ids.

Explicit embedded Runge-Kutta pairs (run by :func:`amb_plant.integrate.stepper.integrate`):

``DOPRI5``: Dormand & Prince (1980) 5(4) pair, 7 stages with first-same-as-last (FSAL); the
5th-order solution is propagated, the 4th-order one estimates the error; dense output by
Shampine's (1986) 4th-order continuous extension.

``BS3``: Bogacki & Shampine (1989) 3(2) pair, 4 stages with FSAL; dense output by the cubic
Hermite interpolant, which is the pair's natural 3rd-order continuous extension.

``DOP853``: Dormand & Prince's 8(5,3) pair as in Hairer, Norsett & Wanner (Solving ODEs I,
section II.10): 12 stages plus the evaluation at the new solution (FSAL use), the error from the
5th- and 3rd-order estimators combined, and the 7th-order dense output with three extra stages
(computed only for steps that hold an output point or an event). Its coefficients are taken from
``scipy.integrate.DOP853`` (the class attributes of scipy's implementation of the same pair), so
they are not transcribed a second time.

``VERNER65``: Verner's (1978) 6(5) pair of 8 stages (the pair of IMSL's DVERK), the 6th-order
solution propagated; the evaluation at the new solution is appended as a 9th stage (it is the next
step's first), so a step costs 8 evaluations; dense output by cubic Hermite.

Linearly implicit (run by :func:`amb_plant.integrate.rosenbrock.integrate_rosw`):

``ROS34PW2``: Rang & Angermann's (2005) Rosenbrock-W method, 4 stages, order 3 with an embedded
order-2 solution, L-stable and stiffly accurate; a W-method keeps its order with any matrix in
place of the Jacobian, so the stiff block alone (the races' radial dynamics) is enough.

``HYBRID``: DOPRI5 while a catcher bearing is in contact, ROS34PW2 while both are free (the plant
switches at the contact events; see :class:`amb_plant.model.plant.Plant`).

Each explicit tableau: ``c`` (nodes), ``a`` (s x s, last row = propagated weights), ``b``,
``e`` (b minus the embedded weights, so that err = h * sum e_i k_i), ``order`` of the error
estimator (used in the step-size law), ``dense`` (rows: stages; columns: coefficients of theta,
theta^2, theta^3, theta^4) for Shampine's interpolant, empty otherwise.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.integrate import DOP853 as _ScipyDop853

from .stepper import DENSE_DOP853, DENSE_HERMITE, DENSE_SHAMPINE

METHOD_DOPRI5 = 0
METHOD_BS3 = 1
METHOD_DOP853 = 2
METHOD_VERNER65 = 3
METHOD_ROS34PW2 = 4
METHOD_HYBRID = 5
METHODS = {"DOPRI5": METHOD_DOPRI5, "BS3": METHOD_BS3, "DOP853": METHOD_DOP853, "VERNER65": METHOD_VERNER65,
           "ROS34PW2": METHOD_ROS34PW2, "HYBRID": METHOD_HYBRID}
EXPLICIT = (METHOD_DOPRI5, METHOD_BS3, METHOD_DOP853, METHOD_VERNER65)


@dataclass(frozen=True)
class ExplicitPair:
    """What :func:`stepper.integrate` needs of an explicit embedded pair."""

    name: str
    c: np.ndarray
    a: np.ndarray
    b: np.ndarray
    e: np.ndarray
    order: int                   # order of the error estimator (step-size law exponent 1/(order+1))
    solution_order: int          # order of the propagated solution
    dense_kind: int
    dense: np.ndarray = field(default_factory=lambda: np.zeros((0, 4)))
    e2: np.ndarray = field(default_factory=lambda: np.zeros(0))
    extra_a: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    extra_c: np.ndarray = field(default_factory=lambda: np.zeros(0))
    extra_d: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))

    @property
    def n_stages(self) -> int:
        return len(self.c)


@dataclass(frozen=True)
class RosenbrockW:
    """A Rosenbrock-W method in the form (I - h gamma W) k_i = h f(y + sum_j alpha_ij k_j)
    + h W sum_j gamma_ij k_j, y1 = y + sum b_i k_i (Hairer & Wanner IV.7, autonomous)."""

    name: str
    gamma: float
    alpha: np.ndarray            # s x s strictly lower
    gammas: np.ndarray           # s x s strictly lower (off-diagonal gamma_ij)
    b: np.ndarray
    b_hat: np.ndarray
    order: int                   # of the embedded solution (step-size law)
    solution_order: int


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
    return ExplicitPair("DOPRI5", c, a, b, b - b_hat, 4, 5, DENSE_SHAMPINE, dense)


def _bs3():
    c = np.array([0.0, 1 / 2, 3 / 4, 1.0])
    a = np.zeros((4, 4))
    a[1, :1] = [1 / 2]
    a[2, :2] = [0.0, 3 / 4]
    a[3, :3] = [2 / 9, 1 / 3, 4 / 9]
    b = np.array([2 / 9, 1 / 3, 4 / 9, 0.0])
    b_hat = np.array([7 / 24, 1 / 4, 1 / 3, 1 / 8])
    return ExplicitPair("BS3", c, a, b, b - b_hat, 2, 3, DENSE_HERMITE)


def _with_fsal_row(c, a, b):
    """Append the evaluation at the propagated solution as a last stage (weights b, node 1)."""
    s = len(c)
    a2 = np.zeros((s + 1, s + 1))
    a2[:s, :s] = a
    a2[s, :s] = b
    return np.append(c, 1.0), a2, np.append(b, 0.0)


def _dop853():
    d = _ScipyDop853
    s = d.n_stages
    c, a, b = _with_fsal_row(np.asarray(d.C[:s], float), np.asarray(d.A[:s, :s], float),
                             np.asarray(d.B, float))
    return ExplicitPair("DOP853", c, a, b, np.asarray(d.E5, float), d.error_estimator_order, d.order,
                        DENSE_DOP853, e2=np.asarray(d.E3, float), extra_a=np.asarray(d.A_EXTRA, float),
                        extra_c=np.asarray(d.C_EXTRA, float), extra_d=np.asarray(d.D, float))


def _verner65():
    c = np.array([0.0, 1 / 6, 4 / 15, 2 / 3, 5 / 6, 1.0, 1 / 15, 1.0])
    a = np.zeros((8, 8))
    a[1, :1] = [1 / 6]
    a[2, :2] = [4 / 75, 16 / 75]
    a[3, :3] = [5 / 6, -8 / 3, 5 / 2]
    a[4, :4] = [-165 / 64, 55 / 6, -425 / 64, 85 / 96]
    a[5, :5] = [12 / 5, -8.0, 4015 / 612, -11 / 36, 88 / 255]
    a[6, :6] = [-8263 / 15000, 124 / 75, -643 / 680, -81 / 250, 2484 / 10625, 0.0]
    a[7, :7] = [3501 / 1720, -300 / 43, 297275 / 52632, -319 / 2322, 24068 / 84065, 0.0, 3850 / 26703]
    b = np.array([3 / 40, 0.0, 875 / 2244, 23 / 72, 264 / 1955, 0.0, 125 / 11592, 43 / 616])
    b_hat = np.array([13 / 160, 0.0, 2375 / 5984, 5 / 16, 12 / 85, 3 / 44, 0.0, 0.0])
    c, a, b = _with_fsal_row(c, a, b)
    return ExplicitPair("VERNER65", c, a, b, b - np.append(b_hat, 0.0), 5, 6, DENSE_HERMITE)


def _ros34pw2():
    g = 4.3586652150845900e-01
    alpha = np.zeros((4, 4))
    alpha[1, 0] = 8.7173304301691801e-01
    alpha[2, :2] = [8.4457060015369423e-01, -1.1299064236484185e-01]
    alpha[3, :3] = [0.0, 0.0, 1.0]
    gam = np.zeros((4, 4))
    gam[1, 0] = -8.7173304301691801e-01
    gam[2, :2] = [-9.0338057013044082e-01, 5.4180672388095326e-02]
    gam[3, :3] = [2.4212380706095346e-01, -1.2232505839045147e+00, 5.4526025533510214e-01]
    b = np.array([2.4212380706095346e-01, -1.2232505839045147e+00, 1.5452602553351020e+00, g])
    b_hat = np.array([3.7810903145819369e-01, -9.6042292212423178e-02, 0.5, 2.1793326075422950e-01])
    return RosenbrockW("ROS34PW2", g, alpha, gam, b, b_hat, 2, 3)


_EXPLICIT = {METHOD_DOPRI5: _dopri5(), METHOD_BS3: _bs3(), METHOD_DOP853: _dop853(),
             METHOD_VERNER65: _verner65()}
_ROSW = {METHOD_ROS34PW2: _ros34pw2()}


def explicit_pair(method: int) -> ExplicitPair:
    return _EXPLICIT[method]


def rosenbrock_w(method: int) -> RosenbrockW:
    return _ROSW[method]


def tableau(method: int):
    """(c, a, b, e, error_order, dense) of an explicit pair's id (the Butcher form)."""
    m = _EXPLICIT[method]
    return m.c, m.a, m.b, m.e, m.order, m.dense


def method_id(name: str) -> int:
    try:
        return METHODS[name.upper()]
    except (KeyError, AttributeError):
        raise ValueError(f"method = {name!r} is not accepted: choose one of {', '.join(METHODS)}") from None

"""The integration methods (``--method``): order conditions, stability, dense output, and the
events / stick-slip logic on real drops with each of them.

Expected values come from theory, not from the code: the Butcher order conditions (one per rooted
tree, b . Phi(t) = 1 / gamma(t)), Taylor expansions of exp(z) for the interpolants, the exact
solution of linear test problems, and the contact geometry of a real drop.
"""
import math
from functools import lru_cache

import numpy as np
import pytest

from amb_plant.integrate import stepper as S
from amb_plant.integrate.rosenbrock import lu_factor, lu_solve
from amb_plant.integrate.tableaus import (EXPLICIT, METHOD_BS3, METHOD_DOP853, METHOD_DOPRI5, METHOD_ROS34PW2,
                                          METHOD_VERNER65, METHODS, explicit_pair, method_id, rosenbrock_w)
from amb_plant.scenario import run_drop
from amb_plant.truth import CB_NAMES, COLUMN


# ---- rooted trees and the order conditions --------------------------------------------------
@lru_cache(None)
def trees(n):
    """Rooted trees with n vertices, each a sorted tuple of its subtrees."""
    if n == 1:
        return ((),)
    out = set()

    def partitions(m, largest):
        if m == 0:
            yield ()
            return
        for q in range(min(m, largest), 0, -1):
            for rest in partitions(m - q, q):
                yield (q,) + rest

    def forests(sizes):
        if not sizes:
            yield ()
            return
        for t in trees(sizes[0]):
            for rest in forests(sizes[1:]):
                yield (t,) + rest
    for sizes in partitions(n - 1, n - 1):
        for f in forests(sizes):
            out.add(tuple(sorted(f)))
    return tuple(sorted(out))


def _size(t):
    return 1 + sum(_size(c) for c in t)


def _density(t):
    g = _size(t)
    for c in t:
        g *= _density(c)
    return g


def _phi(t, a):
    v = np.ones(a.shape[0])
    for c in t:
        v = v * (a @ _phi(c, a))
    return v


def order_defect(a, b, p):
    """Largest |b . Phi(t) - 1/gamma(t)| over the rooted trees with at most p vertices."""
    return max(abs(b @ _phi(t, a) - 1.0 / _density(t)) for n in range(1, p + 1) for t in trees(n))


def test_tree_counts():
    """The enumeration gives the known numbers of rooted trees (OEIS A000081: 1 1 2 4 9 20 48 115)."""
    assert [len(trees(n)) for n in range(1, 9)] == [1, 1, 2, 4, 9, 20, 48, 115]


# (method, order of the propagated solution, order of the embedded one)
ORDERS = [(METHOD_DOPRI5, 5, 4), (METHOD_BS3, 3, 2), (METHOD_DOP853, 8, 5), (METHOD_VERNER65, 6, 5)]


@pytest.mark.parametrize("method,p,q", ORDERS)
def test_explicit_pairs_meet_their_order_conditions(method, p, q):
    """Every rooted tree up to the order holds (to rounding), and the next order fails (so the
    order is the stated one); the embedded solution b - e has its own order; FSAL form."""
    m = explicit_pair(method)
    np.testing.assert_allclose(m.a.sum(axis=1), m.c, atol=1e-14)
    np.testing.assert_array_equal(m.a[-1], m.b)          # the last stage is f(y1)
    assert order_defect(m.a, m.b, p) < 1e-13
    assert order_defect(m.a, m.b, p + 1) > 1e-6
    assert order_defect(m.a, m.b - m.e, q) < 1e-13
    assert order_defect(m.a, m.b - m.e, q + 1) > 1e-6
    if m.e2.shape[0]:                                     # DOP853's 3rd-order estimator
        assert order_defect(m.a, m.b - m.e2, 3) < 1e-13


def _explicit_step(m, lam, h):
    """One step of the pair on y' = lam y from y = 1: (stages k, y1)."""
    k = np.zeros(m.n_stages + m.extra_c.shape[0], dtype=complex)
    for s in range(m.n_stages):
        k[s] = lam * (1.0 + h * (m.a[s, :s] @ k[:s]))
    for r in range(m.extra_c.shape[0]):
        s = m.n_stages + r
        k[s] = lam * (1.0 + h * (m.extra_a[r, :s] @ k[:s]))
    return k, 1.0 + h * (m.b @ k[:m.n_stages])


def _interpolant(m, lam, h, theta):
    """The stepper's interpolant (stepper.interpolate) at theta for y' = lam y (real lam)."""
    k, y1 = _explicit_step(m, lam, h)
    kk = k.real.reshape(-1, 1).copy()
    y0 = np.ones(1)
    y1v = np.array([y1.real])
    fd = np.zeros((7 if m.extra_c.shape[0] else 0, 1))
    if fd.shape[0]:
        S.dop853_coefficients(h, y0, y1v, kk, m.n_stages, m.extra_d, fd)
    out = np.empty(1)
    S.interpolate(theta, h, y0, y1v, kk, m.n_stages, m.dense_kind, m.dense, fd, out)
    return out[0]


@pytest.mark.parametrize("method,dense_order", [(METHOD_DOPRI5, 4), (METHOD_BS3, 3), (METHOD_DOP853, 7),
                                                (METHOD_VERNER65, 3)])
def test_dense_output_order(method, dense_order):
    """The interpolant inside a step of y' = -y errs like h^(order + 1) against exp(-theta h)
    (halving h divides the error by 2^(order+1)), and it reproduces y1 at theta = 1."""
    m = explicit_pair(method)
    errs = []
    hs = (0.4, 0.2) if dense_order >= 7 else (0.1, 0.05)
    for h in hs:
        errs.append(abs(_interpolant(m, -1.0, h, 0.4) - math.exp(-0.4 * h)))
    assert math.log2(errs[0] / errs[1]) == pytest.approx(dense_order + 1, abs=0.4)
    _, y1 = _explicit_step(m, -1.0, 0.1)
    assert _interpolant(m, -1.0, 0.1, 1.0) == pytest.approx(y1.real, abs=1e-14)


@pytest.mark.parametrize("method", EXPLICIT)
@pytest.mark.parametrize("hermite", [False, True])
def test_grazing_check_reads_the_interpolant_the_step_writes(params, method, hermite):
    """The contact check inside a step (stepper._penetration_on_interpolant, from shared
    interpolant weights and six components) gives the penetration that the full interpolated
    state (stepper.interpolate, the state the step writes and locates events on) gives by the
    contact geometry of eq. 11, for each pair's interpolant and the cubic Hermite one DOP853's
    pre-check uses: random stages, three interior points, both catcher bearings (to 1e-15 m,
    rounding of sums of ~1e-4 m terms taken in another order)."""
    from amb_plant import Plant
    from amb_plant.model import layout as L
    m = explicit_pair(method)
    kind = S.DENSE_HERMITE if hermite else m.dense_kind
    p = Plant(params, "ddcb", seed=1).p
    rng = np.random.default_rng(method)
    n = L.N_STATE
    h = 2e-6
    y0 = rng.normal(0.0, 1e-4, n)
    k = rng.normal(0.0, 10.0, (m.n_stages + m.extra_c.shape[0], n))
    y1 = y0 + h * (m.b @ k[:m.n_stages])
    k[m.n_stages - 1] = rng.normal(0.0, 10.0, n)            # f(y1): any value, FSAL row
    fd = np.zeros((7 if m.extra_c.shape[0] else 0, n))
    if fd.shape[0]:
        S.dop853_coefficients(h, y0, y1, k, m.n_stages, m.extra_d, fd)
    w = np.empty(max(4, m.n_stages))
    full = np.empty(n)
    for theta in (0.25, 0.5, 0.75):
        S.interpolate(theta, h, y0, y1, k, m.n_stages, kind, m.dense, fd, full)
        for cb in range(L.N_CB):
            z = (-1.0 if cb == 0 else 1.0) * params.rotor.cb_offset
            b = L.ROTOR_SIZE + cb * L.CB_SIZE
            dx = full[L.X] + z * full[L.TILT_Y] - full[b + L.CB_INNER_X]
            dy = full[L.Y] - z * full[L.TILT_X] - full[b + L.CB_INNER_Y]
            expected = math.hypot(dx, dy) - params.radial_clearance
            got = S._penetration_on_interpolant(theta, h, y0, y1, k, m.n_stages, kind, m.dense, fd, p, cb, w)
            assert got == pytest.approx(expected, abs=1e-15)


def stability(m, z):
    k, y1 = _explicit_step(m, z, 1.0)
    return y1


@pytest.mark.parametrize("method,real_bound", [(METHOD_DOPRI5, 3.31), (METHOD_BS3, 2.51)])
def test_explicit_stability_interval(method, real_bound):
    """Where the pairs stop being stable on the negative real axis (the bound an overdamped mode
    sets on h; DOPRI5 ~3.3, BS3 ~2.5 as in Hairer & Wanner's stability-domain figures):
    |R(-x)| <= 1 up to the bound, > 1 just past it."""
    m = explicit_pair(method)
    bound = None
    for x in np.arange(0.01, 8.0, 0.001):
        if abs(stability(m, -x)) > 1.0:
            bound = x
            break
    assert bound == pytest.approx(real_bound, abs=0.03)


# ---- the Rosenbrock-W method ------------------------------------------------------------------
def _rosw_step(m, f, w, y, h):
    """One step of the W-method as its docstring writes it (W any matrix): (y1, error estimate)."""
    n = y.shape[0]
    s = m.b.shape[0]
    k = np.zeros((s, n))
    mat = np.eye(n) - h * m.gamma * w
    for i in range(s):
        rhs = h * f(y + m.alpha[i, :i] @ k[:i]) + h * w @ (m.gammas[i, :i] @ k[:i])
        k[i] = np.linalg.solve(mat, rhs)
    return y + m.b @ k, (m.b - m.b_hat) @ k


def _oscillator(y):
    """A nonlinear test problem (damped Duffing-type oscillator)."""
    return np.array([y[1], -4.0 * y[0] - 0.5 * y[1] - y[0] ** 3])


def _reference(y, h):
    from scipy.integrate import solve_ivp
    return solve_ivp(lambda t, v: _oscillator(v), (0, h), y, method="DOP853", rtol=1e-13, atol=1e-15).y[:, -1]


@pytest.mark.parametrize("w_kind", ["exact", "other"])
def test_ros34pw2_is_third_order_with_any_w(w_kind):
    """Local error ~ h^4 (order 3) on a nonlinear problem both with the exact Jacobian and with a
    W that is not the Jacobian (the W-method property the race-block W relies on); the embedded
    solution errs like h^3."""
    m = rosenbrock_w(METHOD_ROS34PW2)
    y0 = np.array([0.8, -0.3])
    jac = np.array([[0.0, 1.0], [-4.0 - 3 * y0[0] ** 2, -0.5]])
    w = jac if w_kind == "exact" else np.array([[0.0, 0.0], [-2.0, -3.0]])
    errs, ests = [], []
    for h in (0.04, 0.02):
        y1, est = _rosw_step(m, _oscillator, w, y0, h)
        errs.append(np.linalg.norm(y1 - _reference(y0, h)))
        ests.append(np.linalg.norm(y1 - est - _reference(y0, h)))
    assert math.log2(errs[0] / errs[1]) == pytest.approx(4.0, abs=0.4)
    assert math.log2(ests[0] / ests[1]) == pytest.approx(3.0, abs=0.4)


def test_ros34pw2_is_l_stable():
    """With W = the Jacobian, R(z) = y1 on y' = lambda y, z = h lambda: |R| <= 1 on the whole left
    half plane (A-stable, sampled to |z| = 1e6) and R(z) -> 0 as z -> -inf (L-stable): the stiff
    race modes are damped, not amplified, at any step."""
    m = rosenbrock_w(METHOD_ROS34PW2)

    def r(z):
        y1, _ = _rosw_step_scalar(m, z)
        return y1
    for radius in np.logspace(-2, 6, 60):
        for ang in np.linspace(math.pi / 2, math.pi, 25):
            assert abs(r(radius * np.exp(1j * ang))) <= 1.0 + 1e-12
    assert abs(r(-1e9)) < 1e-6


def _rosw_step_scalar(m, z):
    s = m.b.shape[0]
    k = np.zeros(s, dtype=complex)
    for i in range(s):
        rhs = z * (1.0 + m.alpha[i, :i] @ k[:i]) + z * (m.gammas[i, :i] @ k[:i])
        k[i] = rhs / (1.0 - m.gamma * z)
    return 1.0 + m.b @ k, None


def test_small_lu_solves_like_numpy():
    """The 8 x 8 LU of the race blocks (partial pivoting) solves as numpy does."""
    rng = np.random.default_rng(4)
    a = rng.normal(size=(8, 8)) + 5 * np.eye(8)
    a[0, 0] = 1e-12                                      # forces a pivot
    b = rng.normal(size=8)
    m = a.copy()
    piv = np.zeros(8, dtype=np.int64)
    lu_factor(m, piv)
    x = np.empty(8)
    lu_solve(m, piv, b, x)
    np.testing.assert_allclose(x, np.linalg.solve(a, b), rtol=1e-12, atol=1e-12)


def test_method_names():
    assert set(METHODS) == {"DOPRI5", "BS3", "DOP853", "VERNER65", "ROS34PW2", "HYBRID"}
    assert method_id("dop853") == METHOD_DOP853
    with pytest.raises(ValueError, match="method = 'RK4' is not accepted"):
        method_id("RK4")
    assert set(EXPLICIT) == {METHOD_DOPRI5, METHOD_BS3, METHOD_DOP853, METHOD_VERNER65}


# ---- events and stick/slip with every method on a real drop ---------------------------------
@pytest.mark.parametrize("method", ["BS3", "DOP853", "VERNER65", "ROS34PW2", "HYBRID"])
def test_contact_modes_agree_with_the_geometry_for_every_method(params, method):
    """45 ms of a DDCB drop (seed 2: impacts, rolling, stick from 41 ms on) at 1 MHz output: no free row with the
    journal inside the race, no contact row outside it (1 pm, see test_contact_invariant.py), the
    same events happen (contact, separation, stick), and the first touch-down is at the same instant
    as with DOPRI5 (to 1 us: it ends a free fall every method resolves)."""
    run = run_drop(params, "ddcb", seed=2, after_drop=0.045, output_rate=1e6, method=method)
    ref = run_drop(params, "ddcb", seed=2, after_drop=0.045, output_rate=1e5, method="DOPRI5")
    kinds = {e.kind for e in run.events}
    assert {"contact", "separation", "stick"} <= kinds, kinds
    for side in CB_NAMES:
        mode = run.truth[:, COLUMN[f"{side}_contact_mode"]]
        pen = run.truth[:, COLUMN[f"{side}_penetration"]]
        assert not (mode == 0)[pen > 1e-12].any()
        assert not (mode != 0)[pen < -1e-12].any()
    first = next(e.t for e in run.events if e.kind == "contact" and e.t > run.t_cut)
    first_ref = next(e.t for e in ref.events if e.kind == "contact" and e.t > ref.t_cut)
    assert first - run.t_cut == pytest.approx(first_ref - ref.t_cut, abs=1e-6)

"""Finite-difference Jacobian of the compiled right-hand side, df/dy at fixed contact modes.

Used to measure the stiffness along a drop (``bench/step_analysis.py``: the eigenvalues lambda of
df/dy against the accepted step h) and by the linearly implicit methods for their W matrix.
The model is piecewise smooth (Hertz laws switch on at zero approach, balls enter and leave the
load zone), so a difference quotient over a perturbation far below the states' scales (1e-7 of
the clearance for positions, 1e-7 of 10 mm/s for velocities) gives the local linearisation.
"""
from __future__ import annotations

import numpy as np
from numba import njit

from ..model import layout as L
from ..model.rhs import WORK_SIZE, derivative


@njit(cache=True, error_model="numpy")
def fd_jacobian(t, y, p, u, mode, delta, jac):
    """Central differences: jac[:, j] = (f(y + d_j e_j) - f(y - d_j e_j)) / (2 d_j), d_j = delta[j].
    Returns the number of right-hand-side evaluations (2 per column)."""
    n = y.shape[0]
    work = np.zeros(WORK_SIZE)
    aux = np.empty(L.N_AUX)
    fp = np.empty(n)
    fm = np.empty(n)
    yp = y.copy()
    for j in range(n):
        d = delta[j]
        yp[j] = y[j] + d
        derivative(t, yp, p, u, mode, fp, aux, work)
        yp[j] = y[j] - d
        derivative(t, yp, p, u, mode, fm, aux, work)
        yp[j] = y[j]
        for i in range(n):
            jac[i, j] = (fp[i] - fm[i]) / (2.0 * d)
    return 2 * n

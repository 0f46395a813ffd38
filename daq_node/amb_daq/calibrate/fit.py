"""The fit: which parameter values make the model's ensemble match the target figures.

The drops are chaotic (t_bi of one seed can jump by a factor two for a 20 % change of
contact.mu_dynamic, issue 20), so one drop's figure is no smooth function of the parameters and
an optimiser that chases single evaluations chases noise. The fit therefore works on ensemble
statistics and on a smooth response surface:

1. **Design.** Each round runs a scrambled Sobol design of ``points`` parameter points
   (:class:`scipy.stats.qmc.Sobol`) in the search box, every point with the same seeds (common
   random numbers: the seed-to-seed scatter is then the same draw at every point and cancels
   from their differences). Round one covers the whole box; every further round the box of the
   previous interval widened by half its width on each side.
2. **Statistic.** Per point and figure the **median over seeds** (robust to a seed whose race
   lost and regained sync), and the seed scatter s_f: the standard deviation over seeds
   (ddof 1), pooled over the points (root of the mean variance). Not a robust scatter on
   purpose: one recorded drop is one draw *with* its jumps, and with a few seeds 1.4826 MAD
   underestimates the spread (it gave intervals that missed the value in the recovery test).
3. **Response surface.** Per figure a least-squares polynomial in the parameters (scaled to
   [0, 1]) through the medians: quadratic with its cross terms when the points are at least
   the terms + 2, else linear.
4. **Misfit.** chi^2(theta) = sum_f ((m_f(theta) - y_f) / sigma_f)^2 with
   sigma_f^2 = u_f^2 + (1.2533 s_f)^2 / n_seeds (the standard error of a median), where u_f is
   the target's standard uncertainty from a targets file, or s_f itself for a recording (one
   recorded drop is one draw of the ensemble around its median).
5. **Minimum** of chi^2 over the box: the best of 512 x 2^(d-1) Sobol points, polished by
   :func:`scipy.optimize.minimize` (L-BFGS-B, bounded).
6. **Uncertainty** by bootstrap: each of ``n_boot`` resamples draws the seeds with replacement
   (the same draw at every point), and the targets from their uncertainty (y_f + u_f z,
   z ~ N(0, 1)), refits the surfaces and minimises again; ci95 is the 2.5-97.5 % percentile
   range of the minima.

Why scipy.optimize and not optuna or cma: the optimiser works on the smooth surrogate, never on
single drops, so a deterministic bounded quasi-Newton polish is what it needs, and scipy is
already pinned (no new dependency); the expensive part, the drops, is a batch design per round
that runs in parallel on the campaign engine, which a sequential ask/tell sampler would starve.
"""
from __future__ import annotations

import itertools
import math
import warnings
from dataclasses import dataclass

import numpy as np
from scipy import optimize
from scipy.stats import qmc

from .spec import FitKey  # noqa: F401  (re-exported: one fitted parameter)

#: sqrt(pi/2) sigma / sqrt(n) = the standard error of a median (normal sample)
MEDIAN_SE = math.sqrt(math.pi / 2)
SEARCH_POINTS = 512         # per parameter doubling (fit_once): the surfaces are cheap polynomials


def sobol_points(n: int, d: int, box, seed: int) -> np.ndarray:
    """``n`` scrambled Sobol points in ``box`` ((d, 2) unit-cube bounds). Any ``n`` is accepted:
    a power of two keeps the sequence's balance, others are its first ``n`` points (still
    space-filling, scipy warns of the lost balance; the warning is silenced here)."""
    box = np.asarray(box, dtype=float)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        u = qmc.Sobol(d=d, scramble=True, rng=np.random.default_rng(seed)).random(n)
    return box[:, 0] + u * (box[:, 1] - box[:, 0])


def poly_terms(d: int, degree: int):
    """Exponent tuples of the monomials of total degree <= ``degree`` in ``d`` variables."""
    return [e for e in itertools.product(range(degree + 1), repeat=d) if sum(e) <= degree]


def design_matrix(x: np.ndarray, terms) -> np.ndarray:
    x = np.atleast_2d(x)
    return np.column_stack([np.prod(x ** np.array(e), axis=1) for e in terms])


class Surface:
    """Least-squares polynomial of one figure over the scaled parameters."""

    def __init__(self, x: np.ndarray, y: np.ndarray):
        ok = np.isfinite(y)
        x, y = x[ok], y[ok]
        d = x.shape[1]
        quad = poly_terms(d, 2)
        self.terms = quad if x.shape[0] >= len(quad) + 2 else poly_terms(d, 1)
        self.usable = x.shape[0] >= len(self.terms)
        self.coef = np.linalg.lstsq(design_matrix(x, self.terms), y, rcond=None)[0] if self.usable else None

    def __call__(self, x):
        return design_matrix(x, self.terms) @ self.coef


def seed_scatter(values: np.ndarray) -> np.ndarray:
    """Pooled seed scatter s_f (module docstring, 2.): sqrt of the mean over points of the
    variance over seeds (ddof 1). ``values``: (points, seeds, figures)."""
    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)      # a figure absent at every point: nan
        var = np.nanvar(values, axis=1, ddof=1)
        return np.sqrt(np.nanmean(var, axis=0))


@dataclass
class FitResult:
    unit: np.ndarray            # best parameters, scaled
    chi2: float
    model: np.ndarray           # surrogate figures there
    sigma: np.ndarray           # sigma_f used


def fit_once(x, medians, target, sigma, rng_seed=0) -> FitResult | None:
    """Minimum of chi^2 over the unit box of the surfaces through ``medians`` ((points, figures));
    None when no figure has a usable surface."""
    surfaces = [Surface(x, medians[:, f]) for f in range(medians.shape[1])]
    use = [f for f, s in enumerate(surfaces) if s.usable and math.isfinite(target[f]) and sigma[f] > 0]
    if not use:
        return None
    d = x.shape[1]

    def chi2(u):
        u = np.atleast_2d(u)
        return sum(((surfaces[f](u) - target[f]) / sigma[f]) ** 2 for f in use)

    cand = np.vstack((sobol_points(SEARCH_POINTS * 2 ** (d - 1), d, [[0.0, 1.0]] * d, rng_seed), x))
    start = cand[int(np.argmin(chi2(cand)))]
    res = optimize.minimize(lambda u: float(chi2(u)[0]), start, method="L-BFGS-B", bounds=[(0.0, 1.0)] * d)
    best = res.x if res.fun <= float(chi2(start)[0]) else start
    model = np.array([surfaces[f](best)[0] if f in use else math.nan for f in range(medians.shape[1])])
    return FitResult(np.clip(best, 0.0, 1.0), float(chi2(best)[0]), model, sigma)


def sigmas(values, target_sigma, n_seeds):
    """sigma_f (module docstring, 4.) and the observation uncertainty u_f of the targets."""
    s = seed_scatter(values)
    s = np.where(np.isfinite(s), s, 0.0)
    u = np.array([s[f] if ts is None else ts for f, ts in enumerate(target_sigma)], dtype=float)
    sig = np.sqrt(u ** 2 + (MEDIAN_SE * s) ** 2 / n_seeds)
    return sig, u


def fit_with_bootstrap(x, values, target, target_sigma, n_boot, rng_seed=0):
    """(point fit, bootstrap minima (n_boot, d) scaled, sigma_f) of ``values`` ((points, seeds,
    figures)) at the scaled points ``x`` (module docstring, 2.-6.)."""
    n_seeds = values.shape[1]
    sig, u = sigmas(values, target_sigma, n_seeds)
    with np.errstate(all="ignore"):
        best = fit_once(x, np.nanmedian(values, axis=1), target, sig, rng_seed)
    rng = np.random.default_rng(rng_seed)
    minima = []
    for b in range(n_boot):
        idx = rng.integers(0, n_seeds, n_seeds)
        y = target + u * rng.standard_normal(target.size)
        with np.errstate(all="ignore"):
            r = fit_once(x, np.nanmedian(values[:, idx, :], axis=1), y, sig, rng_seed + 1 + b)
        if r is not None:
            minima.append(r.unit)
    return best, np.array(minima).reshape(-1, x.shape[1]), sig

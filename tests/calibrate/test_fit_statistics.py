"""The fit's statistics on a model with a known answer (no drops: a closed-form 'plant').

Two figures respond to one scaled parameter theta in [0, 1]: f1 = 1 + 2 theta and
f2 = 0.5 - theta^2, each with a normal seed-to-seed scatter (sd 0.1 and 0.05); a 'recording' is
one draw at THETA_TRUE. Over many independent replications the 95 % bootstrap interval must
cover THETA_TRUE in about 95 % of them: the binomial 99.9 % lower bound for 40 replications at
p = 0.95 is 31 (scipy.stats.binom), so fewer than 31 covered means the interval is too narrow
(the test failed with the earlier 1.4826 MAD scatter of 3 seeds). And a figure given with its
own uncertainty (a targets file) pulls the fit to it.
"""
import numpy as np
from scipy import stats

from amb_daq.calibrate.fit import fit_with_bootstrap, seed_scatter, sobol_points

THETA_TRUE = 0.6
SD = np.array([0.1, 0.05])


def model(theta, rng, n_seeds):
    theta = np.asarray(theta, dtype=float)[:, None]
    f = np.stack([1 + 2 * theta + SD[0] * rng.standard_normal((theta.size, n_seeds)),
                  0.5 - theta ** 2 + SD[1] * rng.standard_normal((theta.size, n_seeds))], axis=-1)
    return f


def test_pooled_scatter_is_the_seed_sd():
    rng = np.random.default_rng(0)
    v = model(np.linspace(0, 1, 200), rng, 3)
    np.testing.assert_allclose(seed_scatter(v), SD, rtol=0.1)     # 400 degrees of freedom: ~4 % error


def test_recording_intervals_cover_at_their_level():
    rng = np.random.default_rng(1)
    x = sobol_points(8, 1, [[0.0, 1.0]], 0)
    covered = 0
    n_rep = 40
    for rep in range(n_rep):
        values = model(x[:, 0], rng, 3)
        target = model([THETA_TRUE], rng, 1)[0, 0]
        best, minima, _ = fit_with_bootstrap(x, values, target, [None, None], 60, rng_seed=rep)
        lo, hi = np.percentile(minima[:, 0], [2.5, 97.5])
        covered += lo <= THETA_TRUE <= hi
    assert covered >= stats.binom.ppf(0.001, n_rep, 0.95), covered


def test_targets_with_uncertainty_pull_the_fit():
    rng = np.random.default_rng(2)
    x = sobol_points(8, 1, [[0.0, 1.0]], 0)
    values = model(x[:, 0], rng, 4)
    target = np.array([1 + 2 * 0.3, 0.5 - 0.3 ** 2])
    best, minima, sig = fit_with_bootstrap(x, values, target, [0.01, 0.01], 60)
    lo, hi = np.percentile(minima[:, 0], [2.5, 97.5])
    assert lo <= 0.3 <= hi and hi - lo < 0.3
    assert abs(best.unit[0] - 0.3) < 0.1

"""Coverage of the reported 95% intervals over many noisy replicates, with one vmapped fit.

Design: JLU-6 medium, entry angles 25/30/35 deg, Earth, 200 samples per curve, Gaussian noise
sigma = 0.02 N m, seeds 0..N-1. If the Gauss-Newton intervals are right, the number of seeds
whose interval (estimate +- 1.96 SE) contains the truth is Binomial(N, 0.95): for N = 500 its
standard deviation is sqrt(0.95 * 0.05 / 500) = 0.0097 in coverage. We accept coverage within
4 standard deviations of 0.95 ([0.911, 0.989]): with three parameters the chance of a false alarm
is 3 * P(|Z| > 4) = 2e-4, while an interval that is 20% too narrow (coverage 0.90) or too wide
(0.98) would fail.
"""

import math

import jax.numpy as jnp
import numpy as np

from jaxregolith.calibrate import PARAMETERS, fit_batch, make_problem, stack_curves, synthetic_curves

N_SEEDS = 500
NOISE = 0.02


def test_95_percent_intervals_cover_the_truth(soil, truth):
    clean = synthetic_curves(soil, [25.0, 30.0, 35.0], noise_Nm=0.0)
    spec, prob = make_problem(clean, PARAMETERS)
    cs = stack_curves(clean)
    noise = np.stack([np.random.default_rng(s).standard_normal(cs.torque.shape) for s in range(N_SEEDS)])
    out = fit_batch(spec, prob, cs, cs.torque[None] + NOISE * jnp.asarray(noise) * cs.mask, n_starts=1)
    assert bool(np.all(np.asarray(out.converged)))
    p = np.asarray(out.p)
    se = np.asarray(out.uncertainty.std_errors)
    t = np.asarray([truth[n] for n in PARAMETERS])
    covered = np.abs(p - t) <= 1.959963984540054 * se
    coverage = covered.mean(axis=0)
    sd = math.sqrt(0.95 * 0.05 / N_SEEDS)
    assert np.all(np.abs(coverage - 0.95) <= 4 * sd), dict(zip(PARAMETERS, coverage))
    # The reported SE is the spread of the estimates: the sample SD of N values has a relative
    # scatter of 1/sqrt(2N) = 3.2%; allow 4 of those.
    ratio = p.std(axis=0, ddof=1) / se.mean(axis=0)
    assert np.all(np.abs(ratio - 1.0) <= 4 / math.sqrt(2 * N_SEEDS)), ratio
    # and the residual variance estimate is unbiased
    assert abs(np.sqrt(np.asarray(out.uncertainty.sigma2)).mean() / NOISE - 1) < 0.01
